// Pieces shared by the sub-commands: data options, progress on stderr, output files.
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

#include "core/gait/library.h"
#include "core/gait/pipeline.h"

namespace kneesim::app {

// Options of every command that reads trials (--data, --side, --no-forces, --cutoff-hz, --markers).
struct DataOptions {
  std::vector<std::string> data;
  std::string side = "right";
  bool no_forces = false;
  double cutoff_hz = 6.0;
  std::string markers;

  void Add(CLI::App* cmd);
  PipelineOptions Pipeline() const;
};

// Progress "what: done/total" on stderr, for long work.
ProgressFn StderrProgress(const char* what);

// Loads the trials (built-in library without --data), printing unusable files as warnings.
TrialLibrary Load(const DataOptions& d);

// Writes text to a file, or stdout for "-"; throws InputError naming the path on failure.
void WriteText(const std::string& path, const std::string& text);

// Registers a sub-command; its callback stores the exit code of the run in exit_code.
using CommandAdder = void (*)(CLI::App& app, int& exit_code);

void AddTrialsCommand(CLI::App& app, int& exit_code);  // app/cmd_trials.cpp
void AddStatesCommand(CLI::App& app, int& exit_code);  // app/cmd_trials.cpp
void AddAnalyzeCommand(CLI::App& app, int& exit_code);  // app/cmd_analyze.cpp
void AddSimulateCommand(CLI::App& app, int& exit_code);  // app/cmd_simulate.cpp
void AddReproduceCommand(CLI::App& app, int& exit_code); // app/cmd_reproduce.cpp
void AddServeCommand(CLI::App& app, int& exit_code);    // app/cmd_serve.cpp
void AddBatchCommand(CLI::App& app, int& exit_code);    // app/cmd_batch.cpp

}  // namespace kneesim::app
