// Service::RunSimulation and the web layer's view of the simulation (web/sim_adapter.h): the only
// web file that includes physics headers. One run = one prepared swing (physics PrepareSwing,
// cached by trial, swing and prosthesis), a controller built from the cached fit, RunSwing.
#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/error.h"
#include "core/json_util.h"
#include "core/method/inertial.h"
#include "core/method/knee_map.h"
#include "physics/closed_loop.h"
#include "physics/controllers.h"
#include "physics/run_io.h"
#include "physics/simulate.h"
#include "physics/swing_inputs.h"
#include "physics/swing_model.h"
#include "web/api_error.h"
#include "web/service.h"
#include "web/sim_adapter.h"

namespace kneesim::web {

// A swing prepared for the physics (PrepareSwing takes ~40 ms: the stance chain fit and the
// inertial motion), kept by its inputs.
struct Service::Prepared {
  SwingInputs inputs;
};

namespace {

using nlohmann::json;
using Vec2 = Eigen::Vector2d;

struct ControllerInfo {
  const char* name;
  const char* description;
};
constexpr ControllerInfo kControllers[] = {
    {"adaptive", "Eq. (16): cadence-adaptive map, A from the intact limbs' state at toe-off"},
    {"fixed", "Eq. (14): a fixed map A, the one fitted on gait-initiation swings (paper IV-C3)"},
    {"timed", "conventional: the subject's recorded knee at 100 steps/min against time since toe-off"},
    {"echo", "the intact side's knee over its previous swing, replayed from toe-off"},
    {"replay", "the knee prescribed to the recorded knee (no controller: checks the geometry)"},
};


std::string Exact(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

ProsthesisSettings Settings(const SimRequest& r) {
  ProsthesisSettings s;
  s.mass_kg = r.mass_kg;
  s.length_m = r.length_m;
  s.com_from_knee_m = r.com_from_knee_m;
  s.inertia_kgm2 = r.inertia_kgm2;
  s.foot_length_m = r.foot_length_m;
  s.foot_toe_spring_m = r.foot_toe_spring_m;
  s.foot_dorsiflexion_rad = r.foot_dorsiflexion_rad;
  return s;
}

// Which swing of the trial a condition simulates: the first step of an initiation, the last of a
// termination, the first complete one otherwise.
int ChooseSwing(const ProcessedTrial& t) {
  if (t.swings.empty()) throw ApiError(422, "no_swing", "trial", "trial '" + t.trial.id + "' has no prosthetic-side swing");
  return ConditionSwing(t);  // as `kneesim simulate` chooses
}

// The drawable motion of a run from its series.
RunFrames MakeFrames(const SwingRun& run, const SwingInputs& in, const std::string& caption) {
  const SwingSeries& s = run.series;
  RunFrames f;
  double best = 1e9;
  for (size_t i = 0; i < s.size(); ++i) {
    Pose p;
    p.stance_ankle = {s.contact_x_m[i], s.contact_y_m[i]};
    p.hip = {s.hip_x_m[i], s.hip_y_m[i]};
    p.knee = {s.knee_x_m[i], s.knee_y_m[i]};
    p.ankle = {s.ankle_x_m[i], s.ankle_y_m[i]};
    p.heel = {s.heel_x_m[i], s.heel_y_m[i]};
    p.ball = {s.ball_x_m[i], s.ball_y_m[i]};
    p.toe = {s.toe_x_m[i], s.toe_y_m[i]};
    p.trunk_top = {s.trunk_x_m[i], s.trunk_y_m[i]};
    f.t_s.push_back(s.t_s[i]);
    f.poses.push_back(p);
    f.q3_rad.push_back(s.q3_rad[i]);
    f.heel_trace_m.push_back(p.heel);
    // The lowest foot point in mid-swing (t1 -> t2), where the summary's foot clearance is taken.
    if (s.t_s[i] >= in.t1_s && s.t_s[i] <= in.t2_s && std::isfinite(s.foot_clearance_m[i]) && s.foot_clearance_m[i] < best) {
      best = s.foot_clearance_m[i];
      const Eigen::Vector2d* low = &p.heel;  // the sole's lowest point: heel, ball or toe end
      for (const Eigen::Vector2d* q : {&p.ball, &p.toe})
        if (q->y() < low->y()) low = q;
      f.clearance_point_m = {low->x(), s.foot_clearance_m[i]};
    }
  }
  f.has_clearance = best < 1e8;
  f.clearance_m = std::isfinite(run.summary.min_foot_clearance_m) ? run.summary.min_foot_clearance_m : best;
  if (f.has_clearance) f.clearance_point_m.y() = f.clearance_m;
  f.caption = caption;
  FinishFrames(f);
  return f;
}

}  // namespace

std::vector<std::string> ControllerNames() {
  std::vector<std::string> n;
  for (const auto& c : kControllers) n.push_back(c.name);
  return n;
}
json ControllerDescriptions() {
  json d = json::object();
  for (const auto& c : kControllers) d[c.name] = c.description;
  return d;
}
std::string DefaultController() { return "adaptive"; }
Gains DefaultGains() {
  const KneeGains g;
  return {g.kp_Nm_per_rad, g.kd_Nms_per_rad, g.kf_Nms_per_rad};
}
Limits ParameterLimits() {
  Limits l;
  l.foot_length_m = {0.05, 0.5};  // FootGeometry::Validate
  l.foot_toe_spring_m = {0.0, 0.03};        // and at most half the foot height (FootGeometry::Validate)
  l.foot_dorsiflexion_rad = {-0.3, 0.3};
  l.kp = {0.0, 1e4};              // KneeGains::Validate
  l.kd = {0.0, 1e3};
  l.kf = {0.0, 1e3};
  return l;
}
std::vector<std::string> SummaryKeys() {
  std::vector<std::string> keys;
  const json empty = kneesim::SummaryJson(SwingSummary{});
  for (const auto& [k, v] : empty.items()) keys.push_back(k);
  keys.push_back("knee_work_J");
  return keys;
}
std::string SimulationBackend() { return "physics RunSwing (Simbody model, or Eq. (19) in closed form)"; }

std::shared_ptr<const Service::Prepared> Service::Prepare(const ProcessedTrial& t, int swing_index, const SimRequest& r) {
  const std::string key = t.trial.id + "#" + std::to_string(swing_index) + "|" + Exact(r.mass_kg) + "|" + Exact(r.length_m) +
                          "|" + Exact(r.com_from_knee_m) + "|" + Exact(r.inertia_kgm2) + "|" + Exact(r.foot_length_m) + "|" +
                          Exact(r.foot_toe_spring_m) + "|" + Exact(r.foot_dorsiflexion_rad);
  return prepared_->Get(key, [&] {
    PrepareOptions po;
    po.prosthesis = Settings(r);
    try {
      return Prepared{PrepareSwing(t, swing_index, po)};
    } catch (const InputError& e) {
      const std::string f = e.field() == "swing" ? "trial" : request::Join("prosthesis", e.field());
      throw ApiError(422, "unusable_swing", f, "trial '" + t.trial.id + "' swing " + std::to_string(swing_index) + ": " + e.what());
    }
  });
}

std::shared_ptr<const Run> Service::RunSimulation(const SimRequest& r, bool store) {
  using request::Join;
  const auto t_start = std::chrono::steady_clock::now();
  auto trial = ChooseTrial(r);
  const ProcessedTrial& pt = *trial;
  const int swing_index = ChooseSwing(pt);
  const auto prepared = Prepare(pt, swing_index, r);
  const SwingInputs& in = prepared->inputs;

  ControllerSpec spec;
  spec.kind = ParseControllerKind(r.controller);
  std::shared_ptr<const Fit> fit;
  if (spec.kind == ControllerKind::kAdaptive || spec.kind == ControllerKind::kFixed) {
    fit = GetFit(r.FitProsthesis(), r.train_cadences_spm);
    if (spec.kind == ControllerKind::kAdaptive) {
      spec.adaptive = fit->maps.adaptive;
      spec.source = "adaptive map fitted on " + std::to_string(fit->maps.num_training_swings) + " swings";
    } else {
      if (!fit->maps.initiation)
        throw ApiError(422, "fit_failed", "controller", "no initiation map: the data has no usable gait-initiation swing");
      spec.fixed = *fit->maps.initiation;
      spec.source = "initiation map fitted on " + std::to_string(fit->maps.num_initiation_swings) + " swings";
    }
  }
  std::shared_ptr<const Prepared> timed_ref;
  if (spec.kind == ControllerKind::kTimed) {
    // The template: the same subject's steady walk nearest 100 steps/min (its own knee if none).
    SimRequest tr = r;
    tr.trial.clear();
    tr.condition = "steady";
    tr.cadence_spm = 100;
    tr.subject = pt.trial.subject;
    try {
      auto tt = ChooseTrial(tr);
      timed_ref = Prepare(*tt, ChooseSwing(*tt), r);
      spec.timed = MakeTimedTemplate(timed_ref->inputs);
    } catch (const ApiError&) {
      spec.timed.reset();  // the swing's own recorded knee
    }
  }

  SimulationSettings settings;
  settings.gains.kp_Nm_per_rad = r.kp_Nm_rad;
  settings.gains.kd_Nms_per_rad = r.kd_Nms_rad;
  settings.gains.kf_Nms_per_rad = r.kf_Nms_rad;
  const Engine engine = r.engine == "closed_form" ? Engine::kClosedForm : Engine::kSimbody;
  SwingRun sr = RunSwing(in, spec, settings, engine);
  if (sr.status == RunStatus::kInvalidInput) throw ApiError(400, "invalid_value", "", sr.message);
  if (!sr.ok())
    throw ApiError(422, "simulation_failed", "gains", std::string("the simulation ") + ToString(sr.status) + ": " + sr.message);

  auto run = std::make_shared<Run>();
  run->request = r;
  run->trial_id = pt.trial.id;
  run->summary = kneesim::SummaryJson(sr.summary);  // the simulate command's keys
  run->summary["knee_work_J"] = JsonNumber(sr.summary.knee_positive_work_J + sr.summary.knee_negative_work_J);  // net, for what-ifs
  if (!store) return run;
  run->id = runs_.NewId();
  const double toe_off = in.toe_off_s;
  run->columns.push_back("t_since_toe_off_s");
  run->series.emplace_back();
  for (double t : sr.series.t_s) run->series.back().push_back(t - toe_off);
  for (const auto& [name, col] : SeriesColumns(sr.series)) {
    run->columns.push_back(name);
    run->series.push_back(*col);
  }
  run->frames = MakeFrames(sr, in, pt.trial.id + "  " + r.controller);

  json series = json::object();
  for (size_t c = 0; c < run->columns.size(); ++c) {
    json col = json::array();
    for (double v : run->series[c]) col.push_back(JsonNumber(v));
    series[run->columns[c]] = std::move(col);
  }
  const ResolvedProsthesis& rp = sr.prosthesis;
  const double sim_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  run->response_json =
      json{{"run_id", run->id},
           {"trial_id", run->trial_id},
           {"subject", pt.trial.subject},
           {"condition", ToString(pt.trial.condition)},
           {"cadence_spm", JsonNumber(in.cadence_spm)},
           {"swing_index", swing_index},
           {"controller", r.controller},
           {"controller_source", sr.controller_source.empty() ? spec.source : sr.controller_source},
           {"engine", r.engine},
           {"request", r.ToJson()},
           {"prosthesis",
            {{"mass_kg", rp.link3.mass_kg},
             {"length_m", rp.link3.length_m},
             {"com_from_knee_m", rp.link3.com_from_knee_m},
             {"inertia_kgm2", rp.link3.inertia_kgm2},
             {"foot_length_m", rp.foot.length_m},
             {"length_source", rp.length_source}}},
           {"gains", {{"kp", sr.gains.kp_Nm_per_rad}, {"kd", sr.gains.kd_Nms_per_rad}, {"kf", sr.gains.kf_Nms_per_rad}}},
           {"summary", run->summary},
           {"events",
            {{"toe_off_s", in.toe_off_s},
             {"max_flexion_s", in.t1_s},
             {"max_extension_velocity_s", in.t2_s},
             {"heel_contact_s", in.heel_contact_s},
             {"floor_contact_s", JsonNumber(sr.summary.floor_contact.t_s)}}},
           {"frames", {{"t_begin_s", run->frames.t_begin_s()}, {"t_end_s", run->frames.t_end_s()}, {"time_column", "t_s"}}},
           {"timing", {{"total_s", sim_s}, {"fit_s", fit ? fit->fit_seconds : 0.0}, {"integrator_steps", sr.num_steps}}},
           {"notes", sr.notes},
           {"series", series}}
          .dump();
  runs_.Put(run->id, run);
  return run;
}

}  // namespace kneesim::web
