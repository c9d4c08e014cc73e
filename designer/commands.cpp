#include "designer/commands.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string_view>
#include <sstream>
#include <sys/personality.h>
#include <unistd.h>
#include <utility>

#include "designer/response_cache.hpp"
#include "layouts/layouts.hpp"
#include "layouts/messages.hpp"
#include "mesher/mesher.hpp"
#include "reports/deformed_output.hpp"
#include "reports/output_files.hpp"
#include "reports/sweep_report.hpp"
#include "sim/cavity_volume.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/inverse.hpp"
#include "sim/linear_static.hpp"
#include "sim/nonlinear_static.hpp"
#include "sim/trace.hpp"

namespace cavsim {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

nlohmann::json per_cavity(const Layout& layout, const std::vector<double>& values) {
  nlohmann::json out = nlohmann::json::object();
  for (size_t c = 0; c < layout.cavities.size(); ++c) out[layout.cavities[c].name] = values[c];
  return out;
}

nlohmann::json mesh_summary(const MeshResult& meshed) {
  const TetMesh& m = meshed.mesh;
  return {{"nodes", m.node_count()},
          {"elements", m.tet_count()},
          {"order", m.order},
          {"quality", {{"min_shape", m.quality.min_shape}, {"mean_shape", m.quality.mean_shape}, {"min_jacobian_ratio", m.quality.min_jacobian_ratio}}},
          {"cache", {{"hit", meshed.from_cache}, {"key", meshed.cache_key}}}};
}

// "NAME=UL,..." -> one finite value per cavity of the layout, in layout order.
Eigen::VectorXd parse_volumes(const Layout& layout, const std::string& text) {
  const int n = static_cast<int>(layout.cavities.size());
  Eigen::VectorXd volumes(n);
  std::vector<bool> seen(n, false);
  for (const std::string& item : split(text)) {
    if (item.empty()) throw InputError("--volumes: an empty item in \"" + text + "\" (expected NAME=UL,NAME=UL,...)");
    const size_t eq = item.find('=');
    if (eq == std::string::npos) throw InputError("--volumes: expected NAME=UL, got \"" + item + "\"");
    const std::string name = trim(item.substr(0, eq)), value = trim(item.substr(eq + 1));
    int c = -1;
    for (int k = 0; k < n; ++k)
      if (layout.cavities[k].name == name) c = k;
    if (c < 0) throw InputError("--volumes: " + layout.source + " has no cavity named \"" + name + "\"");
    if (seen[c]) throw InputError("--volumes: cavity \"" + name + "\" given twice");
    char* end = nullptr;
    const double v = std::strtod(value.c_str(), &end);
    if (value.empty() || *end != '\0' || !std::isfinite(v) || std::abs(v) > 1e6)
      throw InputError("--volumes: " + name + ": expected a finite number of uL (|value| <= 1e6), got \"" + value + "\"");
    volumes[c] = v;
    seen[c] = true;
  }
  for (int k = 0; k < n; ++k)
    if (!seen[k]) throw InputError("--volumes: missing cavity \"" + layout.cavities[k].name + "\"");
  return volumes;
}

void check_deformed_path(const std::string& path) {
  const auto has_suffix = [&](const char* suffix) { return path.size() > 4 && path.compare(path.size() - 4, 4, suffix) == 0; };
  if (!path.empty() && !has_suffix(".vtu") && !has_suffix(".msh")) throw InputError("--deformed: " + path + ": expected a .vtu or .msh file name");
}

RigidIndenter indenter_of(const Layout& layout) {
  const Indenter& shape = layout.indenter;
  return shape.shape == Indenter::Shape::sphere ? RigidIndenter::sphere(shape.radius_mm, shape.bonded, shape.friction)
                                                : RigidIndenter::flat(shape.diameter_mm / 2, shape.edge_radius_mm, shape.bonded, shape.friction);
}

// The mesh of one press at `at`: it follows the rim of a flat punch; under a sphere it is
// refined out to a little beyond the Hertz contact radius expected for the load.
MeshResult mesh_for_press(const Layout& layout, const Vec2& at, const RigidIndenter& indenter, const IndentControl& control, bool use_cache) {
  double refined_radius = indenter.radius_mm;
  if (indenter.shape == RigidIndenter::Shape::sphere) {
    const double modulus = layout.material.youngs_modulus_MPa / (1 - layout.material.poisson_ratio * layout.material.poisson_ratio);
    const double hertz_radius = control.kind == IndentControl::Kind::depth ? std::sqrt(indenter.radius_mm * control.value)
                                                                           : std::cbrt(0.75 * control.value * indenter.radius_mm / modulus);
    refined_radius = std::clamp(1.25 * hertz_radius, 0.05 * indenter.radius_mm, indenter.radius_mm);
  }
  return mesh_layout(MeshRequest{layout, {Footprint{at, refined_radius, 0}}}, use_cache);
}

// Progress and log lines of the commands go to stderr, one per call.
void print_line_to_stderr(const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); }

// The presses of `model` to each control in turn along one press path, and the deformed
// mesh of the last when deformed_path is not empty.
std::vector<IndentResult> press_and_write(const TetMesh& mesh, const Layout& layout, const Vec2& at, const RigidIndenter& indenter,
                                          const std::vector<IndentControl>& controls, Model model, const std::string& deformed_path, const NewtonSettings& newton) {
  const Volumetric volumetric = parse_volumetric(layout.mesh.volumetric);
  std::vector<IndentResult> results;
  if (model == Model::linear && indenter.sharp() && indenter.frictionless()) {
    // The sharp flat punch on the linear model: its contact set is the footprint, and one
    // solve for a unit depth serves every level, scaled.
    const IndentResult unit = indent_flat_punch(make_linear_body(mesh, layout.material, volumetric), at, indenter.radius_mm, {IndentControl::Kind::depth, 1.0});
    for (const IndentControl& control : controls) results.push_back(scaled_linear_press(unit, control));
    if (!deformed_path.empty())
      write_deformed_mesh(deformed_path, mesh, results.back().displacement_mm, linear_element_stress(mesh, layout.material, volumetric, results.back().displacement_mm));
    return results;
  }
  const NonlinearBody body(mesh, layout.material, volumetric, model);
  PressPath path(body, at, indenter, newton);
  for (const IndentControl& control : controls) results.push_back(path.press_to(control));
  if (!deformed_path.empty()) write_deformed_mesh(deformed_path, mesh, results.back().displacement_mm, body.element_stress(results.back().displacement_mm));
  return results;
}

}  // namespace

std::pair<int, int> parse_grid(const std::string& text, const std::string& key) {
  int nx = 0, ny = 0;
  char x = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &nx, &x, &ny, &extra) != 3 || (x != 'x' && x != 'X') || nx < 1 || ny < 1 || nx > 1000 || ny > 1000)
    throw InputError(key + ": expected NxM with 1 <= N, M <= 1000, got \"" + text + "\"");
  return {nx, ny};
}

namespace {
void reexec_for_speed_and_reproducibility(char** argv) {
  if (std::getenv("CAVSIM_REEXECUTED")) return;  // at most once, whatever the sandbox reports
  ::setenv("CAVSIM_REEXECUTED", "1", 1);
  const int persona = ::personality(0xffffffff);
  const bool randomised = persona != -1 && !(persona & ADDR_NO_RANDOMIZE);
  const bool default_malloc = !std::getenv("GLIBC_TUNABLES");
  if (!randomised && !default_malloc) return;
  if (default_malloc) ::setenv("GLIBC_TUNABLES", "glibc.malloc.hugetlb=1", 1);
  // Idle threads sleep instead of spinning (OpenBLAS's spin for about 0.1 s after every
  // call, OpenMP's at barriers): the same wall time alone, a quarter less CPU time (the
  // corotational 3 N press at the pad's centre: about 12 s either way, 18.5 against 24 s
  // user + system), a little faster beside another process. Both are read when the
  // libraries load, hence here, before the re-execution; a caller's setting is kept.
  ::setenv("OPENBLAS_THREAD_TIMEOUT", "4", 0);
  ::setenv("OMP_WAIT_POLICY", "passive", 0);
  // A sandbox may refuse the personality change: then only the malloc setting applies, and
  // the loop guard is GLIBC_TUNABLES alone.
  if (randomised && ::personality(persona | ADDR_NO_RANDOMIZE) == -1 && !default_malloc) return;
  ::execv("/proc/self/exe", argv);
}
}  // namespace

void start_process(char** argv) {
  reexec_for_speed_and_reproducibility(argv);
  std::error_code ec;
  const auto program = std::filesystem::read_symlink("/proc/self/exe", ec);
  // Unknown own path: no worker (the first mesh then says so), never a bare name looked up
  // in the working directory.
  use_mesh_worker(ec ? std::string() : (program.parent_path() / "cavsim-mesh-worker").string());
}

Layout load_layout_with(const std::string& path, const MeshOverrides& overrides) {
  Layout layout = load_layout(path);
  if (overrides.size_mm) {
    const double size = *overrides.size_mm;
    if (!(size > 0) || !std::isfinite(size)) throw InputError("--size: must be a positive number of mm");
    layout.mesh = scaled_element_sizes(layout.mesh, size / layout.mesh.size_mm);
    layout.mesh.size_mm = size;  // exactly as given
    try {
      validate_layout(layout);  // the scaled sizes meet the layout's rules too
    } catch (const InputError& e) {
      throw InputError("--size " + format_number(size) + ": " + e.what());
    }
  }
  if (overrides.order) {
    if (*overrides.order != 1 && *overrides.order != 2) throw InputError("--order: must be 1 or 2");
    layout.mesh.order = *overrides.order;
  }
  return layout;
}

nlohmann::json run_mesh(const MeshCommand& command) {
  const auto start = Clock::now();
  MeshRequest request{load_layout_with(command.layout_path, command.mesh), {}};
  const MeshResult meshed = mesh_layout(request, command.mesh.use_cache);
  const Layout& layout = request.layout;
  nlohmann::json out = mesh_summary(meshed);
  out["layout"] = layout.name;
  out["cavities"] = nlohmann::json::object();
  for (size_t c = 0; c < layout.cavities.size(); ++c) out["cavities"][layout.cavities[c].name] = {{"volume_uL", cavity_volume_mm3(meshed.mesh, meshed.mesh.cavities[c])}};
  const Eigen::Vector3d lo = meshed.mesh.nodes_mm.rowwise().minCoeff(), hi = meshed.mesh.nodes_mm.rowwise().maxCoeff();
  out["bounds_mm"] = {{lo[0], lo[1], lo[2]}, {hi[0], hi[1], hi[2]}};
  out["sampling"] = {{"origin_mm", layout.sampling.origin_mm}, {"size_mm", layout.sampling.size_mm}};
  if (!command.msh_out.empty()) {
    copy_file_atomically(meshed.msh_path, command.msh_out);
    out["msh"] = command.msh_out;
  }
  out["seconds"] = {{"mesh", meshed.seconds}, {"total", seconds_since(start)}};
  return out;
}

nlohmann::json run_pressurize(const PressurizeCommand& command) {
  const auto start = Clock::now();
  MeshRequest request{load_layout_with(command.layout_path, command.mesh), {}};
  const Layout& layout = request.layout;
  int cavity = -1;
  for (size_t c = 0; c < layout.cavities.size(); ++c)
    if (layout.cavities[c].name == command.cavity) cavity = static_cast<int>(c);
  if (cavity < 0) throw InputError("--cavity: " + command.layout_path + " has no cavity named \"" + command.cavity + "\"");
  if (!std::isfinite(command.pressure_kPa) || std::abs(command.pressure_kPa) > 1e6)
    throw InputError("--pressure: must be a finite number of kPa, |p| <= 1e6 (1 GPa; silicone bursts long before)");
  const Model model = parse_model(command.model);
  check_deformed_path(command.deformed_path);
  const MeshResult meshed = mesh_layout(request, command.mesh.use_cache);
  const auto solve_start = Clock::now();
  const Volumetric volumetric = parse_volumetric(layout.mesh.volumetric);
  PressurizeResult result;
  if (model == Model::linear) {
    result = pressurize(make_linear_body(meshed.mesh, layout.material, volumetric), cavity, command.pressure_kPa * 1e-3);
    if (!command.deformed_path.empty())
      write_deformed_mesh(command.deformed_path, meshed.mesh, result.displacement_mm, linear_element_stress(meshed.mesh, layout.material, volumetric, result.displacement_mm));
  } else {
    const NonlinearBody body(meshed.mesh, layout.material, volumetric, model);
    result = pressurize_nonlinear(body, cavity, command.pressure_kPa * 1e-3);
    if (!command.deformed_path.empty()) write_deformed_mesh(command.deformed_path, meshed.mesh, result.displacement_mm, body.element_stress(result.displacement_mm));
  }
  nlohmann::json out = mesh_summary(meshed);
  out["layout"] = layout.name;
  out["model"] = model_name(model);
  out["cavity"] = command.cavity;
  out["pressure_kPa"] = command.pressure_kPa;
  out["volume_change_uL"] = per_cavity(layout, result.volume_change_uL);
  out["newton_iterations"] = result.newton_iterations;
  out["factorizations"] = result.factorizations;
  out["load_steps"] = result.load_steps;
  out["residual"] = result.residual_N;
  if (model != Model::linear) out["folded_elements"] = result.folded_elements;
  if (!command.deformed_path.empty()) out["deformed"] = command.deformed_path;
  out["seconds"] = {{"mesh", meshed.seconds}, {"solve", seconds_since(solve_start)}, {"total", seconds_since(start)}};
  return out;
}

nlohmann::json run_indent(const IndentCommand& command) {
  const auto start = Clock::now();
  Layout layout = load_layout_with(command.layout_path, command.mesh);
  check_indent_point(layout, command.at_mm, "--at");
  if (command.depths_mm.empty() == command.forces_N.empty()) throw InputError("indent: give exactly one of --depth and --force");
  const bool by_depth = !command.depths_mm.empty();
  const std::vector<double>& values = by_depth ? command.depths_mm : command.forces_N;
  for (double value : values)
    if (!(value >= 0) || !std::isfinite(value) || (!by_depth && value > 1e6))
      throw InputError(std::string(by_depth ? "--depth: every value must be a finite number >= 0" : "--force: every value must be a finite number from 0 to 1e6 N"));
  const double thickness_mm = layout.body.top_z_mm();
  if (by_depth)
    for (double value : values)
      if (value >= thickness_mm)
        throw InputError("--depth: " + format_number(value) + " mm is not less than the body's thickness (" + format_number(thickness_mm) + " mm)");
  const Model model = parse_model(command.model);
  check_finite_strain_options(false, command.newton_budget_given, model != Model::linear, "--model");
  const int newton_budget = checked_newton_budget(command.newton_budget);
  check_deformed_path(command.deformed_path);
  const RigidIndenter indenter = indenter_of(layout);
  std::vector<IndentControl> controls;
  for (double value : values) controls.push_back({by_depth ? IndentControl::Kind::depth : IndentControl::Kind::force, value});
  // The mesh is refined for the largest load (a sphere's contact grows with it).
  const IndentControl largest{controls.front().kind, *std::max_element(values.begin(), values.end())};
  const MeshResult meshed = mesh_for_press(layout, command.at_mm, indenter, largest, command.mesh.use_cache);
  const auto solve_start = Clock::now();
  NewtonSettings newton;
  if (command.newton_log) newton.log = print_line_to_stderr;
  newton.max_total_iterations = newton_budget;
  const std::vector<IndentResult> results = press_and_write(meshed.mesh, layout, command.at_mm, indenter, controls, model, command.deformed_path, newton);
  // Newton's counters are totals along the path, up to each level.
  const auto level = [&](const IndentResult& result) {
    nlohmann::json out;
    out["depth_mm"] = result.depth_mm;
    out["force_N"] = result.force_N;
    out["volume_change_uL"] = per_cavity(layout, result.volume_change_uL);
    out["contact_area_mm2"] = result.contact_area_mm2;
    out["newton_iterations"] = result.newton_iterations;
    out["factorizations"] = result.factorizations;
    out["depth_steps"] = result.depth_steps;
    out["residual"] = result.residual_N;
    if (model != Model::linear) out["folded_elements"] = result.folded_elements;
    if (result.held_contact.load_steps > 0)
      out["held_contact"] = {{"load_steps", result.held_contact.load_steps},
                             {"max_penetration_mm", result.held_contact.max_penetration_mm},
                             {"max_nodes_to_release", result.held_contact.max_nodes_to_release}};
    return out;
  };
  nlohmann::json out = mesh_summary(meshed);
  out["layout"] = layout.name;
  out["model"] = model_name(model);
  out["x_mm"] = command.at_mm[0];
  out["y_mm"] = command.at_mm[1];
  out.update(level(results.back()));
  if (results.size() > 1) {
    out["levels"] = nlohmann::json::array();
    for (const IndentResult& result : results) out["levels"].push_back(level(result));
  }
  if (!command.deformed_path.empty()) out["deformed"] = command.deformed_path;
  out["seconds"] = {{"mesh", meshed.seconds}, {"solve", seconds_since(solve_start)}, {"total", seconds_since(start)}};
  return out;
}

int checked_jobs(int jobs) {
  if (jobs < 0) throw InputError("--jobs: must be >= 0 (0: one per core)");
  return jobs;
}

int checked_newton_budget(int budget) {
  if (budget < 0) throw InputError("--newton-budget: must be >= 0 (0: no limit)");
  return budget;
}

void check_finite_strain_options(bool jobs_given, bool newton_budget_given, bool finite_strain, const std::string& models) {
  for (const auto& [given, option] : {std::pair{jobs_given, "--jobs"}, std::pair{newton_budget_given, "--newton-budget"}})
    if (given && !finite_strain)
      throw InputError(std::string(option) + ": only with " + models + " corotational or neohookean (linear presses run in one process, without Newton iterations)");
}

std::string newton_budget_help(const std::string& over_it) {
  return "finite-strain models: Newton iterations a position may spend on all its levels; a position over it " + over_it + " (default " +
         std::to_string(SweepSettings{}.newton_budget_per_position) + ", 0: no limit)";
}

nlohmann::json run_sweep(const SweepCommand& command) {
  const auto start = Clock::now();
  const Layout layout = load_layout_with(command.layout_path, command.mesh);
  if (command.out_dir.empty()) throw InputError("--out: a directory for the sweep report is required");
  SweepProtocol protocol;
  if (!command.grid.empty()) {
    const auto [nx, ny] = parse_grid(command.grid, "--grid");
    protocol = {"grid " + command.grid, {{"grid", nx, ny, command.levels_N.empty() ? std::vector<double>{3.0} : command.levels_N}}};
  } else if (command.protocol == "paper") {
    if (!command.levels_N.empty()) throw InputError("--levels: only with --grid (the paper protocol fixes its levels)");
    protocol = paper_protocol();
  } else {
    throw InputError("--protocol: unknown protocol \"" + command.protocol + "\" (expected paper)");
  }
  const Model model = parse_model(command.model);
  SweepSettings settings;
  std::tie(settings.map_nx, settings.map_ny) = parse_grid(command.map_grid, "--map-grid");
  settings.map_force_N = command.map_force_N;
  settings.jobs = checked_jobs(command.jobs);
  settings.newton_budget_per_position = checked_newton_budget(command.newton_budget);
  if (command.level_depths != "linear" && command.level_depths != "calibrated")
    throw InputError("--level-depths: unknown value \"" + command.level_depths + "\" (expected linear or calibrated)");
  settings.calibrate_level_depths = command.level_depths == "calibrated";
  if (settings.calibrate_level_depths && model == Model::linear)
    throw InputError("--level-depths calibrated: only with --model corotational or neohookean (the linear sweep's depths are its own)");
  if (command.keep_going && model == Model::linear)
    throw InputError("--keep-going: only with --model corotational or neohookean (the linear fast path does not fail per press)");
  settings.keep_going = command.keep_going;
  check_finite_strain_options(command.jobs_given, command.newton_budget_given, model != Model::linear, "--model");
  validate_sweep(protocol, settings);
  if (command.progress) settings.progress = print_line_to_stderr;

  // No footprint: the sweep's mesh serves every punch position.
  const MeshResult meshed = mesh_layout(MeshRequest{layout, {}}, command.mesh.use_cache);
  const auto assemble_start = Clock::now();
  const LinearBody body = make_linear_body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric));
  const double assemble_s = seconds_since(assemble_start);
  const SweepData linear = run_linear_sweep(layout, condense_for_sweep(layout, body, settings), protocol, settings);
  // A finite-strain sweep presses at the linear sweep's level depths (or calibrated ones)
  // and keeps its maps; it is cached, and a stopped one resumes from its journal.
  const CachedSweep finite = model == Model::linear ? CachedSweep{} : finite_strain_sweep_for(layout, model, linear, settings, command.mesh.use_cache);
  const SweepData& data = model == Model::linear ? linear : finite.data;
  if (model != Model::linear && data.points.empty()) {
    std::string first = data.failures.empty() ? "none recorded" : data.failures.front();
    if (first.rfind("sweep: ", 0) == 0) first.erase(0, 7);
    throw NumericalError("sweep: no press converged with the " + model_name(model) + " model (one of the failures: " + first + ")");
  }

  const auto report_start = Clock::now();
  nlohmann::json out;
  out["layout"] = layout.name;
  out["source"] = layout.source;
  out["model"] = model_name(model);
  out["protocol"] = protocol.name;
  out["mesh"] = mesh_summary(meshed);
  out["condensed_dofs"] = data.condensed_dofs;
  if (model != Model::linear) {
    out["maps_model"] = "linear";
    out["level_depths_from"] = settings.calibrate_level_depths ? "calibrated: the " + model_name(model) + " press of one position per grid at its linear force"
                                                               : "the linear sweep (mean force nominal there)";
    out["newton_iterations"] = data.newton_iterations;
    out["jobs"] = data.jobs;
    out["newton_budget"] = settings.newton_budget_per_position;
    out["finite_strain_from_cache"] = finite.from_cache;
    if (settings.calibrate_level_depths) out["calibration_notes"] = data.calibration_notes;
    out["resumed_positions"] = data.resumed_positions;
    out["keep_going"] = settings.keep_going;
    out["failed_presses"] = data.failures;
  }
  out["indentations"] = data.points.size();
  out["grids"] = nlohmann::json::array();
  for (const SweepGrid& g : protocol.grids) {
    const double dx = g.nx > 1 ? layout.sampling.size_mm[0] / (g.nx - 1) : 0, dy = g.ny > 1 ? layout.sampling.size_mm[1] / (g.ny - 1) : 0;
    out["grids"].push_back({{"set", g.set}, {"nx", g.nx}, {"ny", g.ny}, {"spacing_mm", {dx, dy}}, {"levels_N", g.levels_N}});
  }
  out["levels"] = nlohmann::json::array();
  for (const SweepLevel& l : data.levels) {
    const SweepGrid& g = protocol.grids[l.grid];
    // A level whose every press failed (--keep-going) has no force statistics: null.
    const auto statistic = [&](double value) { return l.points > 0 ? nlohmann::json(value) : nlohmann::json(nullptr); };
    out["levels"].push_back({{"set", g.set}, {"grid", std::to_string(g.nx) + "x" + std::to_string(g.ny)}, {"level", l.level}, {"nominal_force_N", l.nominal_N},
                             {"depth_mm", l.depth_mm}, {"mean_force_N", statistic(l.mean_force_N)}, {"min_force_N", statistic(l.min_force_N)},
                             {"max_force_N", statistic(l.max_force_N)}, {"points", l.points}});
  }
  const std::vector<MapLayer> layers = sensing_layers(layout, data.map);
  out["maps"] = nlohmann::json::object();
  for (const MapLayer& layer : layers) out["maps"][layer.key] = layer_statistics(layer);
  out["map_settings"] = {{"nx", settings.map_nx}, {"ny", settings.map_ny}, {"force_N", settings.map_force_N},
                         {"threshold_uL_per_s", layout.sensor.detection.threshold_uL_per_s},
                         {"response_time_s", layout.sensor.detection.response_time_s}, {"noise_relative", layout.sensor.noise.relative},
                         {"noise_floor_uL", layout.sensor.noise.floor_uL}};
  const std::string dir = command.out_dir;
  out["out_dir"] = dir;
  out["index_html"] = dir + "/index.html";
  out["files"] = {{"points_csv", "points.csv"}, {"summary_json", "summary.json"}, {"index_html", "index.html"}, {"maps", nlohmann::json::array()}};
  std::vector<std::pair<std::string, std::string>> files = {{"points.csv", sweep_points_csv(layout, data)}};
  for (const MapLayer& layer : layers) {
    files.emplace_back(layer.file, heatmap_svg(layout, data.map, layer));
    out["files"]["maps"].push_back(layer.file);
  }
  out["seconds"] = {{"mesh", meshed.seconds}, {"assemble", assemble_s}, {"factorize", data.seconds.factorize_s}, {"condense", data.seconds.condense_s},
                    {"points", data.seconds.points_s}, {"maps", data.seconds.maps_s}, {"report", seconds_since(report_start)}, {"total", seconds_since(start)}};
  files.emplace_back("index.html", sweep_index_html(layout, out, layers));
  files.emplace_back("summary.json", json_text(out));
  write_files_atomically(dir, files);
  // Maps of cavities this layout does not have (an earlier sweep into the same folder) would
  // sit beside this report's as if they were its own.
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    const bool map_file = name.rfind("sensitivity_", 0) == 0 && entry.path().extension() == ".svg";
    if (map_file && std::none_of(files.begin(), files.end(), [&](const auto& f) { return f.first == name; })) std::filesystem::remove(entry.path(), ec);
  }
  return out;
}

nlohmann::json run_invert(const InvertCommand& command) {
  const auto start = Clock::now();
  const Layout layout = load_layout_with(command.layout_path, command.mesh);
  const Eigen::VectorXd volumes = parse_volumes(layout, command.volumes);
  if (command.method != "model" && command.method != "opti" && command.method != "ann")
    throw InputError("--method: expected model, opti or ann, got \"" + command.method + "\"");
  // Known points: one (at_mm) or several simultaneous contacts (contacts_mm holds every --at).
  const bool points_given = !command.contacts_mm.empty() || command.at_mm;
  if (command.method == "ann" && points_given) throw InputError("--method ann: the network locates the press; with a known point --at use --method opti");
  if (command.method == "opti" && !points_given) throw InputError("--method opti: needs the contact point --at X,Y");
  if (command.method == "model" && points_given && command.method_given)
    throw InputError("--method model: locates the press; with a known point --at use --method opti (or leave --method out)");
  if (command.at_mm) check_sampled_point(layout, *command.at_mm, "--at");
  if (command.fit != "cavities" && command.fit != "total") throw InputError("--fit: expected cavities or total, got \"" + command.fit + "\"");
  if (command.fit == "total" && !points_given) throw InputError("--fit total: fits the force at a known point; give it with --at");
  if (command.fit == "total" && command.model != "linear")
    throw InputError("--fit total: the force through a finite-strain --model is fitted to every cavity; leave --fit out");
  if (command.lattice < 4 || command.lattice > 400) throw InputError("--lattice: expected 4 to 400 points per axis");
  const VolumeNoise& noise = layout.sensor.noise;
  if (volumes.cwiseAbs().maxCoeff() <= noise.floor_uL)
    throw InputError("--volumes: every volume is within the sensor's noise floor (" + format_number(noise.floor_uL) + " uL): no press to invert");
  const Model model = parse_model(command.model);
  const Model response_model = parse_model(command.response, "--response");
  check_deformed_path(command.deformed_path);
  check_levels_size_scale(command.levels_size_scale, response_model, "--levels-size-scale", "--response");
  if (command.contacts_mm.size() > 1) {
    // Simultaneous contacts add up only in the linear model.
    if (model != Model::linear || response_model != Model::linear)
      throw InputError("--at given more than once: simultaneous contacts superpose in the linear model only (leave --model and --response out)");
    if (command.fit != "cavities") throw InputError("--at given more than once: the forces are fitted to every cavity (leave --fit out)");
    if (!command.deformed_path.empty()) throw InputError("--deformed: one contact only");
    if (command.contacts_mm.size() >= static_cast<size_t>(volumes.size()) + 1)
      throw InputError("--at: " + std::to_string(command.contacts_mm.size()) + " contacts but only " + std::to_string(volumes.size()) + " cavity readings");
    for (const Vec2& at : command.contacts_mm) check_sampled_point(layout, at, "--at");
  }
  std::optional<ResponseLevels> levels;
  if (response_model != Model::linear) {
    levels = ResponseLevels{response_model, {}, command.levels_size_scale};
    if (command.progress) levels->settings.progress = [](const std::string& line) { std::fprintf(stderr, "invert: %s\n", line.c_str()); };
  }
  const CachedResponse response = response_for(layout, command.lattice, command.mesh.use_cache, levels);
  const auto invert_start = Clock::now();
  nlohmann::json out;
  if (command.contacts_mm.size() > 1) {
    const ContactForces fit = forces_at(response.table, command.contacts_mm, volumes, noise);
    out["layout"] = layout.name;
    out["model"] = "linear";
    out["method"] = "opti";
    out["fit"] = "cavities";
    out["contacts"] = nlohmann::json::array();
    for (size_t k = 0; k < command.contacts_mm.size(); ++k)
      out["contacts"].push_back({{"x_mm", command.contacts_mm[k][0]}, {"y_mm", command.contacts_mm[k][1]}, {"force_N", fit.force_N[k]}});
    out["residual_uL"] = fit.residual_uL;
    out["predicted_uL"] = per_cavity(layout, std::vector<double>(fit.predicted_uL.data(), fit.predicted_uL.data() + fit.predicted_uL.size()));
    out["chi2"] = fit.chi2;
    out["degrees_of_freedom"] = fit.degrees_of_freedom;
    out["consistent"] = fit.consistent ? nlohmann::json(*fit.consistent) : nlohmann::json(nullptr);
    out["noise"] = {{"relative", noise.relative}, {"floor_uL", noise.floor_uL}};
    out["response"] = {{"model", "linear"}, {"from_cache", response.from_cache}, {"lattice", command.lattice}, {"seconds", response.seconds}};
    out["seconds"] = {{"invert", seconds_since(invert_start)}, {"total", seconds_since(start)}};
    return out;
  }
  Inversion result;
  if (command.method == "ann") {
    const CachedNetwork net = network_for(layout, response, NetworkSettings{}, noise, command.mesh.use_cache);
    const auto predict_start = Clock::now();
    const Eigen::VectorXd estimate = net.network.predict(volumes);
    const Vec2 at = clamped_to_sampling(layout, {estimate[0], estimate[1]});
    result = score_estimate(response.table, at, std::max(0.0, estimate[2]), volumes, noise, 3);
    out["network"] = {{"from_cache", net.from_cache}, {"seconds", net.seconds}, {"predict_seconds", seconds_since(predict_start)}};
    if (!net.from_cache) out["network"]["training_presses"] = net.samples;
  } else {
    result = command.at_mm ? force_at(response.table, *command.at_mm, volumes, noise, command.fit == "total" ? ForceFit::total : ForceFit::cavities)
                           : locate(response.table, layout, volumes, noise);
  }
  const double invert_s = seconds_since(invert_start);
  const ErrorBound located_bound = result.bound;  // a nonlinear force update below keeps the point
  out["layout"] = layout.name;
  out["model"] = model_name(model);
  out["method"] = command.at_mm ? "opti" : command.method;
  if (command.at_mm) out["fit"] = command.fit;
  // The forward press that explains the volumes, on a mesh made for it: needed by a
  // nonlinear model (its force is iterated through it) and for the deformation output.
  if (model != Model::linear || !command.deformed_path.empty()) {
    if (!(result.force_N > 0)) throw NumericalError("invert: the linear estimate of the force is zero: no press to follow with the " + model_name(model) + " model");
    const auto press_start = Clock::now();
    const RigidIndenter indenter = indenter_of(layout);
    const IndentControl linear_force{IndentControl::Kind::force, result.force_N};
    const MeshResult meshed = mesh_for_press(layout, result.at_mm, indenter, linear_force, command.mesh.use_cache);
    IndentResult press;
    if (model == Model::linear) {
      press = press_and_write(meshed.mesh, layout, result.at_mm, indenter, {linear_force}, model, command.deformed_path, {}).back();
    } else {
      const NonlinearBody body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric), model);
      PressPath path(body, result.at_mm, indenter);
      const Vec2 located = result.at_mm;
      out["linear_force_N"] = result.force_N;
      result = force_at_nonlinear(path, located, volumes, noise, result.force_N, &press, command.at_mm ? 1 : 3);
      if (!command.deformed_path.empty()) write_deformed_mesh(command.deformed_path, meshed.mesh, press.displacement_mm, body.element_stress(press.displacement_mm));
      out["force_iterations"] = result.iterations;
      out["newton_iterations"] = press.newton_iterations;
      if (!command.at_mm) out["located_by"] = command.method == "ann" ? "network" : model_name(response_model) + " response table";
    }
    out["press"] = {{"depth_mm", press.depth_mm},
                    {"force_N", press.force_N},
                    {"volume_change_uL", per_cavity(layout, press.volume_change_uL)},
                    {"nodes", meshed.mesh.node_count()},
                    {"seconds", seconds_since(press_start)}};
    if (!command.deformed_path.empty()) out["deformed"] = command.deformed_path;
  }
  out["x_mm"] = result.at_mm[0];
  out["y_mm"] = result.at_mm[1];
  out["force_N"] = result.force_N;
  out["residual_uL"] = result.residual_uL;
  out["predicted_uL"] = per_cavity(layout, std::vector<double>(result.predicted_uL.data(), result.predicted_uL.data() + result.predicted_uL.size()));
  out["chi2"] = result.chi2;
  out["degrees_of_freedom"] = result.degrees_of_freedom;
  // With no more readings than unknowns every answer fits exactly: nothing to judge.
  out["consistent"] = result.consistent ? nlohmann::json(*result.consistent) : nlohmann::json(nullptr);
  // The Cramér–Rao bound at the answer (null where the estimator gives none or the readings
  // cannot tell the unknowns apart): the position only when the point was solved for.
  out["error_bound"] = nullptr;
  if (result.bound.identifiable) {
    out["error_bound"] = {{"force_N", result.bound.force_N}};
    if (!command.at_mm) out["error_bound"]["position_mm"] = located_bound.identifiable ? nlohmann::json(located_bound.position_mm) : nlohmann::json(nullptr);
  }
  out["noise"] = {{"relative", noise.relative}, {"floor_uL", noise.floor_uL}};
  out["response"] = {{"model", model_name(response_model)}, {"from_cache", response.from_cache}, {"lattice", command.lattice}, {"seconds", response.seconds}};
  if (levels) out["response"]["levels_mesh_size_scale"] = command.levels_size_scale;
  out["seconds"] = {{"invert", invert_s}, {"total", seconds_since(start)}};
  return out;
}

}  // namespace cavsim
