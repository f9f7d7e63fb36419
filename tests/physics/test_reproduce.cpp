// Section IV as the paper ran it, on the built-in library under the default (tracking) gains: each
// of the paper's qualitative findings, the tracking criterion the default gains were chosen by
// (physics/README.md, "Gains"), the gain study and the outputs' units.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "core/gait/library.h"
#include "core/io/io.h"
#include "physics/reproduce.h"
#include "physics/run_io.h"
#include "physics/sim_params.h"
#include "physics/simulate.h"

namespace kneesim {
namespace {

class Section4 : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    lib_ = std::make_unique<TrialLibrary>(LoadTrials({}, PipelineOptions{}));
    ReproduceOptions o;
    o.threads = 2;
    result_ = std::make_unique<ReproduceResult>(Reproduce(*lib_, o));
  }
  static void TearDownTestSuite() {
    result_.reset();
    lib_.reset();
  }
  static std::vector<const ConditionRun*> Runs(const ConditionResult& c, ControllerKind k) {
    std::vector<const ConditionRun*> v;
    for (const auto& r : c.runs)
      if (r.controller == k) v.push_back(&r);
    return v;
  }
  static const GainStudyRow* Study(double kp, const std::string& condition, ControllerKind k) {
    for (const auto& g : result_->gain_study)
      if (g.kp_Nm_per_rad == kp && g.condition == condition && g.controller == k) return &g;
    return nullptr;
  }
  static std::unique_ptr<TrialLibrary> lib_;
  static std::unique_ptr<ReproduceResult> result_;
};
std::unique_ptr<TrialLibrary> Section4::lib_;
std::unique_ptr<ReproduceResult> Section4::result_;

TEST_F(Section4, DefaultGainsAreTheTrackingPreset) {
  const KneeGains& g = result_->settings.gains;
  EXPECT_EQ(result_->settings.gain_preset, GainPreset::kTracking);
  EXPECT_DOUBLE_EQ(g.kp_Nm_per_rad, 300.0);
  EXPECT_DOUBLE_EQ(g.kd_Nms_per_rad, 15.6);
  EXPECT_DOUBLE_EQ(g.kf_Nms_per_rad, 100.0);
  // K_d is critical damping for Table I's J = 0.204 kg m^2: 2 sqrt(300 * 0.204) = 15.65.
  EXPECT_NEAR(g.kd_Nms_per_rad, 2 * std::sqrt(g.kp_Nm_per_rad * kTableIKneeInertia_kgm2), 0.1);
  const KneeGains gentle = KneeGains::Preset(GainPreset::kGentle);
  EXPECT_DOUBLE_EQ(gentle.kp_Nm_per_rad, 25.0);
  EXPECT_DOUBLE_EQ(gentle.kd_Nms_per_rad, 4.5);
  EXPECT_DOUBLE_EQ(gentle.kf_Nms_per_rad, 100.0);
}

// The criterion of physics/README.md: over the steady swings (adaptive, 85-130 steps/min) the knee
// follows q3d within 0.02 rad RMS once the start is over (from 0.1 s after toe-off), with a peak
// torque and a loop bandwidth a powered knee has (at most kActuatorPeakTorque_Nm = 200 N m;
// sqrt(K_p/J) / 2 pi at most 16 Hz).
TEST_F(Section4, DefaultGainsMeetTheTrackingCriterion) {
  double worst_rms = 0, sum_rms = 0, worst_torque = 0;
  int n = 0;
  for (const ConditionRun* r : Runs(result_->steady, ControllerKind::kAdaptive)) {
    ASSERT_EQ(r->status, RunStatus::kOk) << r->trial << ": " << r->message;
    const double rms = r->summary.rms_error_vs_desired_after_start_rad;
    ASSERT_TRUE(std::isfinite(rms)) << r->trial;
    worst_rms = std::max(worst_rms, rms);
    sum_rms += rms;
    worst_torque = std::max(worst_torque, r->summary.peak_knee_torque_Nm);
    ++n;
  }
  ASSERT_GT(n, 0);
  // Measured: mean 0.0168 rad (worst run 0.078 rad, at 130 steps/min), largest peak torque 140.6 N m
  // (the first output, the start from the recorded knee), 6.1 Hz. The bounds are the criterion's own.
  const double f_hz = std::sqrt(result_->settings.gains.kp_Nm_per_rad / kTableIKneeInertia_kgm2) / (2 * kPi);
  std::printf(
      "steady, adaptive, %d runs: tracking RMS after the start mean %.4f rad, worst %.4f rad; largest peak torque "
      "%.1f N m; loop natural frequency %.1f Hz\n",
      n, sum_rms / n, worst_rms, worst_torque, f_hz);
  EXPECT_LE(sum_rms / n, 0.02) << "mean tracking RMS " << sum_rms / n << " rad over " << n << " steady runs";
  EXPECT_LE(worst_torque, kActuatorPeakTorque_Nm) << "largest peak knee torque " << worst_torque << " N m";
  EXPECT_LE(f_hz, 16.0);
}

// Condition 1 (the paper's Figs. 14, 15): the heel clears the floor and the knee is within 0.15 rad
// of full extension at heel contact in every steady run.
TEST_F(Section4, SteadyEveryRunHeelClearAndExtended) {
  int n = 0, clear = 0, ext = 0;
  double lowest_heel = 1e9, worst_knee = 0;
  for (const ConditionRun* r : Runs(result_->steady, ControllerKind::kAdaptive)) {
    ++n;
    clear += RunHeelClear(r->summary);
    ext += RunExtended(r->summary);
    lowest_heel = std::min(lowest_heel, r->summary.min_heel_clearance_m);
    worst_knee = std::max(worst_knee, std::abs(r->summary.knee_angle_at_heel_contact_rad - kTwoPi));
  }
  // Measured: 120/120 and 120/120 (lowest heel 4.1 mm; every run locked at 2 pi).
  std::printf("steady, adaptive: heel clear %d/%d (lowest %.4f m), extended %d/%d (farthest %.4f rad from 2 pi)\n",
              clear, n, lowest_heel, ext, n, worst_knee);
  ASSERT_GT(n, 0);
  EXPECT_EQ(clear, n) << "heel clear in " << clear << " of " << n << " steady runs; lowest " << lowest_heel << " m";
  EXPECT_EQ(ext, n) << "extended in " << ext << " of " << n << " steady runs; farthest " << worst_knee << " rad";
}

// Condition 2: the heel clears the floor on the last step of a stop, every run. (The paper's knee also
// reaches 6.28 rad; here it stays 0.2-0.4 rad short in some runs, and the toe scuffs in mid-swing:
// the synthesized last step, see physics/README.md. Printed, not asserted.)
TEST_F(Section4, TerminationHeelClear) {
  int n = 0, clear = 0, ext = 0;
  double lowest = 1e9;
  for (const ConditionRun* r : Runs(result_->termination, ControllerKind::kAdaptive)) {
    ++n;
    clear += RunHeelClear(r->summary);
    ext += RunExtended(r->summary);
    lowest = std::min(lowest, r->summary.min_heel_clearance_m);
  }
  // Measured: 18/18 (lowest 1.8 mm), extended 11/18.
  std::printf("termination, adaptive: heel clear %d/%d (lowest %.4f m; paper 0.0732 (0.00445) m), extended %d/%d\n",
              clear, n, lowest, ext, n);
  ASSERT_GT(n, 0);
  EXPECT_EQ(clear, n) << "heel clear in " << clear << " of " << n << " termination runs; lowest " << lowest << " m";
}

// Why termination is not extended in every run (7 of 18 under Eq. (16)): the servo follows q3d, and
// in those runs q3d itself never reaches extension (the map's extrapolation to the synthesized
// stopping step of S2_t3, S4 and S6: max q3d 5.87-6.08 rad measured), while in the extended ones it
// passes 2 pi (6.33-6.60 rad; 6.24 once) and the knee extends (locked in 9 of the 11). The bound is the extension
// tolerance itself (0.15 rad), with 0.01 rad more for the not-extended side (the servo ends within 0.05 rad of q3d
// there, on either side).
TEST_F(Section4, TerminationNotExtendedOnlyWhereTheDesiredKneeIsNot) {
  int n = 0, ext = 0;
  for (const ProcessedTrial& t : lib_->trials) {
    if (t.trial.condition != Condition::kTermination) continue;
    SimulateRequest req;
    req.trial_id = t.trial.id;
    req.engine = Engine::kClosedForm;
    const SimulateResult res = RunSimulate(*lib_, req);
    ASSERT_FALSE(res.runs.empty()) << t.trial.id;
    const SwingRun& r = res.runs.back();  // the stopping step
    ASSERT_TRUE(r.ok()) << t.trial.id << ": " << r.message;
    double q3d_max = -1e9;
    for (double q : r.series.q3d_rad)
      if (std::isfinite(q)) q3d_max = std::max(q3d_max, q);
    const bool extended = RunExtended(r.summary);
    ++n, ext += extended;
    std::printf("%s: knee at heel contact %.3f rad, max q3d %.3f rad%s\n", t.trial.id.c_str(),
                r.summary.knee_angle_at_heel_contact_rad, q3d_max, extended ? "" : " (not extended)");
    if (extended) EXPECT_GE(q3d_max, 2 * M_PI - kExtendedTolerance_rad) << t.trial.id;
    else EXPECT_LT(q3d_max, 2 * M_PI - kExtendedTolerance_rad + 0.01) << t.trial.id << ": the servo, not the map";
  }
  ASSERT_EQ(n, 18);
  std::printf("termination extended in %d of %d\n", ext, n);
}

// Condition 3 with Eq. (16): the knee is not extended at heel contact, the foot strikes the floor
// before it, or the knee would need more torque than a powered knee has, in most runs (the paper:
// 4.73 rad, "resulted in a fall"; Eq. (16) "failed to generate feasible knee joint angles"). On the
// built-in library Eq. (16) asks for 2.4 rad of flexion at the first step: the target starts over a
// radian from the knee, and tracking it takes some 350 N m at toe-off.
TEST_F(Section4, InitiationEq16FailsInMostRuns) {
  int n = 0, fail = 0, not_ext = 0, strike = 0, infeasible = 0;
  double least_torque = 1e9;
  for (const ConditionRun* r : Runs(result_->initiation, ControllerKind::kAdaptive)) {
    if (r->status != RunStatus::kOk) continue;
    ++n;
    const bool e = RunExtended(r->summary), s = RunStrikes(r->summary), f = RunFeasible(r->summary);
    fail += !e || s || !f, not_ext += !e, strike += s, infeasible += !f;
    least_torque = std::min(least_torque, r->summary.peak_knee_torque_Nm);
  }
  // Measured: 18/18 (infeasible 18: at least 317 N m; strike 6; not extended 0). "Most": more than half.
  std::printf(
      "initiation, Eq. (16): fails in %d/%d runs (not extended %d, strike %d, infeasible %d; least peak torque %.0f N m)\n",
      fail, n, not_ext, strike, infeasible, least_torque);
  ASSERT_GT(n, 0);
  EXPECT_GT(2 * fail, n) << "Eq. (16) fails in " << fail << " of " << n << " initiation runs (not extended " << not_ext
                         << ", strike " << strike << ", infeasible " << infeasible << ")";
}

// Condition 3 with Eq. (14) and the initiation A (Fig. 18): extended with the heel clear and no
// strike in most runs (the paper: 6.01 rad, 0.0269 m).
TEST_F(Section4, InitiationEq14SucceedsInMostRuns) {
  int n = 0, ok = 0;
  double worst_torque = 0;
  for (const ConditionRun* r : Runs(result_->initiation, ControllerKind::kFixed)) {
    if (r->status != RunStatus::kOk) continue;
    ++n;
    ok += RunExtended(r->summary) && RunHeelClear(r->summary) && !RunStrikes(r->summary) && RunFeasible(r->summary);
    worst_torque = std::max(worst_torque, r->summary.peak_knee_torque_Nm);
  }
  // Measured: 18/18, largest peak torque 27 N m.
  std::printf(
      "initiation, Eq. (14): extended, heel clear, no strike, feasible in %d/%d runs (largest peak torque %.0f N m)\n",
      ok, n, worst_torque);
  ASSERT_GT(n, 0);
  EXPECT_GT(2 * ok, n) << "Eq. (14) succeeds in " << ok << " of " << n << " initiation runs";
}

// The gain study: a row per K_p and finding; at the default K_p the steady and both initiation
// findings hold, at the gentle gains' K_p (25) the initiation failure of Eq. (16) is hidden (the
// knee lags and locks anyway, with little torque).
TEST_F(Section4, GainStudyShowsWhereEachFindingHolds) {
  const ReproduceOptions defaults;
  ASSERT_EQ(result_->gain_study.size(), 4 * defaults.gain_study_kp.size());
  for (const GainStudyRow& g : result_->gain_study) {
    std::printf("K_p %6.0f K_d %5.1f %-12s %-9s %-32s %2d/%2d %s  RMS %.4f  torque max %.1f N m\n", g.kp_Nm_per_rad,
                g.kd_Nms_per_rad, g.condition.c_str(), ToString(g.controller), g.finding.c_str(), g.n_finding, g.n,
                g.holds ? "holds" : "-", g.tracking_rms_mean_rad, g.peak_torque_max_Nm);
    EXPECT_GT(g.n, 0);
  }
  // Measured (README table): steady 120/120 at K_p 10-300, 115/120 at 400 (over 200 N m), 0 at 1000;
  // Eq. (16) fails 0, 0, 1, 5, 17, 18, 18, 18 of 18; Eq. (14) works 18/18 throughout.
  const GainStudyRow* s300 = Study(300, "steady", ControllerKind::kAdaptive);
  const GainStudyRow* a300 = Study(300, "initiation", ControllerKind::kAdaptive);
  const GainStudyRow* f300 = Study(300, "initiation", ControllerKind::kFixed);
  const GainStudyRow* a25 = Study(25, "initiation", ControllerKind::kAdaptive);
  ASSERT_TRUE(s300 && a300 && f300 && a25);
  EXPECT_TRUE(s300->holds) << s300->n_finding << "/" << s300->n;
  EXPECT_TRUE(a300->holds) << a300->n_finding << "/" << a300->n;
  EXPECT_TRUE(f300->holds) << f300->n_finding << "/" << f300->n;
  EXPECT_FALSE(a25->holds) << "with K_p 25 Eq. (16) already fails in " << a25->n_finding << "/" << a25->n;
  // The study's steady tracking error falls with K_p (critical damping throughout).
  const GainStudyRow* s10 = Study(10, "steady", ControllerKind::kAdaptive);
  const GainStudyRow* s1000 = Study(1000, "steady", ControllerKind::kAdaptive);
  ASSERT_TRUE(s10 && s1000);
  EXPECT_GT(s10->tracking_rms_mean_rad, 5 * s1000->tracking_rms_mean_rad);
}

TEST_F(Section4, OutputsCarryUnitsTrackingAndTheStudy) {
  const auto files = ReproduceFigureCsvs(*result_);
  ASSERT_TRUE(files.count("fig14.csv") && files.count("fig15.csv") && files.count("gain_study.csv") &&
              files.count("fig10.csv"));
  EXPECT_EQ(files.at("fig14.csv").rfind("cadence_spm,controller,n,mean_m,sd_m\n", 0), 0u);
  EXPECT_EQ(files.at("fig15.csv").rfind("cadence_spm,controller,n,mean_rad,sd_rad\n", 0), 0u);
  EXPECT_EQ(files.at("gain_study.csv").rfind("kp_Nm_per_rad,kd_Nms_per_rad,condition,", 0), 0u);
  const std::string& f10 = files.at("fig10.csv");
  const std::string head = f10.substr(0, f10.find('\n'));
  EXPECT_NE(head.find(",trial,swing,controller"), std::string::npos) << head;
  EXPECT_NE(f10.find(",adaptive\n"), std::string::npos);
  const nlohmann::json j = ReproduceJson(*result_);
  EXPECT_EQ(j["gains"]["preset"], "tracking");
  EXPECT_EQ(j["gain_study"]["rows"].size(), result_->gain_study.size());
  const auto& run = j["conditions"]["steady"]["runs"][0]["summary"];
  EXPECT_TRUE(run.contains("rms_error_vs_desired_rad"));
  EXPECT_TRUE(run["rms_error_vs_desired_after_start_rad"].is_number());
  const std::string text = ReproduceTables(*result_);
  EXPECT_NE(text.find("Gain study"), std::string::npos);
  EXPECT_NE(text.find("Tracking error"), std::string::npos);
}

// The preset through the one parameter table: the gains follow it, a gain given on its own wins,
// in either order.
TEST(GainPreset, ParameterTableAppliesPresetAndOverrides) {
  const auto t = MakeSimulateParams(SimulateContext{});
  SimulateRequest a;
  t.Parse(nlohmann::json::parse(R"({"gains": {"preset": "gentle"}})"), a);
  EXPECT_DOUBLE_EQ(a.settings.gains.kp_Nm_per_rad, 25.0);
  EXPECT_DOUBLE_EQ(a.settings.gains.kd_Nms_per_rad, 4.5);
  SimulateRequest b;
  t.Parse(nlohmann::json::parse(R"({"gains": {"preset": "gentle", "kp": 80}})"), b);
  EXPECT_DOUBLE_EQ(b.settings.gains.kp_Nm_per_rad, 80.0);
  EXPECT_DOUBLE_EQ(b.settings.gains.kd_Nms_per_rad, 4.5);
  SimulateRequest c;
  t.Parse(nlohmann::json::parse(R"({"gains": {"kp": 80, "preset": "gentle"}})"), c);
  EXPECT_DOUBLE_EQ(c.settings.gains.kp_Nm_per_rad, 80.0);
  EXPECT_DOUBLE_EQ(c.settings.gains.kd_Nms_per_rad, 4.5);
  SimulateRequest d;
  t.Parse(nlohmann::json::object(), d);
  EXPECT_DOUBLE_EQ(d.settings.gains.kp_Nm_per_rad, 300.0);
  SimulateRequest e;
  try {
    t.Parse(nlohmann::json::parse(R"({"gains": {"preset": "stiff"}})"), e);
    ADD_FAILURE() << "no error for an unknown preset";
  } catch (const InputError& err) {
    EXPECT_EQ(err.field(), "gains.preset");
  }
}

}  // namespace
}  // namespace kneesim
