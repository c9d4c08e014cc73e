#include "designer/evaluate.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <optional>
#include <random>
#include <sstream>
#include <tuple>

#include "designer/response_cache.hpp"
#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"
#include "reports/output_files.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/inverse.hpp"
#include "sim/neural_network.hpp"

namespace cavsim {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// One virtual press: where, how hard, and what the cavities read.
struct Sample {
  Vec2 at_mm;
  double force_N;
  Eigen::VectorXd volumes_uL;
};

struct ModelRun {
  SweepData sweep;
  int nodes = 0;
};

// The protocol pressed with the linear fast path, then (model not linear) by the
// finite-strain sweep (cached), failed presses skipped.
ModelRun run_model(const Layout& layout, const SweepProtocol& protocol, bool use_cache, Model model, const SweepSettings& settings) {
  const MeshResult meshed = mesh_layout(MeshRequest{layout, {}}, use_cache);
  const LinearBody body = make_linear_body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric));
  ModelRun run;
  run.nodes = meshed.mesh.node_count();
  run.sweep = run_linear_sweep(layout, condense_for_sweep(layout, body, settings), protocol, settings);
  if (model != Model::linear) run.sweep = finite_strain_sweep_for(layout, model, run.sweep, settings, use_cache).data;
  return run;
}

// The presses of one set with sensor noise. Each press draws from a stream of its own, keyed by
// the seed, the data source (`stream`: measured or virtual) and the press (the set, its grid
// within the set, level, position), so a press reads the same noise whichever other presses
// were made, failed or left out (--measured-test-only presses no training set).
std::vector<Sample> samples(const SweepData& data, const std::string& set, unsigned seed, unsigned stream, const VolumeNoise& noise) {
  std::vector<Sample> out;
  for (const SweepPoint& p : data.points) {
    if (data.protocol.grids[p.grid].set != set) continue;
    Sample s{p.at_mm, p.force_N, Eigen::Map<const Eigen::VectorXd>(p.volume_change_uL.data(), p.volume_change_uL.size())};
    const auto micro = [](double normalised) { return static_cast<unsigned>(std::lround(1e6 * normalised)); };
    const auto& grids = data.protocol.grids;
    const auto grid_in_set = static_cast<unsigned>(std::count_if(grids.begin(), grids.begin() + p.grid, [&](const SweepGrid& g) { return g.set == set; }));
    std::seed_seq key{seed, stream, set == "test" ? 1u : 0u, grid_in_set, static_cast<unsigned>(p.level), micro(p.normalised[0]), micro(p.normalised[1])};
    std::mt19937 random(key);
    std::normal_distribution<double> gauss;
    for (int c = 0; c < s.volumes_uL.size(); ++c) s.volumes_uL[c] += (noise.relative * std::abs(s.volumes_uL[c]) + noise.floor_uL) * gauss(random);
    out.push_back(s);
  }
  return out;
}

NeuralNetwork train_network(const std::vector<Sample>& data, const NetworkSettings& settings) {
  Eigen::MatrixXd x(data.size(), data.front().volumes_uL.size()), y(data.size(), 3);
  for (size_t i = 0; i < data.size(); ++i) {
    x.row(i) = data[i].volumes_uL.transpose();
    y.row(i) << data[i].at_mm[0], data[i].at_mm[1], data[i].force_N;
  }
  return NeuralNetwork::train(x, y, settings);
}

struct Estimate {
  Vec2 at_mm;
  double force_N;
  std::optional<ErrorBound> bound;
};

// The paper's Tables III (pad) and IV (kidney): name, position mean/std mm, F % , F mean/std N.
nlohmann::json paper_table(const std::string& layout) {
  struct Row { const char* name; double p, ps, f, fm, fs; };
  static const Row pad[] = {{"R-ANN (All)", 0.79, 0.74, 11.46, 1.46, 1.85}, {"R-ANN < 11N", 0.62, 0.60, 3.52, 0.21, 0.20}, {"Opti (All)", 0.79, 0.74, 7.72, 0.68, 0.66},
                            {"Opti > 11N", 1.12, 0.86, 7.95, 1.15, 0.82}, {"Transfer (All)", 2.88, 2.03, 8.34, 0.74, 0.74}};
  static const Row kidney[] = {{"R-ANN (All)", 0.64, 0.45, 10.27, 1.20, 1.42}, {"R-ANN < 11N", 0.56, 0.39, 4.00, 0.24, 0.23}, {"Opti (All)", 0.64, 0.45, 7.66, 0.72, 0.77},
                               {"Opti > 11N", 0.80, 0.53, 10.19, 1.38, 0.88}, {"Transfer (All)", 1.94, 0.94, 6.98, 0.64, 0.65}};
  const Row *first = nullptr, *last = nullptr;
  if (layout == "pad") first = std::begin(pad), last = std::end(pad);
  else if (layout == "kidney") first = std::begin(kidney), last = std::end(kidney);
  nlohmann::json out = nlohmann::json::array();
  for (const Row* r = first; r != last; ++r)
    out.push_back({{"scenario", r->name}, {"position_error_mm", {{"mean", r->p}, {"std", r->ps}}}, {"force_error_percent", r->f}, {"force_error_N", {{"mean", r->fm}, {"std", r->fs}}}});
  return out;
}

std::string fixed(double v, int digits = 2) {
  char text[32];
  std::snprintf(text, sizeof text, "%.*f", digits, v);
  return text;
}

// A table cell: two decimals, or a dash where there is no value.
std::string cell(const nlohmann::json& v) { return v.is_null() ? "–" : fixed(v.get<double>()); }

// A setting as given (1.875 stays 1.875, 1.9 is not 1.90).
std::string as_given(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.10g", v);
  return text;
}

}  // namespace

nlohmann::json run_evaluate(const EvaluateCommand& command) {
  const auto start = Clock::now();
  const Layout layout = load_layout_with(command.layout_path, command.mesh);
  if (command.out_dir.empty()) throw InputError("--out: a directory for the evaluation report is required");
  const Model measured_model = parse_model(command.measured_model, "--measured-model");
  const Model inverting_model = parse_model(command.inverting_model, "--inverting-model");
  // A finite-strain measured model is the more faithful one on the same mesh already.
  const double finest = 0.3, coarsest = measured_model == Model::linear ? 1 - 1e-12 : 1;
  if (!(command.truth_scale >= finest && command.truth_scale <= coarsest))
    throw InputError(std::string("--truth-scale: must lie in [0.3, 1") + (measured_model == Model::linear ? ")" : "]") +
                     ": the measured model is the finer one, and 0.3 already means ~40x the elements");
  check_levels_size_scale(command.levels_size_scale, inverting_model, "--levels-size-scale", "--inverting-model");
  if (measured_model != Model::linear && inverting_model == measured_model && command.truth_scale == 1 && command.levels_size_scale == 1)
    throw InputError("--truth-scale 1: with --measured-model and --inverting-model both " + model_name(measured_model) +
                     " at --levels-size-scale 1 the measured data would come from the model that inverts them; give --truth-scale below 1 or "
                     "--levels-size-scale above 1");
  checked_jobs(command.jobs);
  checked_newton_budget(command.newton_budget);
  check_finite_strain_options(command.jobs_given, command.newton_budget_given, measured_model != Model::linear || inverting_model != Model::linear,
                              "--measured-model or --inverting-model");
  if (command.epochs < 1) throw InputError("--epochs: must be >= 1");
  const auto say = [&](const std::string& line) {
    if (command.progress) std::fprintf(stderr, "evaluate: %s\n", line.c_str());
  };
  Layout fine = layout;
  fine.mesh = scaled_element_sizes(fine.mesh, command.truth_scale);
  const SweepProtocol protocol = paper_protocol();
  SweepProtocol training{"paper training set", {}};
  for (const SweepGrid& g : protocol.grids)
    if (g.set == "train") training.grids.push_back(g);

  SweepSettings sweep_settings;
  sweep_settings.jobs = command.jobs;
  sweep_settings.newton_budget_per_position = command.newton_budget;
  sweep_settings.keep_going = true;
  sweep_settings.maps = false;  // the scenarios use the pressed points only
  if (command.progress) sweep_settings.progress = say;
  say("inverting model: sweep of the training set and response table" +
      (inverting_model == Model::linear ? std::string() : " (" + model_name(inverting_model) + " levels)"));
  const ModelRun inverting = run_model(layout, training, command.mesh.use_cache, Model::linear, sweep_settings);
  std::optional<ResponseLevels> levels;
  if (inverting_model != Model::linear) levels = ResponseLevels{inverting_model, sweep_settings, command.levels_size_scale};
  const CachedResponse response = response_for(layout, 49, command.mesh.use_cache, levels);
  const ResponseTable& table = response.table;
  say("measured model: the protocol on " + std::string(command.truth_scale < 1 ? "the finer mesh, " : "meshes of the same sizes, ") + model_name(measured_model));
  SweepProtocol measured_protocol = protocol;
  if (command.measured_test_only) {
    measured_protocol = {"paper test set", {}};
    for (const SweepGrid& g : protocol.grids)
      if (g.set == "test") measured_protocol.grids.push_back(g);
  }
  // Measured data as the bench takes it: each level's depth gives the nominal mean force
  // on the measured model itself, not on the linear one.
  SweepSettings measured_settings = sweep_settings;
  measured_settings.calibrate_level_depths = true;
  const ModelRun measured = run_model(fine, measured_protocol, command.mesh.use_cache, measured_model, measured_settings);
  const bool with_r_ann = !command.measured_test_only;

  const VolumeNoise& noise = layout.sensor.noise;
  constexpr unsigned kMeasuredNoise = 0, kVirtualNoise = 1;
  const std::vector<Sample> measured_train = samples(measured.sweep, "train", command.seed, kMeasuredNoise, noise);
  const std::vector<Sample> measured_test = samples(measured.sweep, "test", command.seed, kMeasuredNoise, noise);
  // Failed finite-strain presses are left out; with too few left there is nothing to score or train on.
  const auto too_few = [&](const char* set, size_t have) {
    return NumericalError("evaluate: " + std::to_string(have) + " presses of the measured model's " + set + " set succeeded, too few to " +
                          (std::string(set) == "test" ? "score" : "train the R-ANN network") + " (" + std::to_string(measured.sweep.failures.size()) +
                          " presses failed: measured_failed_presses)");
  };
  if (measured_test.empty()) throw too_few("test", 0);
  if (with_r_ann && measured_train.size() < 2) throw too_few("training", measured_train.size());
  // The inverting model's own training data: its linear sweep's presses, or with a
  // load-dependent table that table's prediction F·r(x, y, F) at the same points and forces.
  SweepData virtual_sweep = inverting.sweep;
  if (table.load_dependent())
    for (SweepPoint& p : virtual_sweep.points) {
      const Eigen::VectorXd predicted = p.force_N * interpolate(table, p.at_mm, p.force_N).value;
      p.volume_change_uL.assign(predicted.data(), predicted.data() + predicted.size());
    }
  const std::vector<Sample> virtual_train = samples(virtual_sweep, "train", command.seed, kVirtualNoise, noise);
  NetworkSettings net_settings;
  net_settings.epochs = command.epochs;
  net_settings.seed = command.seed;
  say(with_r_ann ? "training the networks (R-ANN on measured, Transfer on virtual data)" : "training the Transfer network (virtual data)");
  const std::optional<NeuralNetwork> r_ann = with_r_ann ? std::optional(train_network(measured_train, net_settings)) : std::nullopt;
  const NeuralNetwork transfer_ann = train_network(virtual_train, net_settings);

  std::vector<Estimate> est_r, est_opti, est_transfer, est_model;
  double model_seconds = 0;
  int inconsistent = 0;
  for (const Sample& s : measured_test) {
    if (r_ann) {
      const Eigen::VectorXd r = r_ann->predict(s.volumes_uL);
      est_r.push_back({{r[0], r[1]}, r[2], std::nullopt});
      est_opti.push_back({{r[0], r[1]}, force_at(table, clamped_to_sampling(layout, {r[0], r[1]}), s.volumes_uL, noise, ForceFit::total).force_N, std::nullopt});
    }
    const Eigen::VectorXd t = transfer_ann.predict(s.volumes_uL);
    // Opti and Transfer take the force as the paper does (Eq. 5: the summed volume change).
    est_transfer.push_back({{t[0], t[1]}, force_at(table, clamped_to_sampling(layout, {t[0], t[1]}), s.volumes_uL, noise, ForceFit::total).force_N, std::nullopt});
    const auto t0 = Clock::now();
    const Inversion m = locate(table, layout, s.volumes_uL, noise);
    model_seconds += since(t0);
    inconsistent += m.consistent == false ? 1 : 0;  // untestable answers are not counted
    est_model.push_back({m.at_mm, m.force_N, m.bound});
  }
  std::vector<std::pair<std::string, const std::vector<Estimate>*>> scored_scenarios{{"Transfer", &est_transfer}, {"Model", &est_model}};
  if (with_r_ann) scored_scenarios.insert(scored_scenarios.begin(), {{"R-ANN", &est_r}, {"Opti", &est_opti}});
  nlohmann::json scenarios = nlohmann::json::array();
  for (const auto& [name, estimates] : scored_scenarios) {
    std::vector<ScoredPress> scored;
    for (size_t i = 0; i < measured_test.size(); ++i)
      scored.push_back({measured_test[i].at_mm, (*estimates)[i].at_mm, measured_test[i].force_N, (*estimates)[i].force_N, (*estimates)[i].bound});
    for (const nlohmann::json& row : error_rows(name, scored)) scenarios.push_back(row);
  }

  nlohmann::json out;
  out["layout"] = layout.name;
  nlohmann::json inverting_json = {{"model", "linear"}, {"nodes", inverting.nodes}, {"mesh_size_scale", 1.0}, {"contact", "weak flat punch"}, {"response_lattice", 49}, {"response_from_cache", response.from_cache}};
  if (table.load_dependent()) {
    const SweepGrid grid = response_levels_protocol().grids[0];
    inverting_json["response_levels"] = {{"model", model_name(inverting_model)}, {"grid", {grid.nx, grid.ny}}, {"levels_N", grid.levels_N},
                                         {"top_force_N", table.forces_N.back()}, {"mesh_size_scale", command.levels_size_scale},
                                         {"newton_budget", command.newton_budget}};
  }
  out["models"] = {{"inverting", inverting_json},
                   {"measured", {{"model", model_name(measured_model)},
                                 {"nodes", measured.nodes},
                                 {"mesh_size_scale", command.truth_scale},
                                 {"contact", measured_model == Model::linear ? "weak flat punch"
                                                                             : "unilateral frictionless contact set, mesh conforming to the punch rim at each position"},
                                 {"level_depths", measured_model == Model::linear ? "mean force nominal"
                                                                                : "calibrated: the measured model carries the linear force at one position per grid"}}}};
  if (measured_model != Model::linear) out["models"]["measured"]["newton_budget"] = command.newton_budget;
  const std::string presses_on = command.levels_size_scale == 1 ? "" : " on meshes " + as_given(command.levels_size_scale) + " x coarser";
  const std::string table_kind =
      table.load_dependent() ? "the load-dependent response table (linear, corrected by " + model_name(inverting_model) + " presses" + presses_on + ")" : "the linear response table";
  out["data"] = {{"R-ANN", "trained on the measured training set (noisy), predicts position and force"},
                 {"Opti", "position from R-ANN, force by the inverting model at that position from the summed volume change (paper Eq. 5; " + table_kind + ")"},
                 {"Transfer", "network trained on the inverting model's training set (noisy) for the position, force by the inverting model from the summed volume change (paper Eq. 5; " + table_kind + ")"},
                 {"Model", "position and force by the inverting model alone (search and Gauss-Newton on " + table_kind + ")"},
                 {"test", "the measured model's test set (8x8 at 3, 10, 15 N) with sensor noise"}};
  out["scenarios_left_out"] = nlohmann::json::array();
  if (!with_r_ann) {
    out["data"].erase("R-ANN");
    out["data"].erase("Opti");
    out["scenarios_left_out"] = {"R-ANN", "Opti"};  // --measured-test-only: no measured training set
  }
  out["noise"] = {{"relative", noise.relative}, {"floor_uL", noise.floor_uL}, {"seed", command.seed}};
  out["test_points"] = measured_test.size();
  out["measured_failed_presses"] = measured.sweep.failures;
  nlohmann::json measured_levels = nlohmann::json::array();
  for (const SweepLevel& l : measured.sweep.levels)
    measured_levels.push_back({{"nominal_force_N", l.nominal_N},
                               {"depth_mm", l.depth_mm},
                               {"mean_force_N", l.points > 0 ? nlohmann::json(l.mean_force_N) : nlohmann::json(nullptr)},  // null: every press of the level failed
                               {"points", l.points}});
  out["models"]["measured"]["levels"] = measured_levels;
  out["models"]["measured"]["calibration_notes"] = measured.sweep.calibration_notes;
  out["model_inconsistent_points"] = inconsistent;
  out["scenarios"] = scenarios;
  out["paper"] = paper_table(layout.name);
  out["seconds"] = {{"model_inversion_mean", model_seconds / std::max<size_t>(1, measured_test.size())}, {"response", response.seconds}, {"total", since(start)}};

  std::ostringstream md;
  md << error_table_markdown(scenarios);
  if (!out["paper"].empty()) {
    md << "\nPaper (measured on the real sensor):\n\n| scenario | pos. err. mean mm | std | F err. % | F err. mean N | std |\n|---|---|---|---|---|---|\n";
    for (const auto& p : out["paper"])
      md << "| " << p["scenario"].get<std::string>() << " | " << fixed(p["position_error_mm"]["mean"]) << " | " << fixed(p["position_error_mm"]["std"]) << " | "
         << fixed(p["force_error_percent"]) << " | " << fixed(p["force_error_N"]["mean"]) << " | " << fixed(p["force_error_N"]["std"]) << " |\n";
  }
  std::ostringstream csv;
  csv << std::fixed << std::setprecision(6);
  csv << "x_mm,y_mm,force_N";
  for (const auto& [name, estimates] : scored_scenarios) {
    std::string column = name;
    std::transform(column.begin(), column.end(), column.begin(), [](char c) { return c == '-' ? '_' : static_cast<char>(std::tolower(c)); });
    csv << ',' << column << "_x_mm," << column << "_y_mm," << column << "_force_N";
  }
  csv << '\n';
  for (size_t i = 0; i < measured_test.size(); ++i) {
    csv << measured_test[i].at_mm[0] << ',' << measured_test[i].at_mm[1] << ',' << measured_test[i].force_N;
    for (const auto& [name, estimates] : scored_scenarios) csv << ',' << (*estimates)[i].at_mm[0] << ',' << (*estimates)[i].at_mm[1] << ',' << (*estimates)[i].force_N;
    csv << '\n';
  }
  const std::string dir = command.out_dir;
  out["out_dir"] = dir;
  // The files hold what the inputs decide: a rerun writes them byte for byte again. The
  // timings, where the table came from and the folder are in the command's JSON only.
  nlohmann::json file = out;
  file.erase("seconds");
  file.erase("out_dir");
  file["models"]["inverting"].erase("response_from_cache");
  const std::string name = xml_escape(layout.name);
  const std::string html = "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>cavsim evaluate: " + name +
                           "</title></head><body style=\"font-family:sans-serif\"><h1>cavsim evaluate: " + name + "</h1><pre>" + xml_escape(md.str()) +
                           "</pre><p>Which model produced which data: <code>" + xml_escape(file["data"].dump()) + "</code></p><p>Models: <code>" +
                           xml_escape(file["models"].dump()) + "</code></p></body></html>\n";
  const std::string json = json_text(file);
  write_files_atomically(dir, {{"predictions.csv", csv.str()}, {"table.md", md.str()}, {"index.html", html}, {"evaluation.json", json}});
  return out;
}

nlohmann::json error_rows(const std::string& name, const std::vector<ScoredPress>& presses) {
  nlohmann::json rows = nlohmann::json::array();
  const double inf = 1e300;
  for (const auto& [subset, lo, hi] : std::vector<std::tuple<std::string, double, double>>{{"All", 0, inf}, {"< 11N", 0, 11 - 1e-12}, {"> 11N", 11 + 1e-12, inf}}) {
    const ErrorSummary e = summarize_errors(presses, lo, hi);
    // An empty subset has no statistics, a single press no spread: null, not a perfect 0.
    const auto mean = [&](double v) { return e.points > 0 ? nlohmann::json(v) : nlohmann::json(nullptr); };
    const auto spread = [&](double v) { return e.points > 1 ? nlohmann::json(v) : nlohmann::json(nullptr); };
    rows.push_back({{"name", name}, {"subset", subset}, {"points", e.points},
                    {"position_error_mm", {{"mean", mean(e.position_mean_mm)}, {"std", spread(e.position_std_mm)}}},
                    {"force_error_percent", mean(e.force_percent)}, {"force_error_N", {{"mean", mean(e.force_mean_N)}, {"std", spread(e.force_std_N)}}}});
    if (e.bounded_points > 0)
      rows.back()["cramer_rao"] = {{"points", e.bounded_points}, {"position_rms_mm", e.position_bound_rms_mm}, {"force_percent", e.force_bound_percent},
                                   {"position_error_rms_mm", e.position_rms_mm}};
  }
  return rows;
}

std::string error_table_markdown(const nlohmann::json& rows) {
  std::ostringstream md;
  md << "| scenario | subset | points | pos. err. mean mm | std | F err. % | F err. mean N | std | pos. err. RMS mm | bound: pos. RMS mm | bound: F % |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& s : rows) {
    md << "| " << s["name"].get<std::string>() << " | " << s["subset"].get<std::string>() << " | " << s["points"].get<int>() << " | "
       << cell(s["position_error_mm"]["mean"]) << " | " << cell(s["position_error_mm"]["std"]) << " | " << cell(s["force_error_percent"]) << " | "
       << cell(s["force_error_N"]["mean"]) << " | " << cell(s["force_error_N"]["std"]) << " | ";
    if (s.contains("cramer_rao")) {
      const auto& b = s["cramer_rao"];
      md << fixed(b["position_error_rms_mm"]) << " | " << fixed(b["position_rms_mm"]) << " | " << fixed(b["force_percent"]) << " |\n";
    } else {
      md << "– | – | – |\n";
    }
  }
  return md.str();
}

}  // namespace cavsim
