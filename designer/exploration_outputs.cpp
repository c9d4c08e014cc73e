#include "designer/exploration_outputs.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numeric>
#include <optional>
#include <sstream>

#include "layouts/errors.hpp"
#include "reports/output_files.hpp"

namespace cavsim {

namespace {

bool is_ok(const nlohmann::json& r) { return r.value("status", "") == "ok"; }

// The metric in the "smaller is better" sense, or +inf when the design has none.
double oriented(const nlohmann::json& r, const Objective& o) {
  if (!is_ok(r) || !r["metrics"].contains(o.metric) || !r["metrics"][o.metric].is_number()) return std::numeric_limits<double>::infinity();
  const double v = r["metrics"][o.metric].get<double>();
  return o.minimize ? v : -v;
}

// An ok design with a value for every objective (a map statistic is null where no point of
// the map has one, e.g. position bounds of a design with too few cavities).
bool scorable(const nlohmann::json& r, const std::vector<Objective>& objectives) {
  return std::all_of(objectives.begin(), objectives.end(), [&](const Objective& o) { return std::isfinite(oriented(r, o)); });
}

// The metric's value as the design file has it (its sign as measured).
double metric(const nlohmann::json& r, const Objective& o) { return r["metrics"][o.metric].get<double>(); }

// Indices (into results) of the scorable designs no other scorable design dominates.
std::vector<size_t> pareto_front(const std::vector<Objective>& objectives, const std::vector<nlohmann::json>& results) {
  std::vector<size_t> front;
  for (size_t a = 0; a < results.size(); ++a) {
    if (!scorable(results[a], objectives)) continue;
    bool dominated = false;
    for (size_t b = 0; b < results.size() && !dominated; ++b) {
      if (a == b || !scorable(results[b], objectives)) continue;
      bool no_worse = true, better = false;
      for (const Objective& o : objectives) {
        no_worse = no_worse && oriented(results[b], o) <= oriented(results[a], o);
        better = better || oriented(results[b], o) < oriented(results[a], o);
      }
      dominated = no_worse && better;
    }
    if (!dominated) front.push_back(a);
  }
  return front;
}

std::string csv_row(const ExplorationInfo& info, const nlohmann::json& r, double score) {
  std::ostringstream row;
  row.precision(10);
  row << r["index"].get<int>() << ',' << r["status"].get<std::string>() << ',' << r.value("origin", "sample");
  // Design files of an older build may lack a parameter or metric: an empty cell then.
  const auto number = [](const nlohmann::json& table, const std::string& key) {
    return table.is_object() && table.contains(key) && table[key].is_number() ? std::optional<double>(table[key].get<double>()) : std::nullopt;
  };
  for (const std::string& key : info.parameters) {
    row << ',';
    if (const auto value = number(r.value("parameters", nlohmann::json()), key)) row << *value;
  }
  for (const Objective& o : info.objectives) {
    row << ',';
    if (const auto value = number(r.value("metrics", nlohmann::json()), o.metric); value && is_ok(r)) row << *value;
  }
  row << ',';
  if (std::isfinite(score)) row << score;
  std::string reason = r.value("reason", "");
  std::replace(reason.begin(), reason.end(), ',', ';');
  std::replace(reason.begin(), reason.end(), '\n', ' ');
  row << ',' << reason << '\n';
  return row.str();
}

// The first two objectives as a scatter, the Pareto designs filled.
std::string pareto_svg(const ExplorationInfo& info, const std::vector<nlohmann::json>& results, const std::vector<size_t>& front) {
  const Objective &ox = info.objectives[0], &oy = info.objectives[1];
  const auto plotted = [&](const nlohmann::json& r) { return scorable(r, {ox, oy}); };
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const nlohmann::json& r : results) {
    if (!plotted(r)) continue;
    x0 = std::min(x0, metric(r, ox)), x1 = std::max(x1, metric(r, ox));
    y0 = std::min(y0, metric(r, oy)), y1 = std::max(y1, metric(r, oy));
  }
  if (!(x1 > x0)) x1 = x0 + 1;
  if (!(y1 > y0)) y1 = y0 + 1;
  const auto px = [&](double x) { return 60 + (x - x0) / (x1 - x0) * 380; };
  const auto py = [&](double y) { return 250 - (y - y0) / (y1 - y0) * 220; };
  std::ostringstream svg;
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"480\" height=\"300\" font-family=\"sans-serif\" font-size=\"11\">\n"
      << "<rect x=\"60\" y=\"30\" width=\"380\" height=\"220\" fill=\"none\" stroke=\"#999\"/>\n"
      << "<text x=\"250\" y=\"285\" text-anchor=\"middle\">" << xml_escape(ox.metric) << " (" << (ox.minimize ? "min" : "max") << ")</text>\n"
      << "<text x=\"12\" y=\"140\" transform=\"rotate(-90 12 140)\" text-anchor=\"middle\">" << xml_escape(oy.metric) << " (" << (oy.minimize ? "min" : "max")
      << ")</text>\n";
  for (const double x : {x0, x1}) svg << "<text x=\"" << px(x) << "\" y=\"264\" text-anchor=\"middle\">" << x << "</text>\n";
  for (const double y : {y0, y1}) svg << "<text x=\"56\" y=\"" << py(y) + 4 << "\" text-anchor=\"end\">" << y << "</text>\n";
  for (size_t i = 0; i < results.size(); ++i) {
    if (!plotted(results[i])) continue;
    const bool member = std::find(front.begin(), front.end(), i) != front.end();
    svg << "<circle cx=\"" << px(metric(results[i], ox)) << "\" cy=\"" << py(metric(results[i], oy)) << "\" r=\"4\" fill=\"" << (member ? "#d62728" : "none")
        << "\" stroke=\"#d62728\"><title>design " << results[i]["index"].get<int>() << "</title></circle>\n";
  }
  svg << "</svg>\n";
  return svg.str();
}

}  // namespace

const std::vector<std::string>& design_map_keys() {
  static const std::vector<std::string> keys = {"min_detectable_force_N", "position_bound_mm", "force_bound_percent", "sensitivity_total_uL_per_N"};
  return keys;
}

ExplorationInfo exploration_info(const DesignSpace& space, int designs_total) {
  ExplorationInfo info{space.name, space.digest, {}, space.objectives, designs_total};
  for (const DesignParameter& p : space.parameters) info.parameters.push_back(p.key);
  return info;
}

ExplorationInfo exploration_info_from(const nlohmann::json& summary, const std::string& source) {
  try {
    ExplorationInfo info;
    info.name = summary.at("space").get<std::string>();
    info.digest = summary.at("space_digest").get<std::string>();
    info.parameters = summary.at("parameters").get<std::vector<std::string>>();
    for (const nlohmann::json& o : summary.at("objectives")) info.objectives.push_back({o.at("metric").get<std::string>(), o.at("direction") == "minimize"});
    info.designs_total = summary.at("designs_total").get<int>();
    return info;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(source + ": not an exploration summary (" + e.what() + ")");
  }
}

std::vector<ObjectiveScale> objective_scales(const std::vector<Objective>& objectives, const std::vector<nlohmann::json>& results) {
  std::vector<ObjectiveScale> scales;
  for (const Objective& o : objectives) {
    ObjectiveScale s{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
    for (const nlohmann::json& r : results)
      if (const double v = oriented(r, o); std::isfinite(v)) s.best = std::min(s.best, v), s.worst = std::max(s.worst, v);
    if (!std::isfinite(s.best)) s = {0, 1};
    scales.push_back(s);
  }
  return scales;
}

double design_score(const nlohmann::json& result, const std::vector<Objective>& objectives, const std::vector<ObjectiveScale>& scales) {
  double sum = 0;
  for (size_t k = 0; k < objectives.size(); ++k) {
    const double v = oriented(result, objectives[k]);
    if (!std::isfinite(v)) return std::numeric_limits<double>::infinity();
    const double span = scales[k].worst - scales[k].best;
    sum += span > 1e-12 * std::max(1.0, std::abs(scales[k].best)) ? (v - scales[k].best) / span : 0.0;
  }
  return sum / static_cast<double>(objectives.size());
}

nlohmann::json write_exploration(const ExplorationInfo& info, const std::vector<nlohmann::json>& results, const std::string& dir,
                                 const std::string& suffix) {
  const std::vector<size_t> front = pareto_front(info.objectives, results);
  const std::vector<ObjectiveScale> scales = objective_scales(info.objectives, results);
  std::vector<double> scores;
  for (const nlohmann::json& r : results) scores.push_back(design_score(r, info.objectives, scales));
  std::vector<size_t> ranking;
  for (size_t i = 0; i < results.size(); ++i)
    if (std::isfinite(scores[i])) ranking.push_back(i);
  std::stable_sort(ranking.begin(), ranking.end(), [&](size_t a, size_t b) { return scores[a] < scores[b]; });

  std::ostringstream header;
  header << "index,status,origin";
  for (const std::string& key : info.parameters) header << ',' << key;
  for (const Objective& o : info.objectives) header << ',' << o.metric;
  header << ",score,reason\n";
  std::string table = header.str(), front_table = header.str();
  for (size_t i = 0; i < results.size(); ++i) {
    const std::string row = csv_row(info, results[i], scores[i]);
    table += row;
    if (std::find(front.begin(), front.end(), i) != front.end()) front_table += row;
  }

  nlohmann::json summary;
  summary["space"] = info.name;
  summary["space_digest"] = info.digest;
  summary["parameters"] = info.parameters;
  summary["objectives"] = nlohmann::json::array();
  for (const Objective& o : info.objectives) summary["objectives"].push_back({{"metric", o.metric}, {"direction", o.minimize ? "minimize" : "maximize"}});
  summary["designs_total"] = info.designs_total;
  summary["designs"] = results.size();
  int ok = 0, infeasible = 0, failed = 0;
  for (const nlohmann::json& r : results) (is_ok(r) ? ok : r.value("status", "") == "infeasible" ? infeasible : failed)++;
  summary["ok"] = ok;
  summary["infeasible"] = infeasible;
  summary["failed"] = failed;
  summary["pareto"] = nlohmann::json::array();
  for (size_t i : front) summary["pareto"].push_back(results[i]["index"]);
  summary["ranking"] = nlohmann::json::array();
  for (size_t i : ranking) summary["ranking"].push_back(results[i]["index"]);
  summary["best"] = nlohmann::json::object();
  for (const Objective& o : info.objectives) {
    const nlohmann::json* best = nullptr;
    for (const nlohmann::json& r : results)
      if (std::isfinite(oriented(r, o)) && (!best || oriented(r, o) < oriented(*best, o))) best = &r;
    summary["best"][o.metric] = best ? (*best)["index"] : nlohmann::json(nullptr);  // null: no design has a value
  }

  const bool scatter = info.objectives.size() >= 2 &&
                       std::any_of(results.begin(), results.end(), [&](const nlohmann::json& r) { return scorable(r, {info.objectives[0], info.objectives[1]}); });
  std::ostringstream html;
  html.precision(4);
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>cavsim explore: " << xml_escape(info.name)
       << "</title></head><body style=\"font-family:sans-serif\"><h1>cavsim explore: " << xml_escape(info.name) << "</h1>\n<p>" << results.size()
       << " designs: " << ok << " ok, " << infeasible << " infeasible, " << failed << " failed. Pareto front: " << front.size()
       << " designs (filled). Score: mean over the objectives of (value - best) / (worst - best) over the ok designs; 0 is best on all.</p>\n";
  if (scatter) html << "<img src=\"pareto" << suffix << ".svg\">\n";
  html << "<h2>Ranking</h2>\n<table border=\"1\" cellspacing=\"0\" cellpadding=\"3\"><tr><th>rank</th><th>design</th>";
  for (const std::string& key : info.parameters) html << "<th>" << xml_escape(key) << "</th>";
  for (const Objective& o : info.objectives) html << "<th>" << xml_escape(o.metric) << " (" << (o.minimize ? "min" : "max") << ")</th>";
  html << "<th>score</th></tr>\n";
  for (size_t k = 0; k < ranking.size() && k < 20; ++k) {
    const nlohmann::json& r = results[ranking[k]];
    html << "<tr><td>" << k + 1 << "</td><td>" << r["index"].get<int>() << "</td>";
    for (const std::string& key : info.parameters) html << "<td>" << r["parameters"][key].get<double>() << "</td>";
    for (const Objective& o : info.objectives) html << "<td>" << metric(r, o) << "</td>";
    html << "<td>" << scores[ranking[k]] << "</td></tr>\n";
  }
  html << "</table>\n";
  if (!ranking.empty()) {
    html << "<h2>Maps of the best designs</h2>\n<table><tr>";
    for (size_t k = 0; k < ranking.size() && k < 3; ++k) html << "<th>rank " << k + 1 << ": design " << results[ranking[k]]["index"].get<int>() << "</th>";
    html << "</tr>\n";
    for (const std::string& map : design_map_keys()) {
      html << "<tr>";
      for (size_t k = 0; k < ranking.size() && k < 3; ++k)
        html << "<td><img width=\"360\" src=\"designs/design-" << results[ranking[k]]["index"].get<int>() << "/" << map << ".svg\"></td>";
      html << "</tr>\n";
    }
    html << "</table>\n";
  }
  html << "<h2>Pareto front</h2>\n<pre>" << xml_escape(front_table) << "</pre><p><a href=\"designs" << suffix << ".csv\">designs" << suffix
       << ".csv</a>, <a href=\"pareto" << suffix << ".csv\">pareto" << suffix << ".csv</a>, <a href=\"summary" << suffix << ".json\">summary" << suffix
       << ".json</a></p></body></html>\n";

  std::vector<std::pair<std::string, std::string>> files = {{"designs" + suffix + ".csv", table}, {"pareto" + suffix + ".csv", front_table}};
  if (scatter) files.emplace_back("pareto" + suffix + ".svg", pareto_svg(info, results, front));
  files.emplace_back("index" + suffix + ".html", html.str());
  files.emplace_back("summary" + suffix + ".json", json_text(summary));
  write_files_atomically(dir, files);
  std::error_code ec;
  if (!scatter) std::filesystem::remove(dir + "/pareto" + suffix + ".svg", ec);  // an earlier run's, not this one's
  return summary;
}

}  // namespace cavsim
