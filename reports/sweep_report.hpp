#pragma once
// Sweep outputs: points.csv, summary statistics of the sensing maps, one SVG heatmap per
// map (body and cavity outlines drawn in) and an index.html that shows them.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "layouts/layout.hpp"
#include "sim/indentation_sweep.hpp"

namespace cavsim {

// One row per indentation: set, grid, level, nominal_force_N, x_mm, y_mm, u, v, depth_mm,
// force_N, contact_area_mm2, then dV_<cavity>_uL per cavity.
std::string sweep_points_csv(const Layout& layout, const SweepData& data);

// One scalar map over the sampling region, ready to draw.
struct MapLayer {
  std::string file;               // e.g. "sensitivity_total.svg"
  std::string key;                // summary key, e.g. "sensitivity_total_uL_per_N"
  std::string title, unit;
  std::vector<double> values;     // nx·ny, as SensingMap
  std::vector<char> valid;        // nx·ny
  bool higher_is_better = true;   // decides what "worst" means
  bool log_scale = false;
  int infinite_points = 0;        // on the body, but infinite there (a force no cavity detects, a bound the readings cannot give): not valid
};
// The layers of a sweep: compression sensitivity per cavity and in total, minimum
// detectable force, Cramér–Rao position and force bounds.
std::vector<MapLayer> sensing_layers(const Layout& layout, const SensingMap& map);

// {mean, worst, best, valid_points, points, infinite_points, unit} of a layer over its valid
// points (mean/worst/best null when none; infinite points are left out of them and counted).
nlohmann::json layer_statistics(const MapLayer& layer);

// SVG heatmap of a layer in the layout frame (x right, y up), with a colour bar.
std::string heatmap_svg(const Layout& layout, const SensingMap& map, const MapLayer& layer);

// index.html: the layout's parameters, the protocol levels, the map statistics and images.
std::string sweep_index_html(const Layout& layout, const nlohmann::json& summary, const std::vector<MapLayer>& layers);

}  // namespace cavsim
