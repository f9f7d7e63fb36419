// Pieces shared by the commands that run many simulations without a server (`kneesim batch`,
// `kneesim study`): spec files, the progress bar, the server's job queue run in memory, shards and
// their merge.
#pragma once

#include <nlohmann/json.hpp>

#include <chrono>
#include <mutex>
#include <string>
#include <vector>

#include "web/jobs/jobs.h"

namespace kneesim::app {

// A JSON file (a spec, a shard's output); InputError naming `field` and the path when unreadable
// or not JSON.
nlohmann::json ReadJsonFile(const std::string& path, const std::string& field);

// "\r[#####-----] done/total runs, rate runs/s, ETA s" on stderr, at most ten times a second.
class ProgressBar {
 public:
  explicit ProgressBar(size_t total);
  void Update(size_t done);

 private:
  size_t total_;
  std::chrono::steady_clock::time_point start_, last_{};
  std::mutex mu_;
};

// The runs `bodies` through the job queue of `kneesim serve` (web/jobs), with its store in memory,
// on `workers` threads (0: one per core), with a progress bar. Returns each run's output
// ({"run", "parameters", ...record | "error"}) in run order, "run" being the index in bodies.
std::vector<nlohmann::json> RunOnJobQueue(const std::vector<nlohmann::json>& bodies, const web::ValidateFn& validate,
                                          const web::SummaryFn& run, int workers, const std::string& name);

// The indices of shard "K/N" of n runs (every N-th from K); all of them for an empty shard.
std::vector<size_t> ShardIndices(const std::string& shard, size_t n);

// Shards' outputs joined: each part {"spec", "total", <rows_key>: [{"run", ...}]} from the same spec;
// rows sorted by run, a run in two parts or beyond the total is an error. `first` gets the first
// part (for its other keys); returns the rows and sets missing to the runs in no part.
std::vector<nlohmann::json> MergeShardRows(const std::vector<std::string>& parts, const std::string& rows_key,
                                           nlohmann::json& first, size_t& missing);

}  // namespace kneesim::app
