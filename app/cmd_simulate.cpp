// `kneesim simulate`: closed-loop swings of one trial (paper section IV).
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>

#include "app/cli_common.h"
#include "core/error.h"
#include "core/text_util.h"
#include "physics/run_io.h"
#include "physics/sim_params.h"
#include "physics/simulate.h"

namespace kneesim::app {

void AddSimulateCommand(CLI::App& app, int& exit_code);

namespace {

// A table cell: "-" for unknown values (FormatCell), %.4f by default.
std::string F(double v, const char* f = "%.4f") { return FormatCell(v, f); }

std::string RunsTable(const SimulateResult& r) {
  std::ostringstream o;
  o << "trial " << r.trial->trial.id << ", controller " << (r.runs.empty() ? "-" : ToString(r.runs.front().controller));
  if (!r.map_source.empty()) o << ", maps " << r.map_source;
  o << "\n";
  char line[512];
  std::snprintf(line, sizeof line, "%-5s %-8s %10s %10s %10s %9s %9s %9s %10s %10s  %s\n", "swing", "status",
                "heel_min[m]", "toe_min[m]", "foot_min[m]", "knee_HC", "locked[s]", "tau_pk", "rms_IM", "rms_ref",
                "floor contact");
  o << line;
  for (const SwingRun& run : r.runs) {
    const SwingSummary& s = run.summary;
    std::string fc = "no";
    if (s.floor_contact.occurred)
      fc = (s.floor_contact.kind == "scuff" ? "scuff: " : "early heel contact: ") + s.floor_contact.point + " at " +
           F(s.floor_contact.t_s, "%.3f") + " s (" + s.floor_contact.phase + ", " +
           F(s.floor_contact.before_heel_contact_s, "%.3f") + " s before heel contact, " +
           F(1000 * s.floor_contact.depth_m, "%.1f") + " mm deep)";
    std::snprintf(line, sizeof line, "%-5d %-8s %10s %10s %10s %9s %9s %9s %10s %10s  %s\n", run.swing_index,
                  ToString(run.status), F(s.min_heel_clearance_m).c_str(), F(s.min_toe_clearance_m).c_str(),
                  F(s.min_foot_clearance_m).c_str(), F(s.knee_angle_at_heel_contact_rad).c_str(),
                  F(s.locked_at_s, "%.3f").c_str(), F(s.peak_knee_torque_Nm, "%.2f").c_str(),
                  F(s.rms_error_vs_inertial_rad).c_str(), F(s.rms_error_vs_reference_rad).c_str(), fc.c_str());
    o << line;
  }
  o << "(heel/toe/foot clearance in m; knee angle at heel contact in rad, 2 pi = 6.2832 straight; peak |tau| in N m;"
       " RMS of q3 against the inertial motion and the recorded knee in rad)\n";
  return o.str();
}

}  // namespace

void AddSimulateCommand(CLI::App& app, int& exit_code) {
  struct Opts {
    DataOptions data;
    ParamOptions params;
    std::string map, json, csv, mot;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* cmd = app.add_subcommand(
      "simulate",
      "closed-loop prosthetic swings of one trial (Simbody model, Bullet foot-floor checks): knee angle, torque, "
      "clearances; every swing of the trial unless --swing is given");
  o->data.Add(cmd);
  // The simulation's options are the parameter table's (physics/sim_params.h), as the REST API takes them.
  const ParamTable<SimulateRequest> help_table = MakeSimulateParams(SimulateContext{});
  o->params.Add(cmd, help_table.Specs());
  cmd->add_option("--map", o->map,
                  "fitted maps from `kneesim analyze --save-map` (default: fitted on the loaded trials)");
  cmd->add_option("--json", o->json,
                  "write {\"runs\": [{trial, swing, controller, summary, series}]} to this file ('-' for stdout)");
  cmd->add_option("--csv", o->csv,
                  "write the time series (t_s, q3_rad, ..., recorded_toe_y_m) to this file ('-' for stdout)");
  cmd->add_option("--mot", o->mot, "write hip and knee angles as an OpenSim motion file");
  cmd->callback([o, &exit_code] {
    // Bad values fail before any loading (choices that depend on the data are checked after it).
    const ParamTable<SimulateRequest> pre = MakeSimulateParams(SimulateContext{});
    o->params.Body(pre.Specs(), /*precheck=*/true);
    SimulatorOptions so;
    if (!o->map.empty()) {
      so.maps = LoadFittedMaps(o->map);
      so.maps_source = o->map;
    }
    const auto lib = std::make_shared<const TrialLibrary>(Load(o->data));
    Simulator sim(lib, so, o->data.data.empty() ? "builtin" : "data");
    const SimulateRequest req = sim.Parse(o->params.Body(sim.Params()->Specs()));
    SimulateResult r;
    std::vector<SimulationOutcome> outs;
    try {
      if (o->params.Given("swing")) outs.push_back(sim.Run(req));
      else outs = sim.RunEverySwing(req);
    } catch (const InputError& e) {
      // Too few walks in the lab's own files to fit the maps on: say what else can drive the knee.
      if (e.code() != "unusable" || o->data.data.empty() || !o->map.empty() ||
          (e.field() != "adaptive_map" && e.field() != "fixed_map" && e.field() != "train_cadences_spm"))
        throw;
      throw InputError(e.field(),
                       e.message() +
                           "; fit the maps on more walks (or on the built-in data: `kneesim analyze --save-map "
                           "maps.json`) and pass them with --map maps.json, or choose a controller that needs no "
                           "map (--controller timed, echo or replay)",
                       e.code());
    }
    r.trial = outs.front().trial.get();
    for (const auto& out : outs) r.runs.push_back(out.run);
    if (req.controller == ControllerKind::kAdaptive || req.controller == ControllerKind::kFixed)
      r.map_source = o->map.empty() ? "fitted on the loaded trials (" + lib->source + ")" : o->map;
    if (!o->json.empty()) WriteText(o->json, RunsJson(r.runs).dump(1) + "\n");
    if (!o->csv.empty()) WriteText(o->csv, RunsCsv(r.runs));
    if (!o->mot.empty()) WriteText(o->mot, RunsMot(r.runs, r.trial->trial.prosthetic_side));
    if (o->json != "-" && o->csv != "-") std::cout << RunsTable(r);
    bool all_ok = true;
    for (const SwingRun& run : r.runs)
      if (!run.ok()) {
        all_ok = false;
        std::fprintf(stderr, "error: %s swing %d (%s): %s: %s\n", run.trial_id.c_str(), run.swing_index,
                     ToString(run.controller), ToString(run.status), run.message.c_str());
      }
    exit_code = all_ok ? 0 : 1;
  });
}

}  // namespace kneesim::app
