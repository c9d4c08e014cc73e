#pragma once
// `cavsim trace` (a recorded or synthesised trace -> presses with volumes, inverted when a
// layout is given) and `cavsim bench` (the virtual test bench: forward model + carriage
// motion + flow-sensor model -> a trace file).
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "designer/commands.hpp"

namespace cavsim {

struct TraceCommand {
  std::string trace_path;
  std::string layout_path;   // optional: names the cavities and enables the estimates
  MeshOverrides mesh;
  int mean_filter = 0;       // extra moving mean (samples)
  double max_gap_s = 0.1;
};
// JSON: file, samples, duration_s, cavities, offset_uL_per_s, drift_uL_per_s2, presses
// [{start_s, end_s, hold_s, volume_change_uL {name: value}, force_N (recorded peak, when
// present), estimate {x_mm, y_mm, force_N, consistent} (with a layout)}].
nlohmann::json run_trace(const TraceCommand& command);

struct BenchCommand {
  std::string layout_path;
  MeshOverrides mesh;
  Vec2 at_mm{0, 0};
  std::vector<double> levels_N;  // one press per level, in order
  std::string out_path;          // the trace CSV
  unsigned seed = 1;
  double step_mm = 0.04;         // paper: the printer's full step
  double step_period_s = 0.1;    // ASSUMPTION: one step every 0.1 s
  double hold_s = 1.0, rest_s = 0.8;
};
// JSON: file, samples, presses [{level_N, depth_mm, force_N, volume_change_uL}] (the true
// values of the forward model at each hold), sensor (the model's figures), seed.
nlohmann::json run_bench(const BenchCommand& command);

struct CalibrateCommand {
  std::string layout_path;
  MeshOverrides mesh;
  std::string presses_path;  // recorded presses (layouts/recorded/pad_table1.csv format)
  bool fit_nu = false;       // also fit the Poisson ratio in [0.40, 0.4995]
};
// JSON: youngs_modulus_MPa, standard_error_MPa, interval_95_MPa [lo, hi], chi2, readings,
// layout_youngs_modulus_MPa, poisson_ratio (with fit_nu also poisson_ratio_standard_error
// and nu_profile [{poisson_ratio, youngs_modulus_MPa, chi2}]), presses [{x_mm, y_mm,
// force_N, measured_uL, predicted_uL}] (predictions of the calibrated linear model).
nlohmann::json run_calibrate(const CalibrateCommand& command);

struct ValidateCommand {
  std::string layout_path;
  MeshOverrides mesh;
  std::string traces_dir;  // *.csv traces with metadata x_mm, y_mm (the press point) and a force_N column
  std::string out_dir;     // validation.json, presses.csv, index.html, worst_<k>.svg
};
// Every press of every trace inverted (model-based) and compared with its recorded point
// and peak force. JSON: layout, traces, presses, statistics (rows as in evaluate), worst
// [{file, press, position_error_mm, force_error_N, plot}], out_dir.
nlohmann::json run_validate(const ValidateCommand& command);

}  // namespace cavsim
