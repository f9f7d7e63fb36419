// The parameter table of a simulation (core/params.h): every adjustable parameter of
// SimulateRequest, declared once. The command line (`simulate`, `batch`), the REST API
// (/api/parameters, POST /api/simulate, sweeps, batch jobs) and the UI's labels come from it.
#pragma once

#include <string>
#include <vector>

#include "core/params.h"
#include "physics/simulate.h"

namespace kneesim {

// What the table takes from the data: the subjects (choices), the cadence range (steps/min, the
// trials' cadences widened by kCadenceToleranceSpm), the default training classes of Eq. (16),
// and the default engine. An empty context (no data yet) serves --help.
struct SimulateContext {
  std::vector<std::string> subjects;
  double cadence_min_spm = 30, cadence_max_spm = 250;
  std::vector<double> default_train_cadences_spm;
  Engine default_engine = Engine::kSimbody;
};
SimulateContext MakeSimulateContext(const std::vector<const ProcessedTrial*>& trials,
                                    const std::vector<double>& default_train_cadences_spm, Engine default_engine);

ParamTable<SimulateRequest> MakeSimulateParams(const SimulateContext& ctx);

// Checks that need several parameters (the centre of mass within a set length, the toe spring
// within half the foot height when both are set); InputError naming the dotted field.
void ValidateSimulateRequest(const SimulateRequest& r);

// Controller names with one line each, in the table's order.
struct ControllerInfo {
  ControllerKind kind;
  const char* name;
  const char* description;
};
const std::vector<ControllerInfo>& Controllers();

// Summary keys of a run, as RunSummaryJson writes them.
std::vector<std::string> SummaryKeys();

}  // namespace kneesim
