#include "designer/explore.hpp"

#include <nlopt.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <functional>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <random>

#include "designer/commands.hpp"
#include "designer/exploration_outputs.hpp"
#include "layouts/design_space.hpp"
#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"
#include "reports/output_files.hpp"
#include "reports/sweep_report.hpp"
#include "sim/cavity_volume.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/inverse.hpp"
#include "sim/response_table.hpp"
#include "sim/sparse_solver.hpp"
#include "sim/worker_processes.hpp"

namespace cavsim {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Model-based inversion on a held-out set: presses at the centres of the sweep grid's cells
// (between the presses and the map lattice), at every level's nominal force, read through
// the sensor's noise (seeded, the same draws for every design) and located by the
// model-based inversion on the design's map lattice. Adds
// inversion_{position_error_mm,force_error_percent}.{mean,worst}.
void add_inversion_metrics(nlohmann::json& metrics, const Layout& layout, const TouchCompliance& surface, const SweepData& data, const SweepProtocol& protocol) {
  const ResponseTable table = response_table_from_map(data.map, surface.youngs_modulus_MPa());
  const SweepGrid& grid = protocol.grids.front();
  std::mt19937 random(20261214);
  std::normal_distribution<double> gauss;
  std::vector<double> position, force;
  for (double level : grid.levels_N)
    for (int j = 0; j + 1 < grid.ny; ++j)
      for (int i = 0; i + 1 < grid.nx; ++i) {
        const Vec2 a = lattice_point_mm(layout.sampling, grid.nx, grid.ny, i, j), b = lattice_point_mm(layout.sampling, grid.nx, grid.ny, i + 1, j + 1);
        const Vec2 at{(a[0] + b[0]) / 2, (a[1] + b[1]) / 2};
        if (!on_touch_surface(layout, at)) continue;
        const PunchResponse response = surface.flat_punch(at, layout.indenter.diameter_mm / 2);
        Eigen::VectorXd volumes(response.volume_change_uL_per_mm.size());
        for (int c = 0; c < volumes.size(); ++c) {
          const double v = level * response.volume_change_uL_per_mm[c] / response.force_N_per_mm;
          volumes[c] = v + (layout.sensor.noise.relative * std::abs(v) + layout.sensor.noise.floor_uL) * gauss(random);
        }
        const Inversion found = locate(table, layout, volumes, layout.sensor.noise);
        position.push_back(std::hypot(found.at_mm[0] - at[0], found.at_mm[1] - at[1]));
        force.push_back(100 * std::abs(found.force_N - level) / level);
      }
  const auto put = [&](const std::string& key, const std::vector<double>& v) {
    if (v.empty()) {
      metrics[key + ".mean"] = nullptr;
      metrics[key + ".worst"] = nullptr;
      return;
    }
    double sum = 0;
    for (double x : v) sum += x;
    metrics[key + ".mean"] = sum / static_cast<double>(v.size());
    metrics[key + ".worst"] = *std::max_element(v.begin(), v.end());
  };
  put("inversion_position_error_mm", position);
  put("inversion_force_error_percent", force);
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// The scores of one swept design: every map statistic as "<map>.<mean|worst>", plus the
// dead-zone fraction and the total cavity volume.
nlohmann::json design_metrics(const Layout& layout, const TetMesh& mesh, const SweepData& data, double map_force_N) {
  nlohmann::json metrics = nlohmann::json::object();
  for (const MapLayer& layer : sensing_layers(layout, data.map)) {
    const nlohmann::json stats = layer_statistics(layer);
    metrics[layer.key + ".mean"] = stats["mean"];
    metrics[layer.key + ".worst"] = stats["worst"];
  }
  int on_body = 0, dead = 0;
  for (size_t i = 0; i < data.map.on_body.size(); ++i) {
    if (!data.map.on_body[i]) continue;
    ++on_body;
    if (!(data.map.min_detectable_force_N[i] <= map_force_N)) ++dead;  // no cavity sees a step of the map force
  }
  metrics["dead_zone_fraction"] = on_body ? static_cast<double>(dead) / on_body : 1.0;
  double volume = 0;
  for (const SurfacePatch& wall : mesh.cavities) volume += cavity_volume_mm3(mesh, wall);
  metrics["total_cavity_volume_uL"] = volume;
  return metrics;
}

// Every body is assembled and condensed at this modulus and then scaled to the design's
// (linear elasticity: compliance ∝ 1/E). Designs that differ only in E share one mesh and
// one factorisation, and a design's result does not depend on which design came first.
constexpr double kReferenceModulus_MPa = 1.0;

// The mesh, the body and its condensation, kept while consecutive designs share them.
struct SharedBody {
  std::string key;  // geometry, mesh settings, Poisson ratio, element: all but E
  MeshResult meshed;
  std::unique_ptr<LinearBody> body;
  std::unique_ptr<TouchCompliance> surface;
};

// The reason recorded for a design whose worker process died (killed, out of memory): not
// the design's fault, so a resume evaluates it again.
constexpr const char* kWorkerDied = "the worker process evaluating this design died (see the messages above)";

// A design's files in an exploration folder: base + ".json", its maps in the folder base.
std::string design_base(const std::string& dir, int index) { return dir + "/designs/design-" + std::to_string(index); }

// Whether a design file read back is this run's result for design `index` of `space`, with
// these parameter values and origin ("sample" or "refine"); a file of an older format, with
// mistyped fields, or of another design under this index (a refinement step numbered after
// a shorter --budget's sample) is not: it is run again.
bool is_result_of(const nlohmann::json& result, int index, const DesignSpace& space, const std::vector<double>& values, const std::string& origin) {
  if (!result.is_object()) return false;
  const auto i = result.find("index"), d = result.find("space_digest"), given = result.find("parameters"), o = result.find("origin");
  if (i == result.end() || !i->is_number_integer() || i->get<int>() != index || d == result.end() || *d != space.digest) return false;
  if (o == result.end() || *o != origin || given == result.end() || !given->is_object()) return false;
  for (size_t j = 0; j < space.parameters.size(); ++j) {
    const auto value = given->find(space.parameters[j].key);
    if (value == given->end() || !value->is_number() || value->get<double>() != values[j]) return false;
  }
  return true;
}

std::string body_key(const Layout& layout) {
  char nu[40];
  std::snprintf(nu, sizeof nu, "%.17g", layout.material.poisson_ratio);
  return mesh_cache_key(MeshRequest{layout, {}}) + " nu " + nu + " " + layout.mesh.volumetric;
}

struct Design {
  int index = 0;
  std::vector<double> values;
  std::string origin = "sample";  // or "refine"
  std::string body_key;           // "" when infeasible
};

// Evaluates designs one at a time, reusing the body of the previous design when it can.
class DesignEvaluator {
 public:
  DesignEvaluator(const DesignSpace& space, const SweepProtocol& protocol, const SweepSettings& settings, std::string dir)
      : space_(space), protocol_(protocol), settings_(settings), dir_(std::move(dir)) {}

  // The design's result object (also written to designs/design-<index>.json, atomically,
  // with its maps beside it).
  nlohmann::json evaluate(const Design& design) {
    nlohmann::json result = {{"index", design.index}, {"origin", design.origin}, {"space_digest", space_.digest}, {"parameters", nlohmann::json::object()}};
    for (size_t j = 0; j < space_.parameters.size(); ++j) result["parameters"][space_.parameters[j].key] = design.values[j];
    std::vector<std::pair<std::string, std::string>> heatmaps;  // (map key, SVG text)
    try {
      const Layout layout = design_layout(space_, design.values);
      prepare(layout);
      shared_.surface->set_youngs_modulus(layout.material.youngs_modulus_MPa);
      const SweepData data = run_linear_sweep(layout, *shared_.surface, protocol_, settings_);
      result["status"] = "ok";
      result["metrics"] = design_metrics(layout, shared_.meshed.mesh, data, settings_.map_force_N);
      result["metrics"]["min_wall_mm"] = thinnest_wall_mm(layout);
      add_inversion_metrics(result["metrics"], layout, *shared_.surface, data, protocol_);
      result["nodes"] = shared_.meshed.mesh.node_count();
      for (const MapLayer& layer : sensing_layers(layout, data.map))
        if (std::find(design_map_keys().begin(), design_map_keys().end(), layer.key) != design_map_keys().end())
          heatmaps.emplace_back(layer.key, heatmap_svg(layout, data.map, layer));
    } catch (const InputError& e) {
      result["status"] = "infeasible";
      result["reason"] = e.what();
    } catch (const NumericalError& e) {
      result["status"] = "failed";
      result["reason"] = e.what();
      shared_ = SharedBody{};
    }
    // Outside the try: a file that cannot be written is an error of the run (exit 2 with
    // one job; with several, that job's designs are recorded as failed), not a verdict
    // on the design.
    const std::string base = design_base(dir_, design.index);
    for (const auto& [key, svg] : heatmaps) write_file_atomically(base + "/" + key + ".svg", svg);
    write_file_atomically(base + ".json", json_text(result));
    return result;
  }

 private:
  void prepare(const Layout& layout) {
    const std::string key = body_key(layout);
    if (shared_.key == key) return;
    shared_ = SharedBody{};  // free the previous factor first
    Layout reference = layout;
    reference.material.youngs_modulus_MPa = kReferenceModulus_MPa;
    shared_.meshed = mesh_layout(MeshRequest{reference, {}});
    shared_.body = std::make_unique<LinearBody>(make_linear_body(shared_.meshed.mesh, reference.material, parse_volumetric(reference.mesh.volumetric)));
    shared_.surface = std::make_unique<TouchCompliance>(condense_for_sweep(reference, *shared_.body, settings_));
    shared_.key = key;
  }

  const DesignSpace& space_;
  SweepProtocol protocol_;
  SweepSettings settings_;
  std::string dir_;
  SharedBody shared_;
};

// What the refinement added, and why it stopped.
struct Refinement {
  std::vector<nlohmann::json> results;
  std::string stop;
};

// Nelder–Mead (NLopt) on the space's range parameters, scaled to [0, 1], from the best
// sampled design; the objective is its score against the sample's scales. Parameters given
// as lists stay at the start design's values. Every new point is a normal design
// evaluation, numbered after the sample; a point already evaluated is not evaluated again.
Refinement refine(const DesignSpace& space, DesignEvaluator& evaluator, const std::vector<nlohmann::json>& sample, int first_index) {
  const std::vector<ObjectiveScale> scales = objective_scales(space.objectives, sample);
  const nlohmann::json* start = nullptr;
  double best = std::numeric_limits<double>::infinity();
  for (const nlohmann::json& r : sample)
    if (const double s = design_score(r, space.objectives, scales); s < best) best = s, start = &r;
  if (!start) return {{}, "no ok design in the sample has a value for every objective"};
  std::vector<int> moving;
  for (size_t j = 0; j < space.parameters.size(); ++j)
    if (space.parameters[j].continuous) moving.push_back(static_cast<int>(j));
  struct Context {
    const DesignSpace& space;
    DesignEvaluator& evaluator;
    const std::vector<ObjectiveScale>& scales;
    const std::vector<nlohmann::json>& sample;
    const std::vector<int>& moving;
    std::vector<double> base;
    Refinement refinement;
    int next_index;
    nlopt_opt optimizer = nullptr;
    std::exception_ptr failure;  // an exception of the objective, rethrown after NLopt returns
  } context{space, evaluator, scales, sample, moving, {}, {}, first_index, nullptr, nullptr};
  for (const DesignParameter& p : space.parameters) context.base.push_back((*start)["parameters"][p.key].get<double>());
  static constexpr auto evaluate_step = [](unsigned n, const double* x, Context& c) -> double {
    Design design{c.next_index, c.base, "refine", ""};
    for (unsigned k = 0; k < n; ++k) {
      const DesignParameter& p = c.space.parameters[c.moving[k]];
      design.values[c.moving[k]] = p.low + std::clamp(x[k], 0.0, 1.0) * (p.high - p.low);
    }
    const auto same_design = [&](const nlohmann::json& r) {
      for (size_t j = 0; j < c.space.parameters.size(); ++j)
        if (r["parameters"][c.space.parameters[j].key].get<double>() != design.values[j]) return false;
      return true;
    };
    const nlohmann::json* known = nullptr;
    for (const std::vector<nlohmann::json>* list : {&c.sample, static_cast<const std::vector<nlohmann::json>*>(&c.refinement.results)})
      for (const nlohmann::json& r : *list)
        if (!known && same_design(r)) known = &r;
    if (!known) {
      if (static_cast<int>(c.refinement.results.size()) >= c.space.refine_evaluations) {
        nlopt_force_stop(c.optimizer);
        return 1e3;
      }
      ++c.next_index;
      c.refinement.results.push_back(c.evaluator.evaluate(design));
      known = &c.refinement.results.back();
    }
    const double score = design_score(*known, c.space.objectives, c.scales);
    return std::isfinite(score) ? score : 1e3;  // an infeasible step is a wall, not an error
  };
  // Exceptions must not unwind through NLopt's C frames: the objective stops the optimiser
  // and the exception is rethrown once NLopt has returned and been destroyed.
  const auto objective = [](unsigned n, const double* x, double*, void* data) -> double {
    Context& c = *static_cast<Context*>(data);
    try {
      return evaluate_step(n, x, c);
    } catch (...) {
      c.failure = std::current_exception();
      nlopt_force_stop(c.optimizer);
      return 1e3;
    }
  };
  const unsigned n = static_cast<unsigned>(moving.size());
  context.optimizer = nlopt_create(NLOPT_LN_NELDERMEAD, n);
  std::vector<double> x(n), lower(n, 0.0), upper(n, 1.0), step(n, 0.15);
  for (unsigned k = 0; k < n; ++k) {
    const DesignParameter& p = space.parameters[moving[k]];
    x[k] = (context.base[moving[k]] - p.low) / (p.high - p.low);
  }
  nlopt_set_lower_bounds(context.optimizer, lower.data());
  nlopt_set_upper_bounds(context.optimizer, upper.data());
  nlopt_set_initial_step(context.optimizer, step.data());
  nlopt_set_maxeval(context.optimizer, 20 * space.refine_evaluations + 20);  // revisits are free; this only bounds them
  nlopt_set_xtol_abs1(context.optimizer, 1e-4);
  nlopt_set_min_objective(context.optimizer, objective, &context);
  double value = 0;
  // Every evaluated design is in the results whatever the stop reason.
  const nlopt_result code = nlopt_optimize(context.optimizer, x.data(), &value);
  nlopt_destroy(context.optimizer);
  if (context.failure) std::rethrow_exception(context.failure);
  context.refinement.stop = code == NLOPT_FORCED_STOP      ? "evaluation budget used"
                            : code == NLOPT_XTOL_REACHED   ? "converged (parameter change below 1e-4 of the ranges)"
                            : code == NLOPT_MAXEVAL_REACHED ? "revisited known designs too often"
                                                           : std::string("NLopt stopped: ") + nlopt_result_to_string(code);
  return context.refinement;
}

}  // namespace

nlohmann::json run_explore(const ExploreCommand& command) {
  const auto start = Clock::now();
  const DesignSpace space = load_design_space(command.space_path);
  if (command.out_dir.empty()) throw InputError("--out: a directory for the exploration is required");
  if (command.shards < 1 || command.shard < 0 || command.shard >= command.shards) throw InputError("--shard: expected K/N with 0 <= K < N");
  if (command.budget < 0) throw InputError("--budget: must be >= 0");
  checked_jobs(command.jobs);
  const auto [gx, gy] = parse_grid(space.sweep_grid, space.source + ": sweep.grid");
  SweepSettings settings;
  std::tie(settings.map_nx, settings.map_ny) = parse_grid(space.map_grid, space.source + ": sweep.map_grid");
  const SweepProtocol protocol{"grid " + space.sweep_grid, {{"grid", gx, gy, space.levels_N}}};
  validate_sweep(protocol, settings, {space.source + ": sweep.map_grid", space.source + ": sweep (the map force)", space.source + ": sweep.levels_N"});

  std::vector<std::vector<double>> values = sample_designs(space);
  if (command.budget > 0 && static_cast<int>(values.size()) > command.budget) values.resize(command.budget);
  // Objective metrics must exist before any design is spent on them (the cavities of the
  // first feasible design name the per-cavity ones).
  for (const std::vector<double>& v : values) {
    Layout first;
    try {
      first = design_layout(space, v);
    } catch (const InputError&) {
      continue;
    }
    std::vector<std::string> known = {"dead_zone_fraction", "total_cavity_volume_uL", "min_wall_mm"};
    std::vector<std::string> maps = {"sensitivity_total_uL_per_N", "min_detectable_force_N", "position_bound_mm", "force_bound_percent",
                                     "inversion_position_error_mm", "inversion_force_error_percent"};
    for (const Cavity& c : first.cavities) maps.push_back("sensitivity_" + c.name + "_uL_per_N");
    for (const std::string& m : maps) known.push_back(m + ".mean"), known.push_back(m + ".worst");
    for (const Objective& o : space.objectives)
      if (std::find(known.begin(), known.end(), o.metric) == known.end())
        throw InputError(space.source + ": objective metric \"" + o.metric + "\" is not a metric of a design (README, Design spaces)");
    break;
  }

  // This shard's designs, minus finished ones when resuming; designs sharing a body run
  // one after the other on the same job.
  const std::string dir = command.out_dir;
  std::map<int, nlohmann::json> finished;
  std::map<std::string, std::vector<Design>> groups;
  std::vector<std::string> group_order;
  for (size_t d = 0; d < values.size(); ++d) {
    if (static_cast<int>(d % command.shards) != command.shard) continue;
    const std::string file = design_base(dir, static_cast<int>(d)) + ".json";
    if (command.resume && std::filesystem::exists(file)) {
      nlohmann::json result = nlohmann::json::parse(read_text(file), nullptr, false);
      if (is_result_of(result, static_cast<int>(d), space, values[d], "sample") && result.value("reason", "") != kWorkerDied) {
        finished[static_cast<int>(d)] = result;
        continue;
      }
    }
    Design design{static_cast<int>(d), values[d], "sample", ""};
    try {
      design.body_key = body_key(design_layout(space, values[d]));
    } catch (const InputError&) {
      design.body_key = "infeasible " + std::to_string(d);
    }
    if (!groups.count(design.body_key)) group_order.push_back(design.body_key);
    groups[design.body_key].push_back(design);
  }
  // A result file (and map folder) of a design about to run is from an earlier run: gone
  // now, it cannot be read back below, or merged, as this run's when the worker evaluating
  // the design dies.
  int pending = 0;
  for (const auto& [key, list] : groups) {
    pending += static_cast<int>(list.size());
    for (const Design& design : list) {
      const std::string base = design_base(dir, design.index);
      std::error_code ec;
      std::filesystem::remove(base + ".json", ec);
      std::filesystem::remove_all(base, ec);
    }
  }
  // A fresh run into the folder of a larger one: this shard's designs numbered past the
  // sample (an earlier --budget's, or refinement steps, which this run makes again) are
  // not of this exploration, and merge would refuse them.
  if (!command.resume) {
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir + "/designs", ec)) {
      const std::string name = entry.path().filename().string();
      int index = -1;
      char tail = 0;
      if (std::sscanf(name.c_str(), "design-%d%c", &index, &tail) < 1 || index < static_cast<int>(values.size())) continue;
      if (index % command.shards != command.shard) continue;
      std::error_code ignored;
      std::filesystem::remove_all(entry.path(), ignored);
    }
  }

  // Jobs × threads per job stays within the cores; BLAS follows the same budget. Jobs are
  // processes, not threads: OpenBLAS called from two threads at once sums in a different
  // order (measured: 1e-13 relative apart), and a file's bytes must not depend on timing.
  const int cores = available_cores();
  const int jobs = std::max(1, std::min(command.jobs > 0 ? command.jobs : cores, std::max(1, static_cast<int>(group_order.size()))));
  const int threads_per_job = std::max(1, command.jobs > 0 ? cores / command.jobs : 1);
  const auto run_groups = [&](int job, int job_count, const std::function<void()>& on_design) {
    DesignEvaluator evaluator(space, protocol, settings, dir);
    for (size_t g = static_cast<size_t>(job); g < group_order.size(); g += static_cast<size_t>(job_count))
      for (const Design& design : groups[group_order[g]]) {
        evaluator.evaluate(design);
        on_design();
      }
  };
  int done = 0;
  const auto progress = [&] {
    ++done;
    if (!command.progress) return;
    const double rate = done / std::max(since(start), 1e-9);
    std::fprintf(stderr, "explore: %d/%d designs, %.2f per minute, about %.0f s left\n", done, pending, 60 * rate, (pending - done) / rate);
  };
  if (jobs == 1) {
    omp_set_num_threads(threads_per_job);
    set_blas_threads(threads_per_job);
    run_groups(0, 1, progress);
  } else {
    const std::string failures = run_in_worker_processes(
        jobs, threads_per_job, [&](int job, const auto& send) { run_groups(job, jobs, [&] { send(""); }); },
        [&](const std::string&) {
          progress();
          return true;
        });
    if (!failures.empty()) std::fprintf(stderr, "cavsim explore: %s; their unfinished designs are recorded as failed\n", failures.c_str());
  }
  // Every pending design has a result file now, unless its worker died.
  for (const auto& [key, list] : groups)
    for (const Design& design : list) {
      const std::string file = design_base(dir, design.index) + ".json";
      nlohmann::json result = nlohmann::json::parse(read_text(file), nullptr, false);
      if (!is_result_of(result, design.index, space, design.values, design.origin)) {
        result = {{"index", design.index}, {"origin", design.origin}, {"space_digest", space.digest}, {"parameters", nlohmann::json::object()},
                  {"status", "failed"}, {"reason", kWorkerDied}};
        for (size_t j = 0; j < space.parameters.size(); ++j) result["parameters"][space.parameters[j].key] = design.values[j];
        write_file_atomically(file, json_text(result));
      }
      finished[design.index] = result;
    }
  std::vector<nlohmann::json> results;
  for (auto& [index, r] : finished) results.push_back(std::move(r));

  // Refinement needs the whole sample: only an unsharded run does it.
  int refined = 0;
  std::string refine_stop = space.refine_evaluations > 0 ? "not in a sharded run" : "";
  // A refinement that throws (a failure outside the evaluator's own error handling) still
  // leaves the summary of the sample written, then stops the run with its error; the
  // designs it evaluated have their own result files.
  std::exception_ptr refine_failure;
  if (space.refine_evaluations > 0 && command.shards == 1) {
    omp_set_num_threads(threads_per_job);
    set_blas_threads(threads_per_job);
    try {
      DesignEvaluator evaluator(space, protocol, settings, dir);
      Refinement refinement = refine(space, evaluator, results, static_cast<int>(values.size()));
      for (nlohmann::json& r : refinement.results) results.push_back(std::move(r)), ++refined;
      refine_stop = refinement.stop;
    } catch (...) {
      refine_failure = std::current_exception();
      refine_stop = "failed (the error follows the summary)";
    }
  }
  const int total = static_cast<int>(values.size()) + refined;
  const std::string suffix = command.shards > 1 ? "-shard" + std::to_string(command.shard) : "";
  nlohmann::json out = write_exploration(exploration_info(space, total), results, dir, suffix);
  out["refined"] = refined;
  if (!refine_stop.empty()) out["refine_stop"] = refine_stop;
  out["shard"] = std::to_string(command.shard) + "/" + std::to_string(command.shards);
  out["jobs"] = jobs;
  out["threads_per_job"] = threads_per_job;
  out["out_dir"] = dir;
  out["seconds"] = {{"total", since(start)}, {"per_design", pending + refined > 0 ? since(start) / (pending + refined) : 0.0}};
  if (refine_failure) std::rethrow_exception(refine_failure);
  return out;
}

nlohmann::json run_merge(const MergeCommand& command) {
  const auto start = Clock::now();
  if (command.dirs.empty()) throw InputError("merge: give the output folders of the shards");
  std::optional<ExplorationInfo> info;
  std::string info_source;
  int shards = 0;
  std::map<int, std::pair<nlohmann::json, std::string>> designs;  // index -> (result, folder)
  for (const std::string& dir : command.dirs) {
    if (!std::filesystem::is_directory(dir)) throw InputError(dir + ": not a folder");
    bool found = false;
    // In name order, so that which summary speaks first does not depend on the file system.
    std::vector<std::filesystem::path> summaries;
    for (const auto& entry : std::filesystem::directory_iterator(dir))
      if (entry.path().filename().string().rfind("summary", 0) == 0 && entry.path().extension() == ".json") summaries.push_back(entry.path());
    std::sort(summaries.begin(), summaries.end());
    for (const std::filesystem::path& summary_path : summaries) {
      const std::string path = summary_path.string();
      const nlohmann::json summary = nlohmann::json::parse(read_text(path), nullptr, false);
      if (summary.is_discarded()) throw InputError(path + ": not valid JSON");
      const ExplorationInfo here = exploration_info_from(summary, path);
      if (info && here.digest != info->digest)
        throw InputError(path + ": a shard of space \"" + here.name + "\" (digest " + here.digest + "), but " + info_source + " is of \"" + info->name +
                         "\" (digest " + info->digest + "): shards of different spaces cannot be merged");
      if (info && here.designs_total != info->designs_total)
        throw InputError(path + ": an exploration of " + std::to_string(here.designs_total) + " designs, but " + info_source + " has " +
                         std::to_string(info->designs_total) + " (another --budget, or refinement steps): merge runs of one sample");
      if (!info) info = here, info_source = path;
      found = true;
      ++shards;
    }
    if (!found) throw InputError(dir + ": no summary*.json: not the output of cavsim explore");
    const std::string folder = dir + "/designs";
    if (!std::filesystem::is_directory(folder)) continue;
    for (const auto& entry : std::filesystem::directory_iterator(folder)) {
      if (entry.path().extension() != ".json") continue;
      const nlohmann::json result = nlohmann::json::parse(read_text(entry.path().string()), nullptr, false);
      if (!result.is_object() || !result.contains("index") || !result["index"].is_number_integer() || !result.contains("space_digest") ||
          !result["space_digest"].is_string())
        throw InputError(entry.path().string() + ": not a design result (needs an integer \"index\" and a string \"space_digest\")");
      if (result["space_digest"] != info->digest)
        throw InputError(entry.path().string() + ": a design of another space (digest " + result["space_digest"].get<std::string>() + ", expected " +
                         info->digest + ")");
      // As strict as a resume (is_result_of): the index its name says, every parameter.
      const int index = result["index"].get<int>();
      if (entry.path().filename().string() != "design-" + std::to_string(index) + ".json")
        throw InputError(entry.path().string() + ": its \"index\" is " + std::to_string(index) + ", not the one its file name says");
      if (index < 0 || index >= info->designs_total)
        throw InputError(entry.path().string() + ": index " + std::to_string(index) + " outside the exploration's " + std::to_string(info->designs_total) + " designs");
      const auto values = result.find("parameters");
      for (const std::string& key : info->parameters)
        if (values == result.end() || !values->is_object() || !values->contains(key) || !(*values)[key].is_number())
          throw InputError(entry.path().string() + ": parameters." + key + " missing or not a number");
      if (const auto known = designs.find(index); known != designs.end() && known->second.first != result)
        throw InputError(entry.path().string() + ": design " + std::to_string(index) + " differs from the one in " + known->second.second + "/designs");
      designs.emplace(index, std::make_pair(result, dir));
    }
  }
  const std::string out_dir = command.out_dir.empty() ? command.dirs.front() : command.out_dir;
  std::vector<nlohmann::json> results;
  nlohmann::json missing = nlohmann::json::array();
  for (int d = 0; d < info->designs_total; ++d) {
    const auto it = designs.find(d);
    if (it == designs.end()) {
      missing.push_back(d);
      continue;
    }
    const auto& [result, from] = it->second;
    if (std::filesystem::weakly_canonical(from) != std::filesystem::weakly_canonical(out_dir)) {
      const std::string name = design_base("", d);
      write_file_atomically(out_dir + name + ".json", read_text(from + name + ".json"));
      if (std::filesystem::is_directory(from + name))
        for (const auto& map : std::filesystem::directory_iterator(from + name))
          write_file_atomically(out_dir + name + "/" + map.path().filename().string(), read_text(map.path().string()));
    }
    results.push_back(result);
  }
  if (!missing.empty()) std::fprintf(stderr, "merge: %zu of %d designs are in no shard (listed in \"missing\")\n", missing.size(), info->designs_total);
  nlohmann::json out = write_exploration(*info, results, out_dir, "");
  out["shards"] = shards;
  out["missing"] = missing;
  out["out_dir"] = out_dir;
  out["seconds"] = {{"total", since(start)}};
  return out;
}

}  // namespace cavsim
