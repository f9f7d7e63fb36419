// `kneesim simulate`: closed-loop swings of one trial (paper section IV).
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>

#include "app/cli_common.h"
#include "core/text_util.h"
#include "core/error.h"
#include "physics/run_io.h"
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
  std::snprintf(line, sizeof line, "%-5s %-8s %10s %10s %10s %9s %9s %9s %10s %10s  %s\n", "swing", "status", "heel_min[m]",
                "toe_min[m]", "foot_min[m]", "knee_HC", "locked[s]", "tau_pk", "rms_IM", "rms_ref", "floor contact");
  o << line;
  for (const SwingRun& run : r.runs) {
    const SwingSummary& s = run.summary;
    std::string fc = "no";
    if (s.floor_contact.occurred)
      fc = (s.floor_contact.kind == "scuff" ? "scuff: " : "early heel contact: ") + s.floor_contact.point + " at " +
           F(s.floor_contact.t_s, "%.3f") + " s (" + s.floor_contact.phase + ", " + F(s.floor_contact.before_heel_contact_s, "%.3f") +
           " s before heel contact, " + F(1000 * s.floor_contact.depth_m, "%.1f") + " mm deep)";
    std::snprintf(line, sizeof line, "%-5d %-8s %10s %10s %10s %9s %9s %9s %10s %10s  %s\n", run.swing_index, ToString(run.status),
                  F(s.min_heel_clearance_m).c_str(), F(s.min_toe_clearance_m).c_str(), F(s.min_foot_clearance_m).c_str(),
                  F(s.knee_angle_at_heel_contact_rad).c_str(), F(s.locked_at_s, "%.3f").c_str(), F(s.peak_knee_torque_Nm, "%.2f").c_str(),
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
    SimulateRequest req;
    std::string condition = "steady", controller = "adaptive", stance = "rollover", engine = "simbody";
    std::string json, csv, mot;
    bool no_lock = false;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* cmd = app.add_subcommand(
      "simulate",
      "closed-loop prosthetic swings of one trial (Simbody model, Bullet foot-floor checks): knee angle, torque, "
      "clearances; every swing of the trial");
  o->data.Add(cmd);
  SimulateRequest& q = o->req;
  cmd->add_option("--trial", q.trial_id, "trial id as `kneesim trials` lists it (default: chosen by --condition, --cadence-spm, --subject)");
  cmd->add_option("--condition", o->condition, "steady, initiation or termination (without --trial)")
      ->check(CLI::IsMember({"steady", "initiation", "termination"}))
      ->capture_default_str();
  cmd->add_option("--cadence-spm", q.cadence_spm, "nominal cadence of the trial, steps/min (without --trial; default 100 for steady)");
  cmd->add_option("--subject", q.subject, "subject id, e.g. S1 (without --trial; default: the first)");
  cmd->add_option("--controller", o->controller,
                  "adaptive (Eq. (16)), fixed (Eq. (14), the initiation A), replay (recorded knee), timed (a recorded "
                  "knee against time since toe-off), echo (the intact knee of the previous step)")
      ->check(CLI::IsMember({"adaptive", "fixed", "replay", "timed", "echo"}))
      ->capture_default_str();
  cmd->add_option("--map", q.map_path, "fitted maps from `kneesim analyze --save-map` (default: fitted on the loaded trials)");
  cmd->add_option("--timed-trial", q.timed_trial_id, "trial whose first swing is the timed template (default: the subject's steady trial nearest 100 steps/min)");
  ProsthesisSettings& p = q.prepare.prosthesis;
  cmd->add_option("--prosthesis-mass-kg", p.mass_kg, "m3, kg (default 1.0, Table I)");
  cmd->add_option("--prosthesis-com-m", p.com_from_knee_m, "lg3, knee to centre of mass, m (default 0.848 of the length, Table I)");
  cmd->add_option("--prosthesis-inertia-kgm2", p.inertia_kgm2, "I3 about the centre of mass, kg m^2 (default 0.0238 scaled with length^2)");
  cmd->add_option("--prosthesis-length-m", p.length_m, "l3, knee axis to sole, m (default: the intact side's, else 0.501 scaled with stature)");
  cmd->add_option("--foot-length-m", p.foot_length_m, "prosthetic foot, heel to toe, m (default: de Leva for the stature)");
  cmd->add_option("--foot-dorsiflexion-rad", p.foot_dorsiflexion_rad, "foot alignment, toe-up turn of the sole, rad (default 0: sole perpendicular to the shank)");
  cmd->add_option("--foot-toe-spring-m", p.foot_toe_spring_m,
                  "height of the toe end above the flat sole (the forefoot rises from the ball at 72.5 % of the length), m "
                  "(default 5.8 % of the foot length: 15 mm on a 0.258 m foot; 0: a flat block)");
  KneeGains& g = q.settings.gains;
  cmd->add_option("--kp", g.kp_Nm_per_rad, "K_p of Eq. (21), N m/rad")->capture_default_str();
  cmd->add_option("--kd", g.kd_Nms_per_rad, "K_d of Eq. (21), N m s/rad")->capture_default_str();
  cmd->add_option("--kf", g.kf_Nms_per_rad, "K_f of Eq. (20), N m s/rad")->capture_default_str();
  cmd->add_flag("--no-lock", o->no_lock, "no mechanical lock at full extension");
  cmd->add_option("--stance", o->stance, "stance-leg model: rollover (fitted rocker), fixed-pivot, ankle (the naive chain)")
      ->check(CLI::IsMember({"rollover", "fixed-pivot", "ankle"}))
      ->capture_default_str();
  cmd->add_option("--engine", o->engine, "simbody, or closed-form (Eq. (19) integrated directly)")
      ->check(CLI::IsMember({"simbody", "closed-form"}))
      ->capture_default_str();
  cmd->add_option("--json", o->json, "write {\"runs\": [{trial, swing, controller, summary, series}]} to this file ('-' for stdout)");
  cmd->add_option("--csv", o->csv, "write the time series (t_s, q3_rad, ..., recorded_toe_y_m) to this file ('-' for stdout)");
  cmd->add_option("--mot", o->mot, "write hip and knee angles as an OpenSim motion file");
  cmd->callback([o, &exit_code] {
    SimulateRequest req = o->req;
    req.condition = ParseCondition(o->condition);
    req.controller = ParseControllerKind(o->controller);
    req.prepare.stance = ParseStanceModel(o->stance);
    req.engine = o->engine == "closed-form" ? Engine::kClosedForm : Engine::kSimbody;
    req.settings.lock = !o->no_lock;
    req.settings.Validate();  // bad gains fail before any loading
    const TrialLibrary lib = Load(o->data);
    const SimulateResult r = RunSimulate(lib, req);
    if (!o->json.empty()) WriteText(o->json, RunsJson(r.runs).dump(1) + "\n");
    if (!o->csv.empty()) WriteText(o->csv, RunsCsv(r.runs));
    if (!o->mot.empty()) WriteText(o->mot, RunsMot(r.runs, r.trial->trial.prosthetic_side));
    if (o->json != "-" && o->csv != "-") std::cout << RunsTable(r);
    bool all_ok = true;
    for (const SwingRun& run : r.runs)
      if (!run.ok()) {
        all_ok = false;
        std::fprintf(stderr, "error: %s swing %d (%s): %s: %s\n", run.trial_id.c_str(), run.swing_index, ToString(run.controller),
                     ToString(run.status), run.message.c_str());
      }
    exit_code = all_ok ? 0 : 1;
  });
}

}  // namespace kneesim::app
