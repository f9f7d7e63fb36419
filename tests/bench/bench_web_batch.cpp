// Batch figures: a 1,000-run sweep (built-in trial S1 at 100 steps/min, closed loop through
// Simbody, summaries only) run by the job queue of `kneesim serve` (SQLite store, two workers) and
// by the plain worker loop of `kneesim batch`, printed side by side (targets: under 10 s on the
// 2-core machine; the queue within 20 % of the plain loop). The sweep is over the gains, which
// share one fit of the maps; a sweep over prosthesis values refits the maps once per value.
#include <benchmark/benchmark.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "web/jobs/batch.h"
#include "web/jobs/jobs.h"
#include "web/service.h"

namespace kneesim::web {
namespace {

using nlohmann::json;

const json kSpec = json::parse(R"({"base": {"subject": "S1", "cadence_spm": 100},
  "grid": {"gains.kp": {"from": 10, "to": 59, "step": 1}, "gains.kd": {"from": 1, "to": 20, "step": 1}}})");

Service& Warm() {
  static Service* s = [] {
    auto* svc = new Service(ServiceOptions{});
    svc->RunSummary(json{{"subject", "S1"}, {"cadence_spm", 100}});  // fit and prepare once
    return svc;
  }();
  return *s;
}

void BM_Sweep1000_JobQueueSqlite(benchmark::State& st) {
  Service& svc = Warm();
  for (auto _ : st) {
    const std::string db = (std::filesystem::temp_directory_path() / "kneesim_bench_jobs.db").string();
    for (const char* sfx : {"", "-wal", "-shm"}) std::filesystem::remove(db + sfx);
    JobStore store(db);
    JobManager jobs(
        store, [&](const json& b) { return svc.Validate(b); }, [&](const json& b) { return svc.RunSummary(b); }, 2);
    const int64_t id = jobs.Submit(kSpec)["job_id"];
    jobs.Wait(id);
    st.counters["runs"] = static_cast<double>(jobs.Get(id, false)["done"].get<int64_t>());
  }
}
BENCHMARK(BM_Sweep1000_JobQueueSqlite)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

void BM_Sweep1000_PlainWorkers(benchmark::State& st) {
  Service& svc = Warm();
  const std::vector<json> bodies = ExpandBatchSpec(kSpec);
  const ValidateFn validate = [&](const json& b) { return svc.Validate(b); };
  const SummaryFn run = [&](const json& b) { return svc.RunSummary(b); };
  for (auto _ : st) {
    std::atomic<size_t> next{0};
    std::vector<json> out(bodies.size());
    auto worker = [&] {
      for (size_t i; (i = next++) < bodies.size();) out[i] = RunOutput(validate, run, bodies[i]);
    };
    std::thread a(worker), b(worker);
    a.join();
    b.join();
    st.counters["runs"] = static_cast<double>(out.size());
  }
}
BENCHMARK(BM_Sweep1000_PlainWorkers)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace
}  // namespace kneesim::web

BENCHMARK_MAIN();
