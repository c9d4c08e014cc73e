#pragma once
// What is computed once and kept in the cache directory next to the meshes: the layout's
// precomputed response table (sim/response_table.hpp), per geometry, mesh, Poisson ratio and
// lattice (a linear table is kept at 1 MPa and scaled: the linear response goes as 1/E),
// the paper's network trained on it, and finite-strain sweeps.
#include <optional>
#include <string>

#include "layouts/layout.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/neural_network.hpp"
#include "sim/response_table.hpp"
#include "sim/sensor_model.hpp"

namespace cavsim {

struct CachedResponse {
  ResponseTable table;  // for the layout's own Young's modulus
  bool from_cache = false;
  double seconds = 0;   // to load, or to mesh, factorise and press every lattice point (and the finite-strain grid)
  std::string path;     // the cache file
};

// The finite-strain correction of a load-dependent table (sim/response_table.hpp,
// with_finite_strain_levels): the model, and the sweep that measures it.
struct ResponseLevels {
  Model model = Model::neohookean;  // corotational or neohookean
  SweepSettings settings;           // jobs, progress, Newton budget; failed presses are always left out
  // Element sizes of the finite-strain sweep's meshes relative to the table's, in [1, 4]:
  // above 1 the correction is measured on coarser meshes (against each press's linear
  // reference; s_ref from their linear table) and applied to the table's
  // (with_finite_strain_levels), for a fraction of the cost. The rim of each press keeps
  // the table's element size (levels_mesh_settings).
  double mesh_size_scale = 1;
};
// The mesh settings of the finite-strain sweep for a table meshed with `table`: every size
// times `scale` but the rim's, which stays rim_element_size_mm(table). The finite-strain
// deviation a press measures is decided by the rim's elements (README, Inversion against
// finite-strain measured data); the bulk is where coarsening saves time.
MeshSettings levels_mesh_settings(const MeshSettings& table, double scale);
// InputError naming `option` unless scale lies in [1, 4], and unless it is 1 when the model
// (given by `model_option`) is linear: there is no finite-strain sweep to coarsen then.
void check_levels_size_scale(double scale, Model model, const std::string& option, const std::string& model_option);

// The grid and levels of that sweep: 9 × 9 over the sampling region at mean forces 1, 4, 8,
// 12 and 16 N (from small load to past the paper's top test level, 15 N).
SweepProtocol response_levels_protocol();

// lattice: points per axis over the sampling region (>= 4). With `levels`, the
// load-dependent table (a finite-strain sweep of response_levels_protocol(), minutes; its
// key adds the model, Young's modulus, the Newton budget, the linear reference and the mesh
// size scale). A linear table is built and kept at 1 MPa and scaled to the layout's E, so
// its numbers do not depend on the modulus the cache was first filled with; a
// load-dependent one is pressed to mean forces, whose depths and covered force range
// depend on E, so E is in its key.
CachedResponse response_for(const Layout& layout, int lattice, bool use_cache, const std::optional<ResponseLevels>& levels = std::nullopt);

struct CachedNetwork {
  NeuralNetwork network;  // cavity volumes (µL) -> (x mm, y mm, F N)
  bool from_cache = false;
  int samples = 0;        // training presses (0 when loaded)
  double seconds = 0;     // to load, or to train
};

// The paper's learned baseline (its Transfer scenario's network) for `response`: trained on
// virtual presses of the table at the paper protocol's training points on the touch surface
// (11 × 11 at 0.5, 3, 9 N and 7 × 7 at 4, 10 N), volumes F·r(x, y, F) plus seeded sensor noise.
// Cached next to the table, keyed by it, the modulus, the noise and the settings.
CachedNetwork network_for(const Layout& layout, const CachedResponse& response, const NetworkSettings& settings, const VolumeNoise& noise,
                          bool use_cache);

struct CachedSweep {
  SweepData data;
  bool from_cache = false;
  std::string path;  // the cache file
};

// run_nonlinear_sweep(layout, model, linear, settings, use_cache) kept in the cache, keyed by
// the layout's geometry, mesh settings and material, the indenter, the model, the linear
// sweep's positions and level depths, the Newton budget, settings.keep_going,
// linear_reference and calibrate_level_depths; a sweep that threw is not kept. With
// use_cache, every finished position also goes into a journal beside the cache file (and a
// level calibration beside that, journal + ".levels"), so that a stopped sweep (a failure,
// a kill) resumes where it stopped; both go once the result is stored.
CachedSweep finite_strain_sweep_for(const Layout& layout, Model model, const SweepData& linear, const SweepSettings& settings, bool use_cache);

}  // namespace cavsim
