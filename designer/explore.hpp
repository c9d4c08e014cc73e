#pragma once
// `cavsim explore`: every design of a design space meshed, swept on the linear fast path
// and scored; results per design (atomically, so a rerun with resume skips them), the
// design table, its Pareto front and a report page.
#include <nlohmann/json.hpp>
#include <string>

namespace cavsim {

struct ExploreCommand {
  std::string space_path;
  std::string out_dir;
  int budget = 0;             // > 0: only the first `budget` designs of the sample
  int shard = 0, shards = 1;  // this run takes the designs with index % shards == shard
  bool resume = false;        // keep finished designs' result files
  bool progress = true;
};
// JSON: space, designs (in this run), ok, infeasible, failed, objectives [{metric,
// direction}], pareto [design indices], best {metric: index}, seconds {total,
// per_design}, out_dir.
nlohmann::json run_explore(const ExploreCommand& command);

}  // namespace cavsim
