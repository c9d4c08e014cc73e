#pragma once
// The files of an exploration (designer/explore.hpp): scores and ranking, designs.csv,
// pareto.csv, the Pareto scatter, the report page and summary.json. Shared by explore
// and merge, so that both write the same bytes for the same designs.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "layouts/design_space.hpp"

namespace cavsim {

// What the outputs need to know of a space. Kept in every summary, so that merge works
// from output folders alone.
struct ExplorationInfo {
  std::string name, digest;
  std::vector<std::string> parameters;  // keys, in the space's order
  std::vector<Objective> objectives;
  int designs_total = 0;                // designs of the whole exploration (all shards)
};
ExplorationInfo exploration_info(const DesignSpace& space, int designs_total);
// Reads the info back from a summary; InputError naming `source` when it is not one.
ExplorationInfo exploration_info_from(const nlohmann::json& summary, const std::string& source);

// Normalisation of one objective over a set of designs: its best and worst value, both in
// the "smaller is better" sense (a maximised metric enters negated).
struct ObjectiveScale {
  double best = 0, worst = 1;
};
std::vector<ObjectiveScale> objective_scales(const std::vector<Objective>& objectives, const std::vector<nlohmann::json>& results);

// Scalarised objective of one design result: the mean over objectives of
// (value − best) / (worst − best), 0 for a design best on every objective, 1 for one worst
// on all (beyond 1 outside the scales' designs). +inf for a design that is not ok.
double design_score(const nlohmann::json& result, const std::vector<Objective>& objectives, const std::vector<ObjectiveScale>& scales);

// Writes designs<suffix>.csv, pareto<suffix>.csv, pareto<suffix>.svg, index<suffix>.html
// and summary<suffix>.json into dir; results are design result objects in index order.
// Returns the summary (space, space_digest, parameters, objectives, designs_total,
// designs, ok, infeasible, failed, pareto, ranking, best).
nlohmann::json write_exploration(const ExplorationInfo& info, const std::vector<nlohmann::json>& results, const std::string& dir,
                                 const std::string& suffix);

// Maps each design result writes (designs/design-<index>/<file>) and the report shows.
const std::vector<std::string>& design_map_keys();

}  // namespace cavsim
