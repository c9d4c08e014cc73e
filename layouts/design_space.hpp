#pragma once
// Design spaces (README, "Design spaces"): a base layout plus parameters with ranges or
// lists, a sampling rule, the sweep each design gets and the objectives it is scored on.
#include <string>
#include <vector>

#include "layouts/layout.hpp"

namespace cavsim {

struct DesignParameter {
  std::string key;             // "generator.<name>", "material.<name>" or "sensor.<name>", as in the base file
  std::vector<double> values;  // list, or the grid points of a range
  double low = 0, high = 0;    // range (Latin hypercube draws within it)
  bool continuous = false;     // given as a range: the refinement may move it anywhere in it
};

struct Objective {
  std::string metric;          // e.g. "min_detectable_force_N.worst" (README lists them)
  bool minimize = true;
};

struct DesignSpace {
  std::string name, source;    // source: the space file
  std::string base_path;       // the base layout, resolved relative to the space file
  std::vector<DesignParameter> parameters;
  std::string sampling = "grid";  // grid | lhs | list
  int count = 0;               // lhs: number of designs
  unsigned seed = 1;           // lhs
  std::string sweep_grid = "7x7";
  std::vector<double> levels_N{3.0};
  std::string map_grid = "15x15";
  std::vector<Objective> objectives;
  int refine_evaluations = 0;  // [refine] evaluations: Nelder–Mead steps after the sample
  std::string digest;          // of the space file and its base layout file: same space, same digest
};

// Reads and checks a space file: InputError naming file, key and reason.
DesignSpace load_design_space(const std::string& path);

// The designs of a space in a deterministic order: one value per parameter each.
std::vector<std::vector<double>> sample_designs(const DesignSpace& space);

// The base layout with one design's values set, validated: InputError (the design is
// infeasible, with the reason) when it breaks a layout rule.
Layout design_layout(const DesignSpace& space, const std::vector<double>& values);

}  // namespace cavsim
