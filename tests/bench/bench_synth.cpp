// Timing of the built-in reference gait: one trial, the whole library, and the library through
// the pipeline (target: library synthesis + processing under 200 ms on one core).
#include <benchmark/benchmark.h>

#include "core/gait/pipeline.h"
#include "core/synth/synth.h"

namespace kneesim {
namespace {

void BM_SynthesizeTrial(benchmark::State& state) {
  const auto subjects = BuiltinSubjects();
  const SynthTrialSpec spec{0, Condition::kSteady, static_cast<double>(state.range(0)), 1};
  int64_t frames = 0;
  for (auto _ : state) {
    Recording rec = SynthesizeTrial(subjects[0], spec);
    frames += rec.markers->num_frames;
    benchmark::DoNotOptimize(rec);
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SynthesizeTrial)->Arg(70)->Arg(100)->Arg(130)->Unit(benchmark::kMicrosecond);

void BM_SynthesizeSpecialTrial(benchmark::State& state) {
  const auto subjects = BuiltinSubjects();
  const SynthTrialSpec spec{0, static_cast<Condition>(state.range(0)), 100.0, 1};
  for (auto _ : state) benchmark::DoNotOptimize(SynthesizeTrial(subjects[0], spec));
}
BENCHMARK(BM_SynthesizeSpecialTrial)
    ->Arg(static_cast<int>(Condition::kInitiation))
    ->Arg(static_cast<int>(Condition::kTermination))
    ->Unit(benchmark::kMicrosecond);

void BM_SynthesizeLibrary(benchmark::State& state) {
  size_t trials = 0;
  for (auto _ : state) {
    auto lib = SynthesizeLibrary();
    trials = lib.size();
    benchmark::DoNotOptimize(lib);
  }
  state.counters["trials"] = static_cast<double>(trials);
  state.counters["us/trial"] = benchmark::Counter(static_cast<double>(trials) * state.iterations(),
                                                  benchmark::Counter::kIsRate | benchmark::Counter::kInvert,
                                                  benchmark::Counter::kIs1000);
}
BENCHMARK(BM_SynthesizeLibrary)->Unit(benchmark::kMillisecond);

void BM_SynthesizeAndProcessLibrary(benchmark::State& state) {
  size_t swings = 0;
  for (auto _ : state) {
    swings = 0;
    for (const Recording& rec : SynthesizeLibrary()) {
      const ProcessedTrial pt = ProcessRecording(rec);
      swings += pt.swings.size();
      benchmark::DoNotOptimize(pt);
    }
  }
  state.counters["swings"] = static_cast<double>(swings);
}
BENCHMARK(BM_SynthesizeAndProcessLibrary)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace kneesim

BENCHMARK_MAIN();
