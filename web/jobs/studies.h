// What-if studies on the job queue (physics/study.h): a study is a job whose runs are its plan's,
// stored in SQLite like every job (so it survives a restart and resumes), with progress (rate and
// ETA) and the aggregated results computed from the stored run outputs. No HTTP: the server's
// /api/studies routes call it.
#pragma once

#include <nlohmann/json.hpp>

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "physics/study.h"
#include "web/jobs/jobs.h"

namespace kneesim::web {

class StudyManager {
 public:
  // plan: a study spec to its plan (physics' PlanStudy on the server's simulator); InputError for a
  // bad spec.
  using PlanFn = std::function<StudyPlan(const nlohmann::json& spec)>;
  StudyManager(JobManager& jobs, PlanFn plan) : jobs_(jobs), plan_(std::move(plan)) {}

  // Plans and queues a study: 202 {study_id, runs, n_swings, configurations}. ApiError naming the
  // field (413 "too_many_runs" with the count).
  nlohmann::json Submit(const nlohmann::json& spec);
  nlohmann::json List() const;
  // {study_id, name, status, progress {done, total, failed, rate_runs_per_s, eta_s}, results (the
  // aggregate so far)}; with rows, the per-run outputs from offset, at most limit.
  nlohmann::json Get(int64_t id, bool rows = false, size_t offset = 0, size_t limit = 100) const;
  std::string RowsCsv(int64_t id) const;
  nlohmann::json Cancel(int64_t id);

 private:
  std::shared_ptr<const StudyPlan> Plan(int64_t id) const;  // ApiError 404 when not a study

  JobManager& jobs_;
  PlanFn plan_;
  mutable std::mutex mu_;
  mutable std::map<int64_t, std::shared_ptr<const StudyPlan>> plans_;  // parsed stored plans
};

}  // namespace kneesim::web
