#pragma once
// `cavsim evaluate`: the paper's evaluation (Sec. V) on virtual data. "Measured" volumes
// come from a higher-fidelity forward model than the one that inverts them, plus seeded
// sensor noise; the scenarios R-ANN, Opti, Transfer and Model are scored on the protocol's
// test set as in Tables III/IV.
#include <nlohmann/json.hpp>
#include <string>

#include "designer/commands.hpp"
#include "sim/inverse.hpp"

namespace cavsim {

struct EvaluateCommand {
  std::string layout_path;
  MeshOverrides mesh;
  std::string out_dir;        // evaluation.json, table.md, index.html, predictions.csv
  double truth_scale = 0.7;   // element sizes of the "measured" model relative to the inverting one
  std::string measured_model = "linear";  // the measured data's model: linear | corotational | neohookean
  // The inverting model's response table: linear (default), or corotational | neohookean for
  // a load-dependent table corrected by that model's sweep of a 9 × 9 grid.
  std::string inverting_model = "linear";
  double levels_size_scale = 1;  // element sizes of the inverting levels' finite-strain sweep relative to the inverting mesh (1..4)
  int jobs = 0;               // finite-strain sweeps: worker processes (0: one per core)
  // Finite-strain sweeps (measured data and table levels): Newton iterations one position
  // may spend on all its levels (0: no limit); a position over it is left out.
  int newton_budget = SweepSettings{}.newton_budget_per_position;
  unsigned seed = 1;          // sensor noise and network initialisation
  int epochs = 2000;          // network training
  // The measured model presses the protocol's test set only: R-ANN (trained on the measured
  // training set) and Opti (R-ANN's position) are then left out of the report.
  bool measured_test_only = false;
  bool jobs_given = false, newton_budget_given = false;  // refused when both models are linear
  bool progress = true;
};
// JSON: layout, models {inverting, measured}, data (which model made which data), noise,
// test_points, model_inconsistent_points, scenarios_left_out (names), scenarios [{name, subset, points,
// position_error_mm {mean, std}, force_error_percent, force_error_N {mean, std}}], paper
// (the paper's table for the pad or the kidney, when the layout is one of them), out_dir,
// seconds.
nlohmann::json run_evaluate(const EvaluateCommand& command);

// Rows {name, subset, points, position_error_mm {mean, std}, force_error_percent,
// force_error_N {mean, std}} for All, < 11 N and > 11 N, and their Markdown table.
nlohmann::json error_rows(const std::string& name, const std::vector<ScoredPress>& presses);
std::string error_table_markdown(const nlohmann::json& rows);

}  // namespace cavsim
