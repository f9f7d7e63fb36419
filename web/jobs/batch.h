// Batch specs (one JSON format for `POST /api/jobs` and `kneesim batch`): a base parameter set
// plus a list of runs or a grid over dotted parameter names, expanded into simulate bodies.
//
//   {"base": {"cadence_spm": 100},
//    "grid": {"prosthesis.mass_kg": {"from": 0.6, "to": 3.0, "step": 0.2}, "gains.kp": [20, 40]}}
//   {"base": {...}, "runs": [{"subject": "S1"}, {"subject": "S2", "gains": {"kp": 40}}]}
//
// Grid keys expand in alphabetical order, the last key varying fastest; each run is the base with
// the run's fields merged over it (objects merge key by key).
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace kneesim::web {

inline constexpr size_t kMaxRunsPerJob = 20000;  // a larger spec is refused (413 with the count)

// Expands a spec into simulate bodies, in run order. Throws ApiError (400 naming the field, or
// 413 "too_many_runs" with the count) for a malformed spec.
std::vector<nlohmann::json> ExpandBatchSpec(const nlohmann::json& spec, size_t max_runs = kMaxRunsPerJob);

// Values of {from, to, step} (to included within 1e-9 of a step), rounded to 12 significant digits.
std::vector<double> RangeValues(double from, double to, double step, const std::string& field);

// Merges patch into base: objects key by key, other values replaced.
void MergeInto(nlohmann::json& base, const nlohmann::json& patch);

// Results of runs as CSV: one row per run, columns "run", the flattened parameters (dotted names),
// the summary keys and "error"; runs in the given order. Shards of the same spec merge into one.
std::string BatchResultsCsv(const std::vector<nlohmann::json>& outputs);

}  // namespace kneesim::web
