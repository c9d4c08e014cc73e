#pragma once
// Virtual indentation sweeps: a rigid flat punch pressed over grids of a layout's touch
// surface (the paper's protocol, Sec. V-A, or any grid), and the sensing maps derived from
// them. The linear sweep runs on the condensed touch surface (TouchCompliance): one
// factorisation per layout, then a small dense problem per point. Units: mm, N, µL.
#include <functional>
#include <string>
#include <vector>

#include "layouts/layout.hpp"
#include "sim/nonlinear_elasticity.hpp"
#include "sim/sensor_model.hpp"
#include "sim/touch_compliance.hpp"

namespace cavsim {

// nx × ny points spanning the layout's sampling region (corners included), each pressed at
// every level. A level is one depth shared by all points of the grid, chosen so that the
// mean force over the grid is the nominal force.
struct SweepGrid {
  std::string set;                // "train", "test" or "grid"
  int nx = 0, ny = 0;             // >= 1 (1: the centre line)
  std::vector<double> levels_N;   // nominal mean forces, > 0
};
struct SweepProtocol {
  std::string name;
  std::vector<SweepGrid> grids;
};
// Paper Sec. V-A: training 11×11 at (0.5, 3, 9) N and 7×7 at (4, 10) N; test 8×8 at
// (3, 10, 15) N. On the pad's 37 mm array the spacings are 3.7, 6.17 and 5.29 mm.
SweepProtocol paper_protocol();

struct SweepSettings {
  // Resolution of the sensing maps over the sampling region. Their lattice spacing is also
  // the finite-difference step of dΔV/dx and dΔV/dy: at 25 × 25 on the pad (1.54 mm) it
  // spans about one surface element, so the rim crossing single nodes does not dominate.
  int map_nx = 25, map_ny = 25;
  double map_force_N = 3;         // force at which the error bounds are evaluated
  std::function<void(const std::string&)> progress;  // optional: one line per stage
  int jobs = 0;  // finite-strain sweeps: worker processes pressing positions at once (0: one per core)
  bool keep_going = false;  // finite-strain sweeps: record a failed press and go on (else it stops the sweep)
  // Finite-strain sweeps: Newton iterations one position may spend on all its levels
  // (0: no limit); a position that needs more fails, as a collapsing press does.
  int newton_budget_per_position = 400;
  // Finite-strain sweeps: a journal file that keeps every finished position (optional, ""
  // for none). A sweep reads the positions a stopped run of the same protocol finished
  // there, presses only the others and appends each one as it finishes, so that a run cut
  // off after hours resumes where it stopped. The caller names one file per sweep (e.g. by
  // its cache key) and removes it once the sweep's result is stored, with the level
  // calibration (calibrate_level_depths) kept beside it as journal_path + ".levels".
  std::string journal_path;
  // False: no sensing maps (SweepData::map left empty), for callers that use the points
  // alone (a response table's level grid, evaluate's data sets).
  bool maps = true;
  // Finite-strain sweeps: also press each position's mesh with the linear model (one more
  // factorisation per position) and record its response per newton in every point
  // (SweepPoint::linear_uL_per_N), the reference a load-dependent table measures against.
  bool linear_reference = false;
  // Finite-strain sweeps: the depth of each level from the finite-strain model instead of
  // the linear one, so that its mean force stays near the nominal force (see
  // run_nonlinear_sweep). False: the linear level depths.
  bool calibrate_level_depths = false;
};

// One level of one grid.
struct SweepLevel {
  int grid = 0, level = 0;
  double nominal_N = 0, depth_mm = 0;
  double mean_force_N = 0, min_force_N = 0, max_force_N = 0;
  int points = 0;
};
// One indentation.
struct SweepPoint {
  int grid = 0, level = 0;
  Vec2 at_mm{0, 0};
  Vec2 normalised{0, 0};                 // in the sampling region: (0, 0) origin, (1, 1) far corner
  double depth_mm = 0, force_N = 0, contact_area_mm2 = 0;
  std::vector<double> volume_change_uL;  // per cavity, negative when a cavity shrinks
  // Finite-strain sweeps with linear_reference: the linear model's volume change per newton
  // (µL/N, per cavity) on the same mesh with the same punch constraint; else empty.
  std::vector<double> linear_uL_per_N;
};
// Maps on an nx × ny lattice over the sampling region (row-major, y outer). Values at
// points off the touch surface (on_body false), and error bounds where (x, y, F) is not
// identifiable (identifiable false), hold 0: read them with their flags.
struct SensingMap {
  int nx = 0, ny = 0;
  Vec2 origin_mm{0, 0}, size_mm{0, 0};
  std::vector<Vec2> at_mm;                              // nx·ny
  std::vector<char> on_body, identifiable;              // nx·ny flags (char: written in parallel)
  std::vector<std::vector<double>> compression_uL_per_N;  // per cavity: -dΔV_i/dF (> 0: the cavity shrinks)
  std::vector<double> total_uL_per_N;                   // -Σ dΔV_i/dF
  std::vector<double> min_detectable_force_N;
  std::vector<double> position_bound_mm, force_bound_percent;  // Cramér–Rao at map_force_N
};
struct SweepTimings {
  double factorize_s = 0, condense_s = 0, points_s = 0, maps_s = 0;
};
struct SweepData {
  SweepProtocol protocol;
  std::vector<SweepLevel> levels;
  std::vector<SweepPoint> points;
  SensingMap map;
  SweepTimings seconds;
  int condensed_dofs = 0;
  int newton_iterations = 0;  // finite-strain sweeps: in all
  int jobs = 1;               // finite-strain sweeps: worker processes used
  std::vector<std::string> failures;  // finite-strain sweeps with keep_going: one message per failed press
  int resumed_positions = 0;          // finite-strain sweeps: positions read from the journal, not pressed again
  // Finite-strain sweeps with calibrate_level_depths: one message per grid whose calibration
  // press failed at a level, naming the depths that level and the ones above it got instead.
  std::vector<std::string> calibration_notes;
};

// The names validate_sweep gives the settings in its messages: the command line's options
// by default, or a file's keys (e.g. "space.toml: sweep.levels_N").
struct SweepKeys {
  std::string map_grid = "--map-grid", map_force = "--map-force", levels = "--levels";
};
// Throws InputError naming the option when a protocol or the map settings are unusable.
void validate_sweep(const SweepProtocol& protocol, const SweepSettings& settings, const SweepKeys& keys = {});

// Point (i, j) of an nx × ny lattice spanning the sampling region.
Vec2 lattice_point_mm(const Sampling& sampling, int nx, int ny, int i, int j);

// Throws InputError unless the layout's indenter is a sharp flat punch: the condensed fast
// path (sweeps, response tables) couples the punch face over its disk, without a contact set.
void require_sharp_flat_indenter(const Layout& layout);

// The touch-surface condensation a sweep of `layout` needs: the sampling region grown by
// the punch radius and one map spacing (one factorisation).
TouchCompliance condense_for_sweep(const Layout& layout, const LinearBody& body, const SweepSettings& settings);

// The linear sweep on the condensed body. Points whose centre is off the touch surface are
// skipped. Throws InputError when validate_sweep does or a grid has no point on the touch
// surface, NumericalError when a solve fails.
SweepData run_linear_sweep(const Layout& layout, const TouchCompliance& surface, const SweepProtocol& protocol, const SweepSettings& settings);

// The sweep with a finite-strain model. Every grid position gets a mesh of its own that
// follows the punch rim there (as `cavsim indent`; cached) and one press path, pressed by
// depth through its grid's levels in ascending order, each level warm-started from the last.
// The level depths are those of `linear`, the linear sweep of the same protocol (whose
// mean force is the nominal one): the points are comparable with it depth for depth, and
// the finite-strain forces at those depths are what each level reports. With
// settings.calibrate_level_depths they are found first, per grid, on one position: the one
// whose linear force is nearest the grid's mean, pressed by force along one path to the
// force the linear model gave it at each level; the depths reached are the levels'. A
// stiffening the grid shares then leaves the mean force near the nominal one (reported as
// each level's mean). Where the calibration press fails (a limit point below that force),
// that level and the ones above keep the depth ratio (finite-strain over linear) of the
// last calibrated level, or the linear depths, noted in SweepData::calibration_notes. The maps are
// `linear`'s. Positions are spread over settings.jobs worker processes (sim/worker_processes),
// the cores shared out between them. Throws NumericalError naming the position and level
// when a press fails (a limit point, a collapsing cavity): the first failure stops the sweep,
// unless settings.keep_going: the position's higher levels are then skipped and the
// failure is listed in SweepData::failures. With settings.journal_path, finished positions
// are read from and appended to that journal (see SweepSettings); a record cut short by a
// stopped run is discarded from there on, and a journal of another protocol is renamed to
// journal.set-aside-N (reported on stderr) and a new one started.
SweepData run_nonlinear_sweep(const Layout& layout, Model model, const SweepData& linear, const SweepSettings& settings, bool use_mesh_cache);

// Binary form of what a finite-strain sweep adds to the linear sweep it follows: the levels'
// depths and force statistics, the points, the failures, the calibration notes and the
// Newton count (for the sweep cache;
// the protocol, maps and timings stay those of the linear sweep).
std::string serialize_finite_strain_points(const SweepData& data);
// Replaces those parts of `data` (a copy of the linear sweep); false when `bytes` is not
// such a record for data's levels.
bool deserialize_finite_strain_points(const std::string& bytes, SweepData& data);

}  // namespace cavsim
