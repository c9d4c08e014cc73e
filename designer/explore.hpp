#pragma once
// `cavsim explore` and `cavsim merge`: every design of a design space meshed, swept on the
// linear fast path and scored; one result file per design (written atomically, so a rerun
// with resume skips it), the design table with scores, its Pareto front and a report page.
// Every file an exploration writes is a function of the space alone: a rerun, or shards
// merged, give byte-identical files (timings go to the command's JSON only).
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace cavsim {

struct ExploreCommand {
  std::string space_path;
  std::string out_dir;
  int budget = 0;             // > 0: only the first `budget` designs of the sample
  int shard = 0, shards = 1;  // this run takes the designs with index % shards == shard
  int jobs = 0;               // designs evaluated at once; 0: one per core
  bool resume = false;        // keep finished designs' result files
  bool progress = true;
};
// JSON: space, space_digest, designs (in this run), ok, infeasible, failed, objectives
// [{metric, direction}], pareto [design indices], ranking [indices, best first], best
// {metric: index}, refined (designs added by the refinement), shard, jobs,
// threads_per_job, out_dir, seconds {total, per_design}.
nlohmann::json run_explore(const ExploreCommand& command);

struct MergeCommand {
  std::vector<std::string> dirs;  // output folders of shard runs (or one shared folder)
  std::string out_dir;            // "": the first of dirs
};
// Combines the shards of one space into the exploration an unsharded run writes. InputError
// when a folder holds no shard, or shards of different spaces. JSON: as run_explore, plus
// shards (how many were found) and missing (design indices no shard has).
nlohmann::json run_merge(const MergeCommand& command);

}  // namespace cavsim
