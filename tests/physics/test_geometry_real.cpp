// The model's geometry against real walking (../shared/gait): driving it with the recorded knee
// (replay) reproduces the recorded heel height over the swing.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <set>

#include "core/gait/library.h"
#include "core/gait/markers.h"
#include "core/gait/pipeline.h"
#include "core/method/analysis.h"
#include "physics/closed_loop.h"
#include "physics/simulate.h"
#include "tests/core/gait_data.h"

namespace kneesim {
namespace {

// RMS over every swing of the trial of the model's heel marker height minus the recorded one.
double ReplayHeelRms(const ProcessedTrial& t, StanceModel stance, int* swings) {
  PrepareOptions opt;
  opt.stance = stance;
  opt.inertial_motion = false;
  ControllerSpec replay;
  replay.kind = ControllerKind::kReplay;
  double se = 0;
  int n = 0;
  *swings = 0;
  for (int i = 0; i < static_cast<int>(t.swings.size()); ++i) {
    const SwingRun r = RunSwing(PrepareSwing(t, i, opt), replay, SimulationSettings{});
    EXPECT_TRUE(r.ok()) << t.trial.id << " swing " << i << ": " << r.message;
    ++*swings;
    for (size_t k = 0; k < r.series.size(); ++k) {
      const double d = r.series.heel_marker_y_m[k] - r.series.recorded_heel_y_m[k];
      if (std::isfinite(d)) se += d * d, ++n;
    }
  }
  return n ? std::sqrt(se / n) : kNaN;
}

TEST(GeometryReal, ReplayReproducesRecordedHeelHeight) {
  KNEESIM_REQUIRE_GAIT_DATA();
  const auto files = testing::GaitTrials(".trc");
  ASSERT_FALSE(files.empty());
  double worst = 0, naive_mean = 0, model_mean = 0;
  int trials = 0;
  for (const auto& f : files) {
    const ProcessedTrial t = ProcessFile(f);
    if (t.swings.empty()) continue;
    int swings = 0;
    const double rms = ReplayHeelRms(t, StanceModel::kRollover, &swings);
    const double naive = ReplayHeelRms(t, StanceModel::kAnkle, &swings);
    std::printf("%-16s %d swing(s): heel RMS %.1f mm (naive chain %.1f mm)\n", t.trial.id.c_str(), swings, 1e3 * rms,
                1e3 * naive);
    EXPECT_LT(rms, 0.015) << t.trial.id;
    worst = std::max(worst, rms);
    model_mean += rms, naive_mean += naive, ++trials;
  }
  ASSERT_GT(trials, 0);
  std::printf("worst trial %.1f mm; mean %.1f mm (naive chain %.1f mm)\n", 1e3 * worst, 1e3 * model_mean / trials,
              1e3 * naive_mean / trials);
  EXPECT_LT(model_mean, naive_mean);
}

// One replayed swing's model heel marker against the recorded one, with what the heel marker's
// height depends on for a different fraction f of the heel behind the shank axis.
struct ReplayedSwing {
  std::string subject;
  double foot_length_m = kNaN, behind_fraction = kNaN;  // the run's foot: heel_behind_axis_m / length_m
  std::vector<double> model_y_m, recorded_y_m, cos_phi3;
};

std::vector<ReplayedSwing> ReplayAll() {
  std::vector<ReplayedSwing> out;
  ControllerSpec replay;
  replay.kind = ControllerKind::kReplay;
  for (const auto& f : testing::GaitTrials(".trc")) {
    const ProcessedTrial t = ProcessFile(f);
    for (int i = 0; i < static_cast<int>(t.swings.size()); ++i) {
      PrepareOptions opt;
      opt.inertial_motion = false;
      const SwingInputs in = PrepareSwing(t, i, opt);
      const SwingRun r = RunSwing(in, replay, SimulationSettings{});
      EXPECT_TRUE(r.ok()) << t.trial.id << " swing " << i << ": " << r.message;
      ReplayedSwing s;
      s.subject = t.trial.subject;
      s.foot_length_m = in.prosthesis.foot.length_m;
      s.behind_fraction = in.prosthesis.foot.heel_behind_axis_m / s.foot_length_m;
      for (size_t k = 0; k < r.series.size(); ++k) {
        if (!std::isfinite(r.series.recorded_heel_y_m[k])) continue;
        s.model_y_m.push_back(r.series.heel_marker_y_m[k]);
        s.recorded_y_m.push_back(r.series.recorded_heel_y_m[k]);
        s.cos_phi3.push_back(std::cos(r.series.q1_rad[k] + r.series.q2_rad[k] + r.series.q3_rad[k]));
      }
      out.push_back(std::move(s));
    }
  }
  return out;
}

// Model heel marker height minus the recorded one at sample k with the heel f foot lengths behind
// the shank axis: the marker moves with the heel along link 3's forward axis, whose vertical
// component is cos(phi3) (Link3Point; the foot's dorsiflexion is 0 by default).
double HeelError(const ReplayedSwing& s, size_t k, double f) {
  return s.model_y_m[k] - (f - s.behind_fraction) * s.foot_length_m * s.cos_phi3[k] - s.recorded_y_m[k];
}

// Least-squares f over the swings of every subject but `leave` (the criterion: the pooled squared
// heel error of replay, which is linear in f).
double FitBehindFraction(const std::vector<ReplayedSwing>& all, const std::string& leave) {
  double num = 0, den = 0;
  for (const auto& s : all) {
    if (s.subject == leave) continue;
    for (size_t k = 0; k < s.model_y_m.size(); ++k) {
      const double g = s.foot_length_m * s.cos_phi3[k];
      // HeelError(f) = HeelError(f0) - (f - f0) g with f0 the run's fraction: zero gradient at
      // f = sum((HeelError(f0) + f0 g) g) / sum(g g).
      num += (HeelError(s, k, s.behind_fraction) + s.behind_fraction * g) * g;
      den += g * g;
    }
  }
  return num / den;
}

// Per subject (both trials pooled) RMS of the heel error, with f given per subject.
std::map<std::string, double> PerSubjectRms(const std::vector<ReplayedSwing>& all,
                                            const std::function<double(const std::string&)>& f) {
  std::map<std::string, std::pair<double, int>> acc;
  for (const auto& s : all)
    for (size_t k = 0; k < s.model_y_m.size(); ++k) {
      const double e = HeelError(s, k, f(s.subject));
      acc[s.subject].first += e * e, ++acc[s.subject].second;
    }
  std::map<std::string, double> out;
  for (const auto& [id, a] : acc) out[id] = std::sqrt(a.first / a.second);
  return out;
}

// Per subject, the replayed heel against the recorded heel with the default geometry: l3 the
// swinging leg's own knee-to-sole, the heel marker at its own flat-foot height above the sole,
// the rocker fitted per swing, the heel 0.23 foot lengths behind the shank axis.
TEST(GeometryReal, ReplayHeelRmsPerSubject) {
  KNEESIM_REQUIRE_GAIT_DATA();
  const std::vector<ReplayedSwing> all = ReplayAll();
  ASSERT_GT(all.size(), 20u);
  const auto rms = PerSubjectRms(all, [&](const std::string&) { return all.front().behind_fraction; });
  ASSERT_EQ(rms.size(), 9u);
  double worst = 0;
  for (const auto& [id, r] : rms) {
    std::printf("%s heel RMS %.1f mm\n", id.c_str(), 1e3 * r);
    worst = std::max(worst, r);
  }
  std::printf("worst subject %.1f mm\n", 1e3 * worst);
  // Measured: 6.1-13.1 mm per subject, worst 13.1 mm (2014022; it was 14.4 mm, 2015026, with the
  // intact side's length and the marker's lowest height over the trial). Bound: the worst plus
  // 1 mm, room for filter or integrator round-off, not for a change of rule.
  for (const auto& [id, r] : rms) EXPECT_LT(r, 0.0141) << id;
}

// The one population constant left in the replayed heel, the heel end 23 % of the foot length
// behind the shank axis (de Leva's foot length for the stature), refitted leave-one-subject-out
// with the replay criterion: it moves little and the held-out subject does as well as in-sample.
TEST(GeometryReal, HeelBehindAxisLeaveOneSubjectOut) {
  KNEESIM_REQUIRE_GAIT_DATA();
  const std::vector<ReplayedSwing> all = ReplayAll();
  std::set<std::string> subjects;
  for (const auto& s : all) subjects.insert(s.subject);
  ASSERT_EQ(subjects.size(), 9u);
  const double f_all = FitBehindFraction(all, "");
  std::map<std::string, double> f_loso;
  for (const auto& id : subjects) f_loso[id] = FitBehindFraction(all, id);
  const auto in_sample = PerSubjectRms(all, [&](const std::string&) { return f_all; });
  const auto loso = PerSubjectRms(all, [&](const std::string& id) { return f_loso.at(id); });
  const auto code = PerSubjectRms(all, [&](const std::string&) { return all.front().behind_fraction; });
  std::printf("heel behind the axis: %.3f of the foot length (code), %.4f fitted on the nine\n",
              all.front().behind_fraction, f_all);
  for (const auto& id : subjects)
    std::printf("%s f without it %.4f; heel RMS %.1f mm code, %.1f in-sample fit, %.1f LOSO\n", id.c_str(),
                f_loso.at(id), 1e3 * code.at(id), 1e3 * in_sample.at(id), 1e3 * loso.at(id));
  // Measured: f fitted on the nine 0.205, 0.201-0.208 leaving one out; the held-out RMS at most
  // 0.2 mm above the in-sample one. Tolerances: f within 0.01, the RMS within 0.5 mm.
  for (const auto& id : subjects) {
    EXPECT_NEAR(f_loso.at(id), f_all, 0.01) << id;
    EXPECT_LT(loso.at(id), in_sample.at(id) + 0.0005) << id;
  }
  // The code's 0.23 is not the nine's optimum (it is not fitted on them): within 0.04 of it.
  EXPECT_NEAR(all.front().behind_fraction, f_all, 0.04);
}

// People the geometry was not built on: the walking files of other labs in the C3D samples
// (../shared/c3d-samples: Plug-in Gait, Helen Hayes, Vicon's ADemo1 with the mapping a user would
// give), each leg in turn as the prosthetic side. Before the model took the swinging leg's own
// length and flat-foot heel height, the other leg's length put these labs' marker asymmetry (up
// to 5.7 cm on PlugInC3D) into the model: 7.5-60.1 mm RMS, against 6.0-14.9 mm now.
TEST(GeometryReal, ReplayHeelOnOtherLabsRecordings) {
  namespace fs = std::filesystem;
  const fs::path dir = KNEESIM_C3D_SAMPLES_DIR;
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " not found; skipping";
  MarkerMap ademo = ParseMarkerMap(
      "right_hip=R.Hip,left_hip=L.Hip,right_knee=R.Knee,left_knee=L.Knee,right_ankle=R.Ankle,left_ankle=L.Ankle,"
      "right_heel=R.Heel,left_heel=L.Heel,right_toe=R.Toe,left_toe=L.Toe");
  ademo.name = "ademo1";
  const std::vector<std::pair<fs::path, MarkerMap>> files = {
      {dir / "c3d.org" / "sample09" / "PlugInC3D.c3d", {}},
      {dir / "c3d.org" / "sample10" / "type-2a.c3d", {}},
      {dir / "others" / "ADemo1_rewrite_c3d_pc_float.c3d", ademo}};
  ControllerSpec replay;
  replay.kind = ControllerKind::kReplay;
  double worst = 0;
  int legs = 0;
  for (const auto& [path, map] : files) {
    if (!fs::exists(path)) continue;
    for (Side side : {Side::kRight, Side::kLeft}) {
      PipelineOptions po;
      po.marker_map = map;
      po.prosthetic_side = side;
      const ProcessedTrial t = ProcessFile(path.string(), po);
      double se = 0;
      int n = 0;
      for (int i = 0; i < static_cast<int>(t.swings.size()); ++i) {
        PrepareOptions opt;
        opt.inertial_motion = false;
        const SwingInputs in = PrepareSwing(t, i, opt);
        EXPECT_EQ(in.prosthesis.length_source, "prosthetic side") << t.trial.id;
        const SwingRun r = RunSwing(in, replay, SimulationSettings{});
        ASSERT_TRUE(r.ok()) << t.trial.id << " swing " << i << ": " << r.message;
        for (size_t k = 0; k < r.series.size(); ++k) {
          const double d = r.series.heel_marker_y_m[k] - r.series.recorded_heel_y_m[k];
          if (std::isfinite(d)) se += d * d, ++n;
        }
      }
      ASSERT_GT(n, 0) << t.trial.id << " " << ToString(side);
      const double rms = std::sqrt(se / n);
      std::printf("%-28s %-5s %zu swing(s): heel RMS %.1f mm\n", t.trial.id.c_str(), ToString(side), t.swings.size(),
                  1e3 * rms);
      worst = std::max(worst, rms), ++legs;
    }
  }
  ASSERT_EQ(legs, 6);
  // Measured worst 14.9 mm (PlugInC3D left); bound the worst plus 1 mm as above.
  EXPECT_LT(worst, 0.0159);
}

// The adaptive map with its defaults on a lab's own recordings: fitted on the loaded trials (here
// every cadence class from 85 steps/min, as the paper's four are not all in the data), it keeps the
// closed-loop knee near the recorded one and extends it by heel contact on every steady swing.
TEST(GeometryReal, AdaptiveMapWithDefaultsTracksTheRecordedKnee) {
  KNEESIM_REQUIRE_GAIT_DATA();
  const TrialLibrary lib = LoadTrials({testing::GaitDir()}, PipelineOptions{});
  const std::vector<double> train = DefaultTrainCadences(lib);
  ASSERT_FALSE(train.empty());
  EXPECT_NE(train, kPaperTrainCadencesSpm);  // the real data are at self-selected speeds
  int runs = 0;
  double worst = 0, sum = 0;
  for (const ProcessedTrial& t : lib.trials) {
    if (t.trial.condition != Condition::kSteady || t.swings.empty() || t.trial.id.find("_C") == std::string::npos)
      continue;
    SimulateRequest req;
    req.trial_id = t.trial.id;
    const SimulateResult res = RunSimulate(lib, req);
    for (const SwingRun& r : res.runs) {
      ASSERT_TRUE(r.ok()) << t.trial.id << ": " << r.message;
      EXPECT_NEAR(r.summary.knee_angle_at_heel_contact_rad, kTwoPi, 0.05) << t.trial.id << " swing " << r.swing_index;
      EXPECT_LT(r.summary.rms_error_vs_reference_rad, 0.25) << t.trial.id << " swing " << r.swing_index;
      worst = std::max(worst, r.summary.rms_error_vs_reference_rad);
      sum += r.summary.rms_error_vs_reference_rad, ++runs;
    }
  }
  ASSERT_GT(runs, 20);
  std::printf("adaptive on %d real swings: RMS vs the recorded knee %.3f rad mean, %.3f worst\n", runs, sum / runs,
              worst);
  EXPECT_LT(sum / runs, 0.12);
}

TEST(GeometryReal, ProsthesisLengthFollowsTheRecordedLeg) {
  KNEESIM_REQUIRE_GAIT_DATA();
  const auto files = testing::GaitTrials(".trc");
  ASSERT_FALSE(files.empty());
  const ProcessedTrial t = ProcessFile(files.front());
  ASSERT_FALSE(t.swings.empty());
  const SwingInputs in = PrepareSwing(t, 0);
  EXPECT_EQ(in.prosthesis.length_source, "prosthetic side");
  EXPECT_EQ(in.prosthesis.link3.length_m, in.prosthetic_knee_to_sole_m);
  EXPECT_GT(in.prosthesis.link3.length_m, t.lengths.l3_m);  // knee-ankle plus the ankle's height
  EXPECT_LT(in.prosthesis.link3.length_m, t.lengths.l3_m + 0.12);
  EXPECT_NEAR(in.intact_knee_to_sole_m, in.prosthetic_knee_to_sole_m, 0.02);  // one lab, one protocol
  EXPECT_LE(in.prosthesis.link3.com_from_knee_m, in.prosthesis.link3.length_m);
  // A set length wins.
  PrepareOptions o;
  o.prosthesis.length_m = 0.45;
  EXPECT_EQ(PrepareSwing(t, 0, o).prosthesis.link3.length_m, 0.45);
}

}  // namespace
}  // namespace kneesim
