#include "designer/response_cache.hpp"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>

#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"
#include "reports/output_files.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/touch_compliance.hpp"

namespace cavsim {

namespace {
// The payload of a cache file that starts with `guard` (its full key text), or nothing when
// the file is missing or was written for another key.
std::optional<std::string> cached_payload(const std::string& path, const std::string& guard) {
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  if (bytes.compare(0, guard.size(), guard) != 0) return std::nullopt;
  return bytes.substr(guard.size());
}

// Stores a computed result for reuse. A cache that cannot be written costs the reuse, not
// the result (which may have taken hours): a warning on stderr, false, and the command
// goes on.
bool store_in_cache(const std::string& path, const std::string& bytes) {
  try {
    write_file_atomically(path, bytes);
    return true;
  } catch (const InputError& e) {
    std::fprintf(stderr, "cavsim: warning: %s (cache; the result is not kept for reuse)\n", e.what());
    return false;
  }
}
}  // namespace

void check_levels_size_scale(double scale, Model model, const std::string& option, const std::string& model_option) {
  if (!(scale >= 1 && scale <= 4)) throw InputError(option + ": must lie in [1, 4] (1: the finite-strain sweep on the table's own mesh)");
  if (model == Model::linear && scale != 1) throw InputError(option + ": only with " + model_option + " corotational or neohookean");
}

MeshSettings levels_mesh_settings(const MeshSettings& table, double scale) {
  MeshSettings out = scaled_element_sizes(table, scale);
  out.rim_size_mm = rim_element_size_mm(table);
  return out;
}

SweepProtocol response_levels_protocol() { return {"response table levels", {{"grid", 9, 9, {1, 4, 8, 12, 16}}}}; }

namespace {
// The linear table of `layout`'s plain mesh and, when `level_settings` is given, the linear
// sweep of response_levels_protocol() on the same condensed surface (the depths a
// finite-strain correction presses to).
struct LinearPass {
  ResponseTable table;
  SweepData level_sweep;
};
LinearPass linear_pass(const Layout& layout, int lattice, bool use_cache, const SweepSettings* level_settings) {
  const MeshResult meshed = mesh_layout(MeshRequest{layout, {}}, use_cache);
  const LinearBody body = make_linear_body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric));
  // The region covers the punch at every lattice point and every point of the level grid.
  const double reach = std::max(layout.sampling.size_mm[0], layout.sampling.size_mm[1]) / (lattice - 1);
  const TouchCompliance surface(body, touch_nodes_in_region(meshed.mesh, layout.sampling.origin_mm, layout.sampling.size_mm, layout.indenter.diameter_mm / 2 + reach));
  LinearPass out;
  out.table = build_response_table(layout, surface, lattice, lattice);
  if (level_settings) out.level_sweep = run_linear_sweep(layout, surface, response_levels_protocol(), *level_settings);
  return out;
}
}  // namespace

CachedResponse response_for(const Layout& layout, int lattice, bool use_cache, const std::optional<ResponseLevels>& levels) {
  require_sharp_flat_indenter(layout);
  if (levels && levels->model == Model::linear) throw InputError("response levels: need a finite-strain model (corotational or neohookean)");
  const double level_scale = levels ? levels->mesh_size_scale : 1.0;
  if (levels) check_levels_size_scale(level_scale, levels->model, "response levels: mesh size scale", "model");
  const auto start = std::chrono::steady_clock::now();
  const MeshRequest request{layout, {}};
  std::ostringstream key;
  key.precision(17);
  // v5: linear tables kept at 1 MPa (v4 held them at the modulus of the first build); v4:
  // the interpolant's edge cells extrapolate quadratically.
  key << "cavsim-response-v5 mesh " << mesh_cache_key(request) << " nu " << layout.material.poisson_ratio << " volumetric " << layout.mesh.volumetric
      << " diameter " << layout.indenter.diameter_mm << " lattice " << lattice << " sampling " << layout.sampling.origin_mm[0] << ' '
      << layout.sampling.origin_mm[1] << ' ' << layout.sampling.size_mm[0] << ' ' << layout.sampling.size_mm[1];
  if (levels) {
    // Young's modulus too: the level grid is pressed to mean forces, so the depths, the force
    // range the table covers and the presses that fail all depend on it.
    key << " levels " << model_name(levels->model) << " E " << layout.material.youngs_modulus_MPa << " budget " << levels->settings.newton_budget_per_position;
    for (const SweepGrid& g : response_levels_protocol().grids) {
      key << " grid " << g.nx << 'x' << g.ny;
      for (double f : g.levels_N) key << ' ' << f;
    }
    // q against each press's own linear reference (tables without this key term measured
    // it against the table's weak punch and are not served), pressed with the punch's side
    // wall.
    key << " reference linear_press side_wall";
    if (level_scale != 1) key << " levels_mesh_scale " << level_scale << " rim kept";
  }
  key << '\n';
  CachedResponse out;
  out.path = cache_dir() + "/response-" + hex_digest(key.str()) + ".bin";
  if (use_cache) {
    if (const auto payload = cached_payload(out.path, key.str()); payload && deserialize(*payload, out.table)) {
      out.table = scaled_to_modulus(std::move(out.table), layout.material.youngs_modulus_MPa);
      out.from_cache = true;
      out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      return out;
    }
  }
  SweepSettings settings = levels ? levels->settings : SweepSettings{};
  settings.keep_going = true;
  // The level grid's sweep needs its points only. Its map lattice is still the table's: the
  // condensed region reaches one map spacing past the sampling region.
  settings.maps = false;
  settings.map_nx = settings.map_ny = lattice;
  settings.linear_reference = true;  // q against the linear press of the same mesh and punch constraint
  settings.calibrate_level_depths = false;  // the table's levels are the linear depths (its key has no calibration)
  // A linear table is built at 1 MPa and scaled, fresh or cached: the same numbers whatever
  // modulus the cache was first filled with.
  Layout unit_modulus = layout;
  if (!levels) unit_modulus.material.youngs_modulus_MPa = 1;
  LinearPass pass = linear_pass(unit_modulus, lattice, use_cache, levels && level_scale == 1 ? &settings : nullptr);
  out.table = std::move(pass.table);
  if (levels) {
    Layout pressed = layout;
    std::optional<LinearPass> coarse;
    if (level_scale != 1) {
      pressed.mesh = levels_mesh_settings(layout.mesh, level_scale);
      coarse = linear_pass(pressed, lattice, use_cache, &settings);
    }
    const SweepData& grid = coarse ? coarse->level_sweep : pass.level_sweep;
    const SweepData corrected = finite_strain_sweep_for(pressed, levels->model, grid, settings, use_cache).data;
    out.table = with_finite_strain_levels(out.table, corrected, 24, coarse ? &coarse->table : nullptr);
  }
  store_in_cache(out.path, key.str() + serialize(out.table));
  out.table = scaled_to_modulus(std::move(out.table), layout.material.youngs_modulus_MPa);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

CachedNetwork network_for(const Layout& layout, const CachedResponse& response, const NetworkSettings& settings, const VolumeNoise& noise,
                          bool use_cache) {
  const auto start = std::chrono::steady_clock::now();
  std::ostringstream key;
  key.precision(17);
  key << "cavsim-network-v1 table " << response.path << " E " << layout.material.youngs_modulus_MPa << " noise " << noise.relative << ' ' << noise.floor_uL
      << " epochs " << settings.epochs << " batch " << settings.batch << " rate " << settings.learning_rate << " seed " << settings.seed << " hidden";
  for (int width : settings.hidden) key << ' ' << width;
  key << '\n';
  const std::string path = cache_dir() + "/network-" + hex_digest(key.str()) + ".bin";
  CachedNetwork out;
  const std::string& guard = key.str();
  if (use_cache) {
    if (const auto payload = cached_payload(path, guard); payload && NeuralNetwork::deserialize(*payload, out.network)) {
      out.from_cache = true;
      out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      return out;
    }
  }
  std::mt19937 random(settings.seed);
  std::normal_distribution<double> gauss;
  std::vector<Eigen::VectorXd> inputs;
  std::vector<Eigen::Vector3d> targets;
  for (const SweepGrid& grid : paper_protocol().grids) {
    if (grid.set != "train") continue;
    for (double force : grid.levels_N)
      for (int j = 0; j < grid.ny; ++j)
        for (int i = 0; i < grid.nx; ++i) {
          const Vec2 at = lattice_point_mm(layout.sampling, grid.nx, grid.ny, i, j);
          if (!on_touch_surface(layout, at)) continue;
          Eigen::VectorXd volumes = force * interpolate(response.table, at, force).value;
          for (int c = 0; c < volumes.size(); ++c) volumes[c] += (noise.relative * std::abs(volumes[c]) + noise.floor_uL) * gauss(random);
          inputs.push_back(volumes);
          targets.emplace_back(at[0], at[1], force);
        }
  }
  Eigen::MatrixXd x(inputs.size(), response.table.cavities), y(inputs.size(), 3);
  for (size_t k = 0; k < inputs.size(); ++k) x.row(k) = inputs[k].transpose(), y.row(k) = targets[k].transpose();
  out.network = NeuralNetwork::train(x, y, settings);
  out.samples = static_cast<int>(inputs.size());
  store_in_cache(path, guard + out.network.serialize());
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

CachedSweep finite_strain_sweep_for(const Layout& layout, Model model, const SweepData& linear, const SweepSettings& settings, bool use_cache) {
  std::ostringstream key;
  key.precision(17);
  // v2: pressed with the punch's side wall.
  key << "cavsim-finite-strain-sweep-v2 mesh " << mesh_cache_key(MeshRequest{layout, {}}) << " E " << layout.material.youngs_modulus_MPa << " nu "
      << layout.material.poisson_ratio << " volumetric " << layout.mesh.volumetric << " diameter " << layout.indenter.diameter_mm << " model "
      << model_name(model) << " budget " << settings.newton_budget_per_position << " keep_going " << settings.keep_going
      << (settings.linear_reference ? " linear_reference" : "") << (settings.calibrate_level_depths ? " calibrated_levels" : "") << " levels";
  // Depths to 10 digits: round-off of the linear solve (summation order) must not miss the cache.
  key.precision(10);
  for (const SweepLevel& l : linear.levels) key << ' ' << l.grid << ':' << l.level << ':' << l.depth_mm;
  key << " positions";
  for (const SweepPoint& p : linear.points)
    if (p.level == 0) key << ' ' << p.grid << ':' << p.at_mm[0] << ',' << p.at_mm[1];
  key << '\n';
  CachedSweep out;
  out.path = cache_dir() + "/sweep-" + hex_digest(key.str()) + ".bin";
  out.data = linear;
  if (use_cache) {
    if (const auto payload = cached_payload(out.path, key.str()); payload && deserialize_finite_strain_points(*payload, out.data)) {
      out.from_cache = true;
      return out;
    }
  }
  // The journal lets a sweep of hours that was stopped resume (sim/indentation_sweep.hpp);
  // once the result is stored it is of no more use.
  SweepSettings journaled = settings;
  if (use_cache) journaled.journal_path = out.path.substr(0, out.path.size() - 4) + ".journal";
  out.data = run_nonlinear_sweep(layout, model, linear, journaled, use_cache);
  // The journal goes only once the result is stored: it is all that is kept otherwise.
  if (store_in_cache(out.path, key.str() + serialize_finite_strain_points(out.data)) && use_cache) {
    std::error_code ignored;
    std::filesystem::remove(journaled.journal_path, ignored);
    std::filesystem::remove(journaled.journal_path + ".levels", ignored);
  }
  return out;
}

}  // namespace cavsim
