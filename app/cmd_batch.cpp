// `kneesim batch`: the batch spec of POST /api/jobs run without a server, with a progress bar,
// sharding for cluster array jobs, and merging of the shards' outputs.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

#include "app/cli_common.h"
#include "core/error.h"
#include "core/text_util.h"
#include "web/jobs/batch.h"
#include "web/jobs/jobs.h"
#include "physics/run_io.h"
#include "physics/sim_params.h"
#include "physics/simulate.h"
#include "web/jobs/job_store.h"

namespace kneesim::app {
namespace {

using nlohmann::json;

json ReadJsonFile(const std::string& path, const std::string& field) {
  const std::string text = ReadWholeFile(path);
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    throw InputError(field, path + ": not valid JSON (" + e.what() + ")");
  }
}

// "\r[#####-----] done/total runs, rate runs/s, ETA s" on stderr, at most ten times a second.
class ProgressBar {
 public:
  explicit ProgressBar(size_t total) : total_(total), start_(std::chrono::steady_clock::now()) {}
  void Update(size_t done) {
    std::lock_guard<std::mutex> lock(mu_);
    const auto now = std::chrono::steady_clock::now();
    if (done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0;
    const double eta = rate > 0 ? (total_ - done) / rate : 0;
    const int width = 30, filled = total_ ? static_cast<int>(width * done / total_) : width;
    std::fprintf(stderr, "\r[%s%s] %zu/%zu runs, %.1f runs/s, ETA %.0f s ", std::string(filled, '#').c_str(),
                 std::string(width - filled, '-').c_str(), done, total_, rate, eta);
    if (done == total_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  size_t total_;
  std::chrono::steady_clock::time_point start_, last_{};
  std::mutex mu_;
};

void WriteOutputs(const std::string& out, const json& doc) {
  const std::string ext = FileExtensionLower(out);
  if (out == "-" || ext == "json") {
    WriteText(out, doc.dump(2) + "\n");
  } else if (ext == "csv") {
    WriteText(out, web::BatchResultsCsv(doc.at("results").get<std::vector<json>>()));
  } else {
    throw InputError("out", out + ": unknown output type (allowed: .csv, .json, or - for JSON on stdout)");
  }
}

int Merge(const std::vector<std::string>& parts, const std::string& out) {
  json merged;
  std::vector<json> results;
  std::vector<char> seen;
  for (const auto& p : parts) {
    const json part = ReadJsonFile(p, "merge");
    for (const char* k : {"spec", "total", "results"})
      if (!part.contains(k)) throw InputError("merge", p + ": not a kneesim batch output (no '" + k + "')");
    if (merged.is_null()) {
      merged = {{"spec", part["spec"]}, {"total", part["total"]}};
      seen.assign(part["total"].get<size_t>(), 0);
    } else if (part["spec"] != merged["spec"] || part["total"] != merged["total"]) {
      throw InputError("merge", p + ": comes from another spec than " + parts.front());
    }
    for (const auto& r : part["results"]) {
      const size_t i = r.at("run").get<size_t>();
      if (i >= seen.size()) throw InputError("merge", p + ": run " + std::to_string(i) + " is beyond the spec's runs");
      if (seen[i]) throw InputError("merge", p + ": run " + std::to_string(i) + " appears twice");
      seen[i] = 1;
      results.push_back(r);
    }
  }
  std::sort(results.begin(), results.end(), [](const json& a, const json& b) { return a["run"] < b["run"]; });
  size_t missing = 0;
  for (char s : seen) missing += !s;
  merged["results"] = results;
  merged["missing_runs"] = missing;
  WriteOutputs(out, merged);
  if (missing) std::fprintf(stderr, "warning: %zu of %zu runs are in none of the parts\n", missing, seen.size());
  return missing ? 1 : 0;
}

}  // namespace

void AddBatchCommand(CLI::App& app, int& exit_code) {
  struct Opts {
    DataOptions data;
    ParamOptions params;
    std::string spec, out = "-", shard;
    int workers = 0;
    std::vector<std::string> merge;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* cmd = app.add_subcommand(
      "batch", "run a batch spec (base + runs or grid, as POST /api/jobs takes it) without a server; "
               "each run gives {parameters, summary} or {parameters, error}");
  o->data.Add(cmd);
  cmd->add_option("spec", o->spec, "the batch spec, a JSON file (see README, \"Batch specs\")");
  cmd->add_option("--out", o->out, "results file: .csv (one row per run) or .json; '-' writes JSON to stdout")->capture_default_str();
  cmd->add_option("--workers", o->workers, "worker threads (0: one per core)")->check(CLI::Range(0, 256))->capture_default_str();
  cmd->add_option("--shard", o->shard, "K/N: run only every N-th run starting at K (cluster array jobs); join with --merge");
  cmd->add_option("--merge", o->merge, "join the JSON outputs of shards (instead of running a spec)");
  // The simulation options of `kneesim simulate`, merged into the spec's base (the spec's runs and
  // grid still set their own values).
  o->params.Add(cmd, MakeSimulateParams(SimulateContext{}).Specs());
  cmd->callback([o, &exit_code] {
    if (!o->merge.empty()) {
      exit_code = Merge(o->merge, o->out);
      return;
    }
    if (o->spec.empty()) throw InputError("spec", "give a batch spec file, or --merge with the shards' outputs");
    json spec = ReadJsonFile(o->spec, "spec");
    o->params.Body(MakeSimulateParams(SimulateContext{}).Specs(), /*precheck=*/true);  // bad values before loading
    const std::vector<json> bodies0 = web::ExpandBatchSpec(spec);  // errors name the spec's field
    std::vector<size_t> mine;
    int k = 0, n = 1;
    if (!o->shard.empty()) std::tie(k, n) = web::ParseShard(o->shard);
    for (size_t i = static_cast<size_t>(k); i < bodies0.size(); i += static_cast<size_t>(n)) mine.push_back(i);

    // One path: the simulator of `kneesim simulate` and of the server, its table, the job queue.
    const auto lib = std::make_shared<const TrialLibrary>(Load(o->data));
    Simulator sim(lib, SimulatorOptions{}, o->data.data.empty() ? "builtin" : "data");
    const json overrides = o->params.Body(sim.Params()->Specs());
    std::vector<json> bodies;
    for (size_t i : mine) {
      json b = bodies0[i];
      web::MergeInto(b, overrides);
      bodies.push_back(std::move(b));
    }
    const web::ValidateFn validate = [&sim](const json& b) { return sim.ToJson(sim.Parse(b)); };
    const web::SummaryFn run = [&sim](const json& b) {
      const SimulationOutcome out = sim.Run(sim.Parse(b));
      if (!out.run.ok())
        throw InputError("gains", std::string("the simulation ") + ToString(out.run.status) + ": " + out.run.message, "unusable");
      return RunSummaryJson(out.run.summary);
    };
    for (size_t j = 0; j < bodies.size(); ++j) {
      try {
        validate(bodies[j]);
      } catch (const InputError& e) {
        throw InputError("", "run " + std::to_string(mine[j]) + ": " + e.what(), e.code());  // what() names the field
      }
    }
    const int workers = o->workers > 0 ? o->workers : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    web::JobStore store(":memory:");  // the queue's store, in memory: the outputs go to --out
    web::JobManager jobs(store, validate, run, std::min<int>(workers, std::max<size_t>(1, bodies.size())));
    std::vector<json> results;
    size_t failed = 0;
    ProgressBar bar(bodies.size());
    if (!bodies.empty()) {
      const int64_t id = jobs.Submit(json{{"name", spec.value("name", "")}, {"runs", bodies}})["job_id"];
      while (true) {
        const json st = jobs.Get(id, false);
        bar.Update(st["done"].get<size_t>());
        if (st["status"] != "running" && st["status"] != "queued") break;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      for (json r : jobs.Results(id)) {
        const size_t j = r.at("run").get<size_t>();
        r["run"] = mine.at(j);
        if (r.contains("error")) ++failed;
        results.push_back(std::move(r));
      }
    } else {
      bar.Update(0);
    }
    const json doc = {{"spec", spec}, {"total", bodies0.size()}, {"shard", o->shard.empty() ? "0/1" : o->shard},
                      {"results", results}};
    WriteOutputs(o->out, doc);
    if (failed) std::fprintf(stderr, "warning: %zu of %zu runs failed (see their \"error\")\n", failed, bodies.size());
    exit_code = 0;
  });
}

}  // namespace kneesim::app
