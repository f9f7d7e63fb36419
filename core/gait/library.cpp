#include "core/gait/library.h"

#include "core/error.h"
#include "core/io/io.h"
#include "core/synth/synth.h"

namespace kneesim {

const ProcessedTrial* TrialLibrary::Find(const std::string& id) const {
  for (const auto& t : trials)
    if (t.trial.id == id) return &t;
  return nullptr;
}

std::vector<std::string> TrialLibrary::Ids() const {
  std::vector<std::string> ids;
  for (const auto& t : trials) ids.push_back(t.trial.id);
  return ids;
}

TrialLibrary LoadTrials(const std::vector<std::string>& paths, const PipelineOptions& opt, const ProgressFn& progress) {
  TrialLibrary lib;
  if (paths.empty()) {
    lib.source = "builtin (seed " + std::to_string(kBuiltinSeed) + ")";
    const auto subjects = BuiltinSubjects();
    const auto specs = BuiltinTrialSpecs();
    int done = 0;
    for (const auto& spec : specs) {
      const Recording rec = SynthesizeTrial(subjects.at(spec.subject), spec);
      try {
        lib.trials.push_back(ProcessRecording(rec, opt));
      } catch (const InputError& e) {
        lib.errors.push_back({rec.source_path, e.what()});
      }
      if (progress) progress(++done, static_cast<int>(specs.size()));
    }
    return lib;
  }
  const auto files = ExpandDataPaths(paths);
  if (files.empty()) throw InputError("data", "no loadable files (.c3d, .trc, .mot, .sto, .csv) in the given paths");
  for (const auto& p : paths) lib.source += (lib.source.empty() ? "" : ", ") + p;
  int done = 0;
  for (const auto& f : files) {
    try {
      lib.trials.push_back(ProcessFile(f, opt));
    } catch (const InputError& e) {
      lib.errors.push_back({f, e.what()});
    }
    if (progress) progress(++done, static_cast<int>(files.size()));
  }
  return lib;
}

}  // namespace kneesim
