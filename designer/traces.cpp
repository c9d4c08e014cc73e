#include "designer/traces.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>
#include <fstream>
#include <iomanip>
#include <random>
#include <sstream>

#include "designer/evaluate.hpp"
#include "designer/response_cache.hpp"
#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "layouts/messages.hpp"
#include "reports/output_files.hpp"
#include "reports/trace_plot.hpp"
#include "sim/inverse.hpp"
#include "sim/trace.hpp"

namespace cavsim {

namespace {

// Cavity names from the header's flow_<name>_uL_per_s / volt_<name> columns (no layout given).
std::vector<std::string> cavities_in_header(const std::string& text, const std::string& path) {
  std::stringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::vector<std::string> names;
    std::stringstream cells(line);
    for (std::string cell; std::getline(cells, cell, ',');) {
      while (!cell.empty() && (cell.back() == '\r' || cell.back() == ' ' || cell.back() == '\t')) cell.pop_back();
      cell.erase(0, cell.find_first_not_of(" \t"));
      const std::string flow = "flow_", suffix = "_uL_per_s";
      if (cell.rfind(flow, 0) == 0 && cell.size() > flow.size() + suffix.size() && cell.compare(cell.size() - suffix.size(), suffix.size(), suffix) == 0)
        names.push_back(cell.substr(flow.size(), cell.size() - flow.size() - suffix.size()));
      else if (cell.rfind("volt_", 0) == 0 && cell.size() > 5)
        names.push_back(cell.substr(5));
    }
    if (names.empty()) throw InputError(path + ": the header names no flow_<cavity>_uL_per_s or volt_<cavity> column");
    return names;
  }
  throw InputError(path + ": empty trace (no header row)");
}

}  // namespace

nlohmann::json run_trace(const TraceCommand& command) {
  const std::string text = read_file_text(command.trace_path);
  std::optional<Layout> layout;
  std::vector<std::string> cavities;
  if (!command.layout_path.empty()) {
    layout = load_layout_with(command.layout_path, command.mesh);
    for (const Cavity& c : layout->cavities) cavities.push_back(c.name);
  } else {
    cavities = cavities_in_header(text, command.trace_path);
  }
  if (!(command.max_gap_s > 0)) throw InputError("--max-gap: must be > 0 s");
  if (command.mean_filter < 0) throw InputError("--mean-filter: must be >= 0 samples");
  const Trace trace = parse_trace(text, command.trace_path, cavities, command.max_gap_s);
  IngestSettings settings;
  settings.mean_filter = command.mean_filter;
  if (layout) settings.contact_threshold_uL_per_s = layout->sensor.detection.threshold_uL_per_s;
  const IngestResult ingested = ingest(trace, settings);
  std::optional<CachedResponse> response;
  if (layout) response = response_for(*layout, 49, command.mesh.use_cache);
  nlohmann::json out;
  out["file"] = command.trace_path;
  out["samples"] = trace.time_s.size();
  out["duration_s"] = trace.time_s.back() - trace.time_s.front();
  out["cavities"] = cavities;
  out["offset_uL_per_s"] = ingested.offset_uL_per_s;
  out["drift_uL_per_s2"] = ingested.drift_uL_per_s2;
  out["rest_samples"] = ingested.rest_samples;
  out["warnings"] = ingest_warnings(ingested);
  out["presses"] = nlohmann::json::array();
  for (const Press& p : ingested.presses) {
    nlohmann::json press = {{"start_s", p.start_s}, {"end_s", p.end_s}, {"hold_s", p.hold_s}, {"released", p.released}, {"held", p.held}};
    press["volume_change_uL"] = nlohmann::json::object();
    for (size_t c = 0; c < cavities.size(); ++c) press["volume_change_uL"][cavities[c]] = p.volume_change_uL[c];
    if (p.has_force) press["force_N"] = p.force_N, press["peak_force_N"] = p.peak_force_N;
    if (response) {
      const Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(p.volume_change_uL.data(), p.volume_change_uL.size());
      const Inversion e = locate(response->table, *layout, v, layout->sensor.noise);
      press["estimate"] = {{"x_mm", e.at_mm[0]}, {"y_mm", e.at_mm[1]}, {"force_N", e.force_N},
                           {"consistent", e.consistent ? nlohmann::json(*e.consistent) : nlohmann::json(nullptr)}};
    }
    out["presses"].push_back(press);
  }
  return out;
}

nlohmann::json run_bench(const BenchCommand& command) {
  const Layout layout = load_layout_with(command.layout_path, command.mesh);
  check_sampled_point(layout, command.at_mm, "--at");
  if (command.levels_N.empty()) throw InputError("--levels: give at least one force level in N");
  for (double f : command.levels_N)
    if (!(f > 0) || !std::isfinite(f)) throw InputError("--levels: every level must be a finite number > 0 N");
  if (command.out_path.empty()) throw InputError("--out: a trace file name is required");
  if (!(command.step_mm >= 1e-3) || !(command.step_mm <= 1)) throw InputError("--step: must lie in [0.001, 1] mm");
  const CachedResponse response = response_for(layout, 49, command.mesh.use_cache);
  const InterpolatedResponse s = interpolate(response.table, command.at_mm);
  const double stiffness = stiffness_at(response.table, command.at_mm);
  // Carriage depth δ(t): steps of step_mm, each a quick ramp (a fifth of the period), to
  // the level's depth; a hold; a release at 10 mm/s; a rest. Linear model: F = kδ, V = s F.
  const FlowSensorModel sensor;
  const double dt = 1.0 / (10 * sensor.sampling_hz);
  std::vector<double> depth;
  const auto hold = [&](double seconds, double d) {
    for (int k = 0; k < std::lround(seconds / dt); ++k) depth.push_back(d);
  };
  hold(command.rest_s, 0);
  nlohmann::json presses = nlohmann::json::array();
  for (double level : command.levels_N) {
    const double target = level / stiffness;
    if (target > 0.5 * layout.body.top_z_mm())
      throw InputError("--levels: " + format_number(level) + " N needs a depth of " + format_number(target) + " mm, beyond half the body's thickness");
    double d = 0;
    while (d < target - 1e-12) {
      const double next = std::min(target, d + command.step_mm);
      const int ramp = std::max(1L, std::lround(0.2 * command.step_period_s / dt));
      for (int k = 1; k <= ramp; ++k) depth.push_back(d + (next - d) * k / ramp);
      d = next;
      hold(command.step_period_s * 0.8, d);
    }
    hold(command.hold_s, d);
    nlohmann::json volumes = nlohmann::json::object();
    for (size_t c = 0; c < layout.cavities.size(); ++c) volumes[layout.cavities[c].name] = s.value[c] * stiffness * d;
    presses.push_back({{"level_N", level}, {"depth_mm", d}, {"force_N", stiffness * d}, {"volume_change_uL", volumes}});
    for (double z = d; z > 0; z -= 10 * dt) depth.push_back(z);
    hold(command.rest_s, 0);
  }
  std::vector<std::vector<double>> volume(layout.cavities.size(), std::vector<double>(depth.size()));
  std::vector<std::string> names;
  for (size_t c = 0; c < layout.cavities.size(); ++c) {
    names.push_back(layout.cavities[c].name);
    for (size_t k = 0; k < depth.size(); ++k) volume[c][k] = s.value[c] * stiffness * depth[k];
  }
  Trace trace = record_flows(volume, dt, names, sensor, command.seed);
  // The load cell (±0.03 % FS repeatability of its 20 N range) and the carriage, at the
  // sample times; z is the carriage height relative to first contact.
  std::mt19937 random(command.seed + 7);
  std::normal_distribution<double> gauss;
  for (double t : trace.time_s) {
    const size_t k = std::min(depth.size() - 1, static_cast<size_t>(std::lround(t / dt)));
    trace.force_N.push_back(stiffness * depth[k] + 0.0003 * 20 * gauss(random));
    trace.z_mm.push_back(-depth[k]);
  }
  trace.metadata = {{"layout", layout.name}, {"x_mm", std::to_string(command.at_mm[0])}, {"y_mm", std::to_string(command.at_mm[1])},
                    {"sensor", "D6F-P0001A1 (virtual, cavsim sensor model)"}, {"sampling_hz", std::to_string(sensor.sampling_hz)},
                    {"seed", std::to_string(command.seed)}, {"model", "linear"},
                    {"generated_by", "cavsim bench (virtual test bench; not a recording)"}};
  write_file_atomically(command.out_path, trace_csv(trace));
  nlohmann::json out;
  out["file"] = command.out_path;
  out["samples"] = trace.time_s.size();
  out["presses"] = presses;
  out["seed"] = command.seed;
  out["sensor"] = {{"full_scale_uL_per_s", sensor.full_scale_uL_per_s}, {"accuracy_fs", sensor.accuracy_fs}, {"repeatability_fs", sensor.repeatability_fs},
                   {"white_noise_uL_per_s", sensor.white_noise_uL_per_s}, {"drift_max_uL_per_s", sensor.drift_max_uL_per_s},
                   {"lag_stages", sensor.lag_stages}, {"stage_time_s", sensor.stage_time_s}, {"sampling_hz", sensor.sampling_hz}, {"mean_filter", sensor.mean_filter}};
  return out;
}

nlohmann::json run_calibrate(const CalibrateCommand& command) {
  const Layout layout = load_layout_with(command.layout_path, command.mesh);
  std::vector<std::string> names;
  for (const Cavity& c : layout.cavities) names.push_back(c.name);
  const std::vector<RecordedPress> recorded = parse_recorded_presses(read_file_text(command.presses_path), command.presses_path, names);
  std::vector<PressReading> readings;
  for (const RecordedPress& p : recorded) {
    check_sampled_point(layout, {p.x_mm, p.y_mm}, command.presses_path + ":" + std::to_string(p.line) + ": press point");
    readings.push_back({{p.x_mm, p.y_mm}, p.force_N, p.volume_uL, p.volume_std_uL});
  }
  // E in closed form for a given ν; ν (optional) by golden-section search on the fit's χ²,
  // one response table per ν tried (each cached).
  const auto fit_at = [&](double nu, ResponseTable* table) {
    Layout trial = layout;
    trial.material.poisson_ratio = nu;
    CachedResponse response = response_for(trial, 49, command.mesh.use_cache);
    const ModulusFit fit = fit_modulus(response.table, readings, layout.sensor.noise);
    if (table) *table = std::move(response.table);
    return fit;
  };
  nlohmann::json profile = nlohmann::json::array();
  double nu = layout.material.poisson_ratio, nu_error = 0;
  if (command.fit_nu) {
    double a = 0.40, b = 0.4995;
    const double golden = 0.5 * (std::sqrt(5.0) - 1);
    std::vector<std::pair<double, double>> tried;  // (ν, χ²)
    int volume_readings = 0;                       // the fit's data points: every cavity of every press
    const auto chi2 = [&](double x) {
      const ModulusFit f = fit_at(x, nullptr);
      const bool fitted = f.youngs_modulus_MPa > 0;
      const double value = fitted ? f.chi2 : 1e300;
      volume_readings = std::max(volume_readings, f.readings);
      tried.emplace_back(x, value);
      profile.push_back({{"poisson_ratio", x}, {"youngs_modulus_MPa", f.youngs_modulus_MPa}, {"chi2", fitted ? nlohmann::json(f.chi2) : nlohmann::json()}});
      return value;
    };
    double c = b - golden * (b - a), d = a + golden * (b - a), fc = chi2(c), fd = chi2(d);
    for (int it = 0; it < 10; ++it) {
      if (fc < fd) b = d, d = c, fd = fc, c = b - golden * (b - a), fc = chi2(c);
      else a = c, c = d, fc = fd, d = a + golden * (b - a), fd = chi2(d);
    }
    nu = fc < fd ? c : d;
    // Standard error from the curvature of χ² through the three best points (scaled by
    // the residual scatter when it exceeds the stated stds).
    std::sort(tried.begin(), tried.end(), [](const auto& p, const auto& q) { return p.second < q.second; });
    if (tried.size() >= 3) {
      const auto [x0, y0] = tried[0];
      const auto [x1, y1] = tried[1];
      const auto [x2, y2] = tried[2];
      const double curvature = 2 * ((y1 - y0) / (x1 - x0) - (y2 - y0) / (x2 - x0)) / (x1 - x2);
      const int dof = std::max(1, volume_readings - 2);  // two parameters fitted: E and ν
      if (curvature > 0) nu_error = std::sqrt(2 * std::max(1.0, y0 / dof) / curvature);
    }
  }
  ResponseTable table;
  const ModulusFit fit = fit_at(nu, &table);
  if (!(fit.youngs_modulus_MPa > 0))
    throw NumericalError("calibrate: no modulus explains the presses (no measured volume, or volumes that grow where the model shrinks the cavity)");
  const ResponseTable calibrated = scaled_to_modulus(table, fit.youngs_modulus_MPa);
  nlohmann::json out;
  out["layout"] = layout.name;
  out["model"] = "linear";
  out["poisson_ratio"] = nu;
  if (command.fit_nu) {
    out["poisson_ratio_standard_error"] = nu_error;
    out["nu_profile"] = profile;
  }
  out["layout_youngs_modulus_MPa"] = layout.material.youngs_modulus_MPa;
  out["youngs_modulus_MPa"] = fit.youngs_modulus_MPa;
  out["standard_error_MPa"] = fit.standard_error_MPa;
  out["interval_95_MPa"] = fit.interval_95_MPa;
  out["chi2"] = fit.chi2;
  out["readings"] = fit.readings;
  out["presses"] = nlohmann::json::array();
  for (const PressReading& p : readings) {
    const Eigen::VectorXd predicted = p.force_N * interpolate(calibrated, p.at_mm).value;
    nlohmann::json measured = nlohmann::json::object(), model = nlohmann::json::object();
    for (size_t c = 0; c < names.size(); ++c) {
      model[names[c]] = predicted[c];
      if (std::isfinite(p.volume_uL[c])) measured[names[c]] = p.volume_uL[c];
    }
    out["presses"].push_back({{"x_mm", p.at_mm[0]}, {"y_mm", p.at_mm[1]}, {"force_N", p.force_N}, {"measured_uL", measured}, {"predicted_uL", model}});
  }
  return out;
}

nlohmann::json run_validate(const ValidateCommand& command) {
  const Layout layout = load_layout_with(command.layout_path, command.mesh);
  if (command.out_dir.empty()) throw InputError("--out: a directory for the validation report is required");
  std::vector<std::string> files;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(command.traces_dir, ec))
    if (entry.path().extension() == ".csv") files.push_back(entry.path().string());
  if (ec) throw InputError("--traces: " + command.traces_dir + ": cannot read the directory");
  if (files.empty()) throw InputError("--traces: " + command.traces_dir + ": no .csv trace in the directory");
  std::sort(files.begin(), files.end());
  std::vector<std::string> names;
  for (const Cavity& c : layout.cavities) names.push_back(c.name);
  const CachedResponse response = response_for(layout, 49, command.mesh.use_cache);

  struct Item {
    std::string file;
    int press;
    Press recorded;
    Inversion estimate;
    size_t trace_index;
  };
  std::vector<Trace> traces;
  std::vector<Item> items;
  std::vector<ScoredPress> scored;
  nlohmann::json warnings = nlohmann::json::array();  // as trace's, each naming its file
  for (const std::string& file : files) {
    Trace trace = parse_trace(read_file_text(file), file, names);
    const auto coordinate = [&](const char* key) {
      const auto it = trace.metadata.find(key);
      char* end = nullptr;
      if (it == trace.metadata.end()) throw InputError(file + ": metadata " + key + ": the press point is required (\"# " + key + ": <mm>\")");
      const double v = std::strtod(it->second.c_str(), &end);
      if (it->second.empty() || *end != '\0' || !std::isfinite(v))
        throw InputError(file + ": metadata " + key + ": expected a finite number of mm, got \"" + it->second + "\"");
      return v;
    };
    const Vec2 at{coordinate("x_mm"), coordinate("y_mm")};
    check_indent_point(layout, at, file + ": metadata x_mm, y_mm");
    if (trace.force_N.empty()) throw InputError(file + ": no force_N column: validation compares with the recorded force");
    IngestSettings settings;
    settings.contact_threshold_uL_per_s = layout.sensor.detection.threshold_uL_per_s;
    const IngestResult ingested = ingest(trace, settings);
    traces.push_back(std::move(trace));
    for (const std::string& warning : ingest_warnings(ingested)) warnings.push_back(file + ": " + warning);
    for (size_t p = 0; p < ingested.presses.size(); ++p) {
      const Press& press = ingested.presses[p];
      if (!(press.force_N > 0))
        throw InputError(file + ": press " + std::to_string(p + 1) + " at " + format_number(press.start_s) + " s has no positive recorded force (force_N column)");
      const Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(press.volume_change_uL.data(), press.volume_change_uL.size());
      const Inversion e = locate(response.table, layout, v, layout.sensor.noise);
      items.push_back({file, static_cast<int>(p), press, e, traces.size() - 1});
      scored.push_back({at, e.at_mm, press.force_N, e.force_N, e.bound});
    }
  }
  if (items.empty()) throw InputError("--traces: no press was detected in " + std::to_string(files.size()) + " trace(s)");
  nlohmann::json out;
  out["layout"] = layout.name;
  out["model"] = "linear";
  out["traces"] = files.size();
  out["presses"] = items.size();
  out["warnings"] = warnings;
  out["statistics"] = error_rows("Model", scored);
  // The worst presses by position error, with their flows plotted around the press.
  std::vector<size_t> order(items.size());
  std::iota(order.begin(), order.end(), 0);
  const auto position_error = [&](size_t k) {
    return std::hypot(scored[k].estimated_at_mm[0] - scored[k].true_at_mm[0], scored[k].estimated_at_mm[1] - scored[k].true_at_mm[1]);
  };
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return position_error(a) > position_error(b); });
  std::vector<std::pair<std::string, std::string>> outputs;
  out["worst"] = nlohmann::json::array();
  for (size_t r = 0; r < std::min<size_t>(3, order.size()); ++r) {
    const Item& item = items[order[r]];
    const Trace& trace = traces[item.trace_index];
    std::vector<double> t;
    std::vector<Curve> curves(names.size());
    for (size_t c = 0; c < names.size(); ++c) curves[c].name = names[c];
    for (size_t i = 0; i < trace.time_s.size(); ++i) {
      if (trace.time_s[i] < item.recorded.start_s - 0.3 || trace.time_s[i] > item.recorded.end_s + 0.3) continue;
      t.push_back(trace.time_s[i]);
      for (size_t c = 0; c < names.size(); ++c) curves[c].values.push_back(trace.flow_uL_per_s[c][i]);
    }
    const std::string plot = "worst_" + std::to_string(r + 1) + ".svg";
    const bool plotted = t.size() >= 2;
    if (plotted) outputs.emplace_back(plot, time_series_svg(item.file + " press " + std::to_string(item.press + 1) + ": flows", "µL/s", t, curves, item.recorded.hold_s));
    out["worst"].push_back({{"file", item.file}, {"press", item.press + 1}, {"position_error_mm", position_error(order[r])},
                            {"force_error_N", std::abs(scored[order[r]].estimated_force_N - scored[order[r]].true_force_N)},
                            {"plot", plotted ? nlohmann::json(plot) : nlohmann::json(nullptr)}});
  }
  std::ostringstream csv;
  csv << std::fixed << std::setprecision(6);
  csv << "file,press,x_mm,y_mm,force_N,estimated_x_mm,estimated_y_mm,estimated_force_N,position_error_mm,force_error_N,consistent\n";
  for (size_t k = 0; k < items.size(); ++k)
    csv << csv_field(items[k].file) << ',' << items[k].press + 1 << ',' << scored[k].true_at_mm[0] << ',' << scored[k].true_at_mm[1] << ',' << scored[k].true_force_N << ','
        << scored[k].estimated_at_mm[0] << ',' << scored[k].estimated_at_mm[1] << ',' << scored[k].estimated_force_N << ',' << position_error(k) << ','
        << std::abs(scored[k].estimated_force_N - scored[k].true_force_N) << ','
        << (items[k].estimate.consistent ? (*items[k].estimate.consistent ? "1" : "0") : "") << '\n';  // empty: nothing to test
  const std::string dir = command.out_dir;
  out["out_dir"] = dir;
  std::string html = "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>cavsim validate: " + xml_escape(layout.name) +
                     "</title></head><body style=\"font-family:sans-serif\"><h1>cavsim validate: " + xml_escape(layout.name) + "</h1><p>" + std::to_string(items.size()) +
                     " presses in " + std::to_string(files.size()) + " traces, inverted with the linear model.</p><pre>" + xml_escape(error_table_markdown(out["statistics"])) +
                     "</pre><h2>Worst presses (position error)</h2>";
  for (const auto& [name, text] : outputs) html += "<img src=\"" + name + "\">";
  html += "<p><a href=\"presses.csv\">presses.csv</a></p></body></html>\n";
  outputs.emplace_back("presses.csv", csv.str());
  outputs.emplace_back("index.html", html);
  outputs.emplace_back("validation.json", json_text(out));
  write_files_atomically(dir, outputs);
  return out;
}

}  // namespace cavsim
