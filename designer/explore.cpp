#include "designer/explore.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "designer/commands.hpp"
#include "layouts/design_space.hpp"
#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"
#include "reports/output_files.hpp"
#include "reports/sweep_report.hpp"
#include "sim/cavity_volume.hpp"
#include "sim/indentation_sweep.hpp"

namespace cavsim {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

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

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

}  // namespace

nlohmann::json run_explore(const ExploreCommand& command) {
  const auto start = Clock::now();
  const DesignSpace space = load_design_space(command.space_path);
  if (command.out_dir.empty()) throw InputError("--out: a directory for the exploration is required");
  if (command.shards < 1 || command.shard < 0 || command.shard >= command.shards) throw InputError("--shard: expected K/N with 0 <= K < N");
  if (command.budget < 0) throw InputError("--budget: must be >= 0");
  const auto [gx, gy] = parse_grid(space.sweep_grid, space.source + ": sweep.grid");
  SweepSettings settings;
  std::tie(settings.map_nx, settings.map_ny) = parse_grid(space.map_grid, space.source + ": sweep.map_grid");
  const SweepProtocol protocol{"grid " + space.sweep_grid, {{"grid", gx, gy, space.levels_N}}};
  validate_sweep(protocol, settings);

  std::vector<std::vector<double>> designs = sample_designs(space);
  // Objective metrics must exist before any design is spent on them (cavities of the first
  // feasible design name the per-cavity ones).
  for (const std::vector<double>& values : designs) {
    Layout first;
    try {
      first = design_layout(space, values);
    } catch (const InputError&) {
      continue;
    }
    std::vector<std::string> known = {"dead_zone_fraction", "total_cavity_volume_uL"};
    std::vector<std::string> maps = {"sensitivity_total_uL_per_N", "min_detectable_force_N", "position_bound_mm", "force_bound_percent"};
    for (const Cavity& c : first.cavities) maps.push_back("sensitivity_" + c.name + "_uL_per_N");
    for (const std::string& m : maps) known.push_back(m + ".mean"), known.push_back(m + ".worst");
    for (const Objective& o : space.objectives)
      if (std::find(known.begin(), known.end(), o.metric) == known.end())
        throw InputError(space.source + ": objective metric \"" + o.metric + "\" is not a metric of a design (README, Design spaces)");
    break;
  }
  if (command.budget > 0 && static_cast<int>(designs.size()) > command.budget) designs.resize(command.budget);
  const std::string dir = command.out_dir;
  std::vector<nlohmann::json> results;
  int done = 0, mine = 0;
  for (size_t d = 0; d < designs.size(); ++d) mine += static_cast<int>(d % command.shards) == command.shard;
  for (size_t d = 0; d < designs.size(); ++d) {
    if (static_cast<int>(d % command.shards) != command.shard) continue;
    const std::string file = dir + "/designs/design-" + std::to_string(d) + ".json";
    nlohmann::json result;
    if (command.resume && std::filesystem::exists(file)) {
      result = nlohmann::json::parse(read_text(file), nullptr, false);
      if (!result.is_discarded() && result.value("index", -1) == static_cast<int>(d)) {
        results.push_back(result);
        ++done;
        continue;
      }
    }
    const auto design_start = Clock::now();
    result = {{"index", d}, {"parameters", nlohmann::json::object()}};
    for (size_t j = 0; j < space.parameters.size(); ++j) result["parameters"][space.parameters[j].key] = designs[d][j];
    try {
      const Layout layout = design_layout(space, designs[d]);
      const MeshResult meshed = mesh_layout(MeshRequest{layout, {}});
      const LinearBody body = make_linear_body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric));
      const SweepData data = run_linear_sweep(layout, condense_for_sweep(layout, body, settings), protocol, settings);
      result["status"] = "ok";
      result["metrics"] = design_metrics(layout, meshed.mesh, data, settings.map_force_N);
      result["nodes"] = meshed.mesh.node_count();
    } catch (const InputError& e) {
      result["status"] = "infeasible";
      result["reason"] = e.what();
    } catch (const NumericalError& e) {
      result["status"] = "failed";
      result["reason"] = e.what();
    }
    result["seconds"] = since(design_start);
    write_file_atomically(file, json_text(result));
    results.push_back(result);
    ++done;
    if (command.progress) {
      const double rate = done / std::max(since(start), 1e-9);
      std::fprintf(stderr, "explore: %d/%d designs, %.2f per minute, about %.0f s left\n", done, mine, 60 * rate, (mine - done) / rate);
    }
  }

  // Pareto front of the ok designs over the objectives (a missing metric counts as worst).
  const auto score = [&](const nlohmann::json& r, const Objective& o) {
    const nlohmann::json& v = r["metrics"].contains(o.metric) ? r["metrics"][o.metric] : nlohmann::json(nullptr);
    if (!v.is_number()) return 1e300;
    return o.minimize ? v.get<double>() : -v.get<double>();
  };
  for (const Objective& o : space.objectives)
    for (const nlohmann::json& r : results)
      if (r["status"] == "ok" && !r["metrics"].contains(o.metric))
        throw InputError(space.source + ": objective metric \"" + o.metric + "\" is not a metric of a design (README lists them)");
  std::vector<const nlohmann::json*> ok;
  for (const nlohmann::json& r : results)
    if (r["status"] == "ok") ok.push_back(&r);
  std::vector<int> pareto;
  for (const nlohmann::json* a : ok) {
    bool dominated = false;
    for (const nlohmann::json* b : ok) {
      if (a == b) continue;
      bool no_worse = true, better = false;
      for (const Objective& o : space.objectives) {
        no_worse = no_worse && score(*b, o) <= score(*a, o);
        better = better || score(*b, o) < score(*a, o);
      }
      dominated = dominated || (no_worse && better);
    }
    if (!dominated) pareto.push_back((*a)["index"].get<int>());
  }
  std::ostringstream table, front;
  table << "index,status";
  for (const DesignParameter& p : space.parameters) table << ',' << p.key;
  for (const Objective& o : space.objectives) table << ',' << o.metric;
  table << ",reason\n";
  front << table.str();
  for (const nlohmann::json& r : results) {
    std::ostringstream row;
    row << r["index"].get<int>() << ',' << r["status"].get<std::string>();
    for (const DesignParameter& p : space.parameters) row << ',' << r["parameters"][p.key].get<double>();
    for (const Objective& o : space.objectives) {
      row << ',';
      if (r["status"] == "ok" && r["metrics"][o.metric].is_number()) row << r["metrics"][o.metric].get<double>();
    }
    std::string reason = r.value("reason", "");
    std::replace(reason.begin(), reason.end(), ',', ';');
    std::replace(reason.begin(), reason.end(), '\n', ' ');
    row << ',' << reason << '\n';
    table << row.str();
    if (std::find(pareto.begin(), pareto.end(), r["index"].get<int>()) != pareto.end()) front << row.str();
  }
  nlohmann::json out;
  out["space"] = space.name;
  out["designs"] = results.size();
  int counts[3] = {0, 0, 0};
  for (const nlohmann::json& r : results) ++counts[r["status"] == "ok" ? 0 : (r["status"] == "infeasible" ? 1 : 2)];
  out["ok"] = counts[0];
  out["infeasible"] = counts[1];
  out["failed"] = counts[2];
  out["objectives"] = nlohmann::json::array();
  out["best"] = nlohmann::json::object();
  for (const Objective& o : space.objectives) {
    out["objectives"].push_back({{"metric", o.metric}, {"direction", o.minimize ? "minimize" : "maximize"}});
    const nlohmann::json* best = nullptr;
    for (const nlohmann::json* r : ok)
      if (!best || score(*r, o) < score(*best, o)) best = r;
    out["best"][o.metric] = best ? nlohmann::json((*best)["index"]) : nlohmann::json(nullptr);
  }
  out["pareto"] = pareto;
  out["shard"] = std::to_string(command.shard) + "/" + std::to_string(command.shards);
  out["out_dir"] = dir;
  out["seconds"] = {{"total", since(start)}, {"per_design", results.empty() ? 0.0 : since(start) / results.size()}};
  // The first two objectives as a scatter, the Pareto designs filled.
  std::ostringstream scatter;
  if (space.objectives.size() >= 2 && !ok.empty()) {
    const Objective &ox = space.objectives[0], &oy = space.objectives[1];
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    const auto value = [](const nlohmann::json& r, const Objective& o) { return r["metrics"][o.metric].is_number() ? r["metrics"][o.metric].get<double>() : 0.0; };
    for (const nlohmann::json* r : ok) {
      x0 = std::min(x0, value(*r, ox)), x1 = std::max(x1, value(*r, ox));
      y0 = std::min(y0, value(*r, oy)), y1 = std::max(y1, value(*r, oy));
    }
    if (!(x1 > x0)) x1 = x0 + 1;
    if (!(y1 > y0)) y1 = y0 + 1;
    const auto px = [&](double x) { return 60 + (x - x0) / (x1 - x0) * 380; };
    const auto py = [&](double y) { return 250 - (y - y0) / (y1 - y0) * 220; };
    scatter << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"480\" height=\"300\" font-family=\"sans-serif\" font-size=\"11\">\n"
            << "<rect x=\"60\" y=\"30\" width=\"380\" height=\"220\" fill=\"none\" stroke=\"#999\"/>\n"
            << "<text x=\"250\" y=\"285\" text-anchor=\"middle\">" << xml_escape(ox.metric) << " (" << (ox.minimize ? "min" : "max") << ")</text>\n"
            << "<text x=\"12\" y=\"140\" transform=\"rotate(-90 12 140)\" text-anchor=\"middle\">" << xml_escape(oy.metric) << " (" << (oy.minimize ? "min" : "max")
            << ")</text>\n";
    for (const nlohmann::json* r : ok) {
      const int index = (*r)["index"].get<int>();
      const bool front_member = std::find(pareto.begin(), pareto.end(), index) != pareto.end();
      scatter << "<circle cx=\"" << px(value(*r, ox)) << "\" cy=\"" << py(value(*r, oy)) << "\" r=\"4\" fill=\"" << (front_member ? "#d62728" : "none")
              << "\" stroke=\"#d62728\"><title>design " << index << "</title></circle>\n";
    }
    scatter << "</svg>\n";
  }
  std::ostringstream html;
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>cavsim explore: " << xml_escape(space.name)
       << "</title></head><body style=\"font-family:sans-serif\"><h1>cavsim explore: " << xml_escape(space.name) << "</h1><p>" << results.size() << " designs: "
       << counts[0] << " ok, " << counts[1] << " infeasible, " << counts[2] << " failed. Pareto front: " << pareto.size()
       << " designs (filled).</p>" << (scatter.str().empty() ? "" : "<img src=\"pareto" + std::string(command.shards > 1 ? "-shard" + std::to_string(command.shard) : "") + ".svg\">")
       << "<pre>" << xml_escape(front.str()) << "</pre><p><a href=\"designs.csv\">designs.csv</a>, <a href=\"pareto.csv\">pareto.csv</a></p></body></html>\n";
  const std::string suffix = command.shards > 1 ? "-shard" + std::to_string(command.shard) : "";
  write_file_atomically(dir + "/designs" + suffix + ".csv", table.str());
  write_file_atomically(dir + "/pareto" + suffix + ".csv", front.str());
  if (!scatter.str().empty()) write_file_atomically(dir + "/pareto" + suffix + ".svg", scatter.str());
  write_file_atomically(dir + "/index" + suffix + ".html", html.str());
  write_file_atomically(dir + "/summary" + suffix + ".json", json_text(out));
  return out;
}

}  // namespace cavsim
