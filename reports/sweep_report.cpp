#include "reports/sweep_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "layouts/layouts.hpp"
#include "reports/output_files.hpp"

namespace cavsim {

namespace {

std::string number(double v, const char* format = "%.6g") {
  char text[64];
  std::snprintf(text, sizeof text, format, v);
  return text;
}

// Viridis, sampled at five stops and interpolated linearly in RGB.
std::string colour(double t) {
  static const double stops[5][3] = {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}};
  t = std::clamp(t, 0.0, 1.0) * 4;
  const int k = std::min(3, static_cast<int>(t));
  const double f = t - k;
  char text[8];
  std::snprintf(text, sizeof text, "#%02x%02x%02x", static_cast<int>(std::lround(stops[k][0] + f * (stops[k + 1][0] - stops[k][0]))),
                static_cast<int>(std::lround(stops[k][1] + f * (stops[k + 1][1] - stops[k][1]))),
                static_cast<int>(std::lround(stops[k][2] + f * (stops[k + 1][2] - stops[k][2]))));
  return text;
}

// Outline of a cavity projected on the xy-plane: around each end the outer half of its
// projection, a circle of radius r for a round end (sphere, capsule) and for a flat one the
// ellipse its end disc projects to (semi-axes r across the axis, r·|cos tilt| along it: a
// circle for a vertical cylinder, two corners for a horizontal one).
std::vector<Vec2> cavity_outline(const Cavity& c) {
  const double ax = c.to_mm[0] - c.from_mm[0], ay = c.to_mm[1] - c.from_mm[1], az = c.to_mm[2] - c.from_mm[2];
  const double len = std::hypot(ax, ay), length_3d = std::hypot(len, az);
  const double ux = len > 0 ? ax / len : 1, uy = len > 0 ? ay / len : 0;
  const double r = c.radius_mm;
  const bool round = c.shape == Cavity::Shape::sphere || c.round_ends;
  const double along = round || length_3d == 0 ? r : r * std::abs(az) / length_3d;
  std::vector<Vec2> points;
  const double pi = 3.14159265358979323846;
  auto cap = [&](const Vec3& centre, double side) {
    constexpr int steps = 16;
    for (int s = 0; s <= steps; ++s) {
      const double a = -pi / 2 + pi * s / steps;  // from one side of the axis to the other, through its end
      const double axial = side * along * std::cos(a), across = side * r * std::sin(a);
      points.push_back({centre[0] + axial * ux - across * uy, centre[1] + axial * uy + across * ux});
    }
  };
  cap(c.to_mm, 1);
  cap(c.from_mm, -1);
  return points;
}

}  // namespace

std::string sweep_points_csv(const Layout& layout, const SweepData& data) {
  std::ostringstream out;
  out << "set,grid,level,nominal_force_N,x_mm,y_mm,u,v,depth_mm,force_N,contact_area_mm2";
  for (const Cavity& c : layout.cavities) out << ",dV_" << c.name << "_uL";
  out << '\n';
  for (const SweepPoint& p : data.points) {
    const SweepGrid& grid = data.protocol.grids[p.grid];
    out << grid.set << ',' << grid.nx << 'x' << grid.ny << ',' << p.level << ',' << number(grid.levels_N[p.level]) << ',' << number(p.at_mm[0]) << ','
        << number(p.at_mm[1]) << ',' << number(p.normalised[0]) << ',' << number(p.normalised[1]) << ',' << number(p.depth_mm, "%.9g") << ','
        << number(p.force_N, "%.9g") << ',' << number(p.contact_area_mm2);
    for (double v : p.volume_change_uL) out << ',' << number(v, "%.9g");
    out << '\n';
  }
  return out.str();
}

std::vector<MapLayer> sensing_layers(const Layout& layout, const SensingMap& map) {
  std::vector<MapLayer> layers;
  for (size_t c = 0; c < layout.cavities.size(); ++c) {
    const std::string& name = layout.cavities[c].name;
    layers.push_back({"sensitivity_" + name + ".svg", "sensitivity_" + name + "_uL_per_N", "Sensitivity of cavity " + name + " (−dΔV/dF)", "µL/N",
                      map.compression_uL_per_N[c], map.on_body, true, false});
  }
  layers.push_back({"sensitivity_total.svg", "sensitivity_total_uL_per_N", "Total sensitivity (−Σ dΔV/dF)", "µL/N", map.total_uL_per_N, map.on_body, true, false});
  layers.push_back({"min_detectable_force.svg", "min_detectable_force_N", "Minimum detectable force", "N", map.min_detectable_force_N, map.on_body, false, true});
  std::vector<char> bounded(map.on_body.size());
  for (size_t i = 0; i < bounded.size(); ++i) bounded[i] = map.on_body[i] && map.identifiable[i];
  layers.push_back({"position_bound.svg", "position_bound_mm", "Localization error bound (Cramér–Rao)", "mm", map.position_bound_mm, bounded, false, true});
  layers.push_back({"force_bound.svg", "force_bound_percent", "Force error bound (Cramér–Rao)", "%", map.force_bound_percent, bounded, false, true});
  // A cavity that never responds makes the detection limit infinite: such points are not
  // drawn and count as invalid in the statistics.
  for (MapLayer& layer : layers)
    for (size_t i = 0; i < layer.values.size(); ++i)
      if (!std::isfinite(layer.values[i]) && layer.valid[i]) layer.valid[i] = 0, ++layer.infinite_points;
  return layers;
}

nlohmann::json layer_statistics(const MapLayer& layer) {
  double sum = 0, lo = 1e300, hi = -1e300;
  int count = 0;
  for (size_t i = 0; i < layer.values.size(); ++i) {
    if (!layer.valid[i]) continue;
    sum += layer.values[i];
    lo = std::min(lo, layer.values[i]);
    hi = std::max(hi, layer.values[i]);
    ++count;
  }
  nlohmann::json stats = {{"valid_points", count}, {"points", layer.values.size()}, {"infinite_points", layer.infinite_points}, {"unit", layer.unit}};
  if (count == 0) {
    stats["mean"] = stats["worst"] = stats["best"] = nullptr;
    return stats;
  }
  stats["mean"] = sum / count;
  stats["worst"] = layer.higher_is_better ? lo : hi;
  stats["best"] = layer.higher_is_better ? hi : lo;
  return stats;
}

std::string heatmap_svg(const Layout& layout, const SensingMap& map, const MapLayer& layer) {
  const std::vector<Vec2> body = outline_polygon(layout.body);
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (const Vec2& p : body) {
    xmin = std::min(xmin, p[0]), xmax = std::max(xmax, p[0]);
    ymin = std::min(ymin, p[1]), ymax = std::max(ymax, p[1]);
  }
  const double plot = 420, margin = 20, bar_x = margin + plot + 30;
  const double scale = plot / std::max(xmax - xmin, ymax - ymin);
  const auto px = [&](double x) { return margin + (x - xmin) * scale; };
  const auto py = [&](double y) { return 50 + (ymax - y) * scale; };
  double lo = 1e300, hi = -1e300;
  for (size_t i = 0; i < layer.values.size(); ++i)
    if (layer.valid[i]) lo = std::min(lo, layer.values[i]), hi = std::max(hi, layer.values[i]);
  const bool log = layer.log_scale && lo > 0;
  const auto position = [&](double v) {
    if (!(hi > lo)) return 0.5;
    return log ? std::log(v / lo) / std::log(hi / lo) : (v - lo) / (hi - lo);
  };
  const double height = 50 + (ymax - ymin) * scale + 40;
  std::ostringstream svg;
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << number(bar_x + 110) << "\" height=\"" << number(std::max(height, 330.0))
      << "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg << "<text x=\"" << margin << "\" y=\"22\" font-size=\"15\">" << xml_escape(layer.title) << " [" << xml_escape(layer.unit) << "]</text>\n";
  svg << "<text x=\"" << margin << "\" y=\"40\" fill=\"#555\">" << xml_escape(layout.name) << ", " << (layer.higher_is_better ? "higher" : "lower")
      << " is better" << (log ? ", log scale" : "") << "</text>\n";
  std::ostringstream outline;
  for (const Vec2& p : body) outline << number(px(p[0]), "%.2f") << ',' << number(py(p[1]), "%.2f") << ' ';
  // A cell is centred on its lattice point, so the edge cells reach half a spacing past a
  // region that ends at the body's edge: they are clipped to the body, which lies inside the
  // plot, below the title.
  svg << "<clipPath id=\"body\"><polygon points=\"" << outline.str() << "\"/></clipPath>\n";
  svg << "<polygon fill=\"#ddd\" stroke=\"#333\" stroke-width=\"1.5\" points=\"" << outline.str() << "\"/>\n";
  svg << "<g shape-rendering=\"crispEdges\" clip-path=\"url(#body)\">\n";
  const double dx = map.nx > 1 ? map.size_mm[0] / (map.nx - 1) : map.size_mm[0];
  const double dy = map.ny > 1 ? map.size_mm[1] / (map.ny - 1) : map.size_mm[1];
  for (int j = 0; j < map.ny; ++j)
    for (int i = 0; i < map.nx; ++i) {
      const int cell = j * map.nx + i;
      if (!layer.valid[cell]) continue;
      const Vec2& at = map.at_mm[cell];
      svg << "<rect x=\"" << number(px(at[0] - dx / 2), "%.2f") << "\" y=\"" << number(py(at[1] + dy / 2), "%.2f") << "\" width=\""
          << number(dx * scale + 0.5, "%.2f") << "\" height=\"" << number(dy * scale + 0.5, "%.2f") << "\" fill=\"" << colour(position(layer.values[cell]))
          << "\"><title>(" << number(at[0], "%.2f") << ", " << number(at[1], "%.2f") << ") mm: " << number(layer.values[cell], "%.4g") << ' '
          << xml_escape(layer.unit) << "</title></rect>\n";
    }
  svg << "</g>\n";
  for (const Cavity& c : layout.cavities) {
    svg << "<polygon fill=\"none\" stroke=\"white\" stroke-width=\"2\" points=\"";
    for (const Vec2& p : cavity_outline(c)) svg << number(px(p[0]), "%.2f") << ',' << number(py(p[1]), "%.2f") << ' ';
    svg << "\"><title>cavity " << xml_escape(c.name) << "</title></polygon>\n";
    svg << "<text x=\"" << number(px((c.from_mm[0] + c.to_mm[0]) / 2), "%.1f") << "\" y=\"" << number(py((c.from_mm[1] + c.to_mm[1]) / 2) + 4, "%.1f")
        << "\" fill=\"white\" text-anchor=\"middle\">" << xml_escape(c.name) << "</text>\n";
  }
  // Sampling region and colour bar.
  svg << "<rect x=\"" << number(px(map.origin_mm[0]), "%.2f") << "\" y=\"" << number(py(map.origin_mm[1] + map.size_mm[1]), "%.2f") << "\" width=\""
      << number(map.size_mm[0] * scale, "%.2f") << "\" height=\"" << number(map.size_mm[1] * scale, "%.2f")
      << "\" fill=\"none\" stroke=\"#333\" stroke-dasharray=\"4 3\"/>\n";
  if (hi == lo) {
    // One value everywhere: one colour (the cells' middle one) and one label, not a scale.
    svg << "<rect x=\"" << number(bar_x) << "\" y=\"160\" width=\"18\" height=\"18\" fill=\"" << colour(0.5) << "\"/>\n"
        << "<text x=\"" << number(bar_x + 24) << "\" y=\"173\">" << number(lo, "%.3g") << "</text>\n"
        << "<text x=\"" << number(bar_x) << "\" y=\"200\">" << xml_escape(layer.unit) << "</text>\n";
  } else if (hi > lo) {
    const int steps = 40;
    const double bar_top = 50, bar_height = 240;
    for (int s = 0; s < steps; ++s)
      svg << "<rect x=\"" << number(bar_x) << "\" y=\"" << number(bar_top + bar_height * (steps - 1 - s) / steps, "%.2f") << "\" width=\"18\" height=\""
          << number(bar_height / steps + 0.5, "%.2f") << "\" fill=\"" << colour((s + 0.5) / steps) << "\"/>\n";
    for (int t = 0; t <= 4; ++t) {
      const double f = t / 4.0;
      const double v = log ? lo * std::pow(hi / lo, f) : lo + f * (hi - lo);
      svg << "<text x=\"" << number(bar_x + 24) << "\" y=\"" << number(bar_top + bar_height * (1 - f) + 4, "%.1f") << "\">" << number(v, "%.3g") << "</text>\n";
    }
    svg << "<text x=\"" << number(bar_x) << "\" y=\"" << number(bar_top + bar_height + 20) << "\">" << xml_escape(layer.unit) << "</text>\n";
  }
  svg << "</svg>\n";
  return svg.str();
}

std::string sweep_index_html(const Layout& layout, const nlohmann::json& summary, const std::vector<MapLayer>& layers) {
  std::ostringstream html;
  const std::string title = "cavsim sweep: " + xml_escape(layout.name);
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>" << title << "</title>\n"
       << "<style>body{font-family:sans-serif;margin:2em;max-width:1200px}table{border-collapse:collapse;margin:1em 0}"
       << "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}.maps img{margin:4px;border:1px solid #ddd}</style></head><body>\n";
  html << "<h1>" << title << "</h1>\n<p>Model: " << xml_escape(summary.value("model", "")) << ", protocol: " << xml_escape(summary.value("protocol", ""))
       << ", source: " << xml_escape(layout.source) << "</p>\n";
  if (summary.contains("maps_model"))
    html << "<p>The points were pressed with the " << xml_escape(summary.value("model", "")) << " model at level depths from "
         << xml_escape(summary.value("level_depths_from", "")) << "; the maps below are the " << xml_escape(summary.value("maps_model", "")) << " model's.</p>\n";
  if (summary.contains("failed_presses") && !summary["failed_presses"].empty()) {
    html << "<p>Left out: " << summary["failed_presses"].size() << " failed press(es), each with the levels above it at its position:</p>\n<ul>\n";
    for (const auto& failure : summary["failed_presses"]) html << "<li>" << xml_escape(failure.get<std::string>()) << "</li>\n";
    html << "</ul>\n";
  }
  if (summary.contains("calibration_notes"))
    for (const auto& note : summary["calibration_notes"]) html << "<p>" << xml_escape(note.get<std::string>()) << "</p>\n";
  html << "<h2>Layout</h2>\n<table><tr><th>parameter</th><th>value</th></tr>\n";
  const auto row = [&](const std::string& k, const std::string& v) { html << "<tr><td style=\"text-align:left\">" << xml_escape(k) << "</td><td>" << xml_escape(v) << "</td></tr>\n"; };
  if (layout.body.shape == Body::Shape::box)
    row("body (box) size mm", number(layout.body.size_mm[0]) + " × " + number(layout.body.size_mm[1]) + " × " + number(layout.body.size_mm[2]));
  else
    row("body (outline) thickness mm", number(layout.body.thickness_mm) + ", " + std::to_string(layout.body.points_mm.size()) + " outline points");
  row("Young's modulus MPa", number(layout.material.youngs_modulus_MPa));
  row("Poisson ratio", number(layout.material.poisson_ratio));
  row("indenter diameter mm", number(layout.indenter.diameter_mm));
  row("sampling region mm", "origin (" + number(layout.sampling.origin_mm[0]) + ", " + number(layout.sampling.origin_mm[1]) + "), size " +
                                number(layout.sampling.size_mm[0]) + " × " + number(layout.sampling.size_mm[1]));
  for (const Cavity& c : layout.cavities)
    row("cavity " + c.name, (c.shape == Cavity::Shape::sphere ? "sphere r " : (c.round_ends ? "capsule r " : "cylinder r ")) + number(c.radius_mm) + " mm, (" +
                                number(c.from_mm[0]) + ", " + number(c.from_mm[1]) + ", " + number(c.from_mm[2]) + ") to (" + number(c.to_mm[0]) + ", " +
                                number(c.to_mm[1]) + ", " + number(c.to_mm[2]) + ")");
  row("sensor noise", number(100 * layout.sensor.noise.relative) + " % of the reading + " + number(layout.sensor.noise.floor_uL) + " µL (σ)");
  row("contact threshold", number(layout.sensor.detection.threshold_uL_per_s) + " µL/s, response time " + number(layout.sensor.detection.response_time_s) + " s");
  if (summary.contains("mesh")) row("mesh", summary["mesh"].dump());
  html << "</table>\n<h2>Protocol</h2>\n<table><tr><th>set</th><th>grid</th><th>nominal N</th><th>depth mm</th><th>mean N</th><th>min N</th><th>max N</th><th>points</th></tr>\n";
  // null: no statistic (a level whose every press failed, a map without valid points).
  const auto cell = [&](const nlohmann::json& v) { return v.is_null() ? std::string("–") : number(v.get<double>(), "%.4g"); };
  for (const auto& level : summary["levels"])
    html << "<tr><td>" << xml_escape(level["set"].get<std::string>()) << "</td><td>" << xml_escape(level["grid"].get<std::string>()) << "</td><td>"
         << number(level["nominal_force_N"].get<double>()) << "</td><td>" << number(level["depth_mm"].get<double>(), "%.4f") << "</td><td>"
         << cell(level["mean_force_N"]) << "</td><td>" << cell(level["min_force_N"]) << "</td><td>" << cell(level["max_force_N"]) << "</td><td>"
         << level["points"].get<int>() << "</td></tr>\n";
  html << "</table>\n<h2>Maps</h2>\n<table><tr><th>map</th><th>unit</th><th>mean</th><th>worst</th><th>best</th><th>valid points</th></tr>\n";
  for (const MapLayer& layer : layers) {
    const nlohmann::json& s = summary["maps"][layer.key];
    html << "<tr><td style=\"text-align:left\">" << xml_escape(layer.title) << "</td><td>" << xml_escape(layer.unit) << "</td><td>" << cell(s["mean"]) << "</td><td>"
         << cell(s["worst"]) << "</td><td>" << cell(s["best"]) << "</td><td>" << s["valid_points"].get<int>() << " / " << s["points"].get<size_t>() << "</td></tr>\n";
  }
  html << "</table>\n";
  if (summary.contains("map_settings")) html << "<p>Map settings: " << xml_escape(summary["map_settings"].dump()) << "</p>\n";
  html << "<div class=\"maps\">\n";
  for (const MapLayer& layer : layers) html << "<img src=\"" << xml_escape(layer.file) << "\" alt=\"" << xml_escape(layer.title) << "\">\n";
  html << "</div>\n<p>Per-point data: <a href=\"points.csv\">points.csv</a>, summary: <a href=\"summary.json\">summary.json</a>.</p>\n</body></html>\n";
  return html.str();
}

}  // namespace cavsim
