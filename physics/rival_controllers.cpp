#include "physics/rival_controllers.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/method/analysis.h"
#include "core/method/knee_map.h"
#include "physics/simulation_settings.h"
#include "physics/swing_model.h"

namespace kneesim {
namespace {

double Wrap(double a) {  // to (-pi, pi]
  a = std::fmod(a + kPi, kTwoPi);
  if (a <= 0) a += kTwoPi;
  return a - kPi;
}

void Unusable(const std::string& why) {
  throw InputError("controller", "the rival controllers cannot be fitted: " + why, "unusable");
}

// One steady swing's samples at its frames inside the swing.
struct Sample {
  double q3, q3_dot, tau_needed;  // recorded knee, the torque it needs in the model
  Theta12 theta12;
  double thigh, thigh_dot;  // q1 + q2 and its rate
};

}  // namespace

ImpedanceParams ImpedanceParams::Over(const ImpedanceParams& s) const {
  auto pick = [](double set, double base) { return std::isnan(set) ? base : set; };
  ImpedanceParams p;
  p.k_flex_Nm_per_rad = pick(s.k_flex_Nm_per_rad, k_flex_Nm_per_rad);
  p.b_flex_Nms_per_rad = pick(s.b_flex_Nms_per_rad, b_flex_Nms_per_rad);
  p.theta_flex_rad = pick(s.theta_flex_rad, theta_flex_rad);
  p.k_ext_Nm_per_rad = pick(s.k_ext_Nm_per_rad, k_ext_Nm_per_rad);
  p.b_ext_Nms_per_rad = pick(s.b_ext_Nms_per_rad, b_ext_Nms_per_rad);
  p.theta_ext_rad = pick(s.theta_ext_rad, theta_ext_rad);
  p.switch_flexion_rad = pick(s.switch_flexion_rad, switch_flexion_rad);
  return p;
}

void ImpedanceParams::Validate() const {
  const Range& k = kImpedanceStiffnessRange_Nm_per_rad;
  const Range& b = kImpedanceDampingRange_Nms_per_rad;
  const Range& a = kImpedanceAngleRange_rad;
  CheckRange("impedance.k_flex", k_flex_Nm_per_rad, k.min, k.max, "N m/rad");
  CheckRange("impedance.b_flex", b_flex_Nms_per_rad, b.min, b.max, "N m s/rad");
  CheckRange("impedance.theta_flex", theta_flex_rad, a.min, a.max, "rad");
  CheckRange("impedance.k_ext", k_ext_Nm_per_rad, k.min, k.max, "N m/rad");
  CheckRange("impedance.b_ext", b_ext_Nms_per_rad, b.min, b.max, "N m s/rad");
  CheckRange("impedance.theta_ext", theta_ext_rad, a.min, a.max, "rad");
  CheckRange("impedance.switch_flexion", switch_flexion_rad, kImpedanceSwitchRange_rad.min,
             kImpedanceSwitchRange_rad.max, "rad");
}

double PhaseMap::Phase(double th, double thd) const { return std::atan2(-z_s * thd, th - gamma_rad); }

void PhaseMap::Knee(double phi, double& q, double& dq) const {
  const double w = kTwoPi / kPhaseBins;
  const double u = (Wrap(phi) + kPi) / w - 0.5;
  const double f = std::floor(u);
  const double s = u - f;
  const int i0 = ((static_cast<int>(f) % kPhaseBins) + kPhaseBins) % kPhaseBins, i1 = (i0 + 1) % kPhaseBins;
  q = (1 - s) * q3_rad[i0] + s * q3_rad[i1];
  dq = (q3_rad[i1] - q3_rad[i0]) / w;
}

RivalFits FitRivalControllers(const TrialLibrary& lib, const std::vector<double>& train, const PrepareOptions& opt) {
  std::vector<const ProcessedTrial*> trials;
  for (const ProcessedTrial& t : lib.trials) trials.push_back(&t);
  return FitRivalControllers(trials, lib.source, train, opt);
}

RivalFits FitRivalControllers(const std::vector<const ProcessedTrial*>& trials, const std::string& source,
                              const std::vector<double>& train, const PrepareOptions& opt) {
  RivalFits out;
  PrepareOptions po = opt;
  po.inertial_motion = false;
  const double kf = KneeGains{}.kf_Nms_per_rad;
  std::vector<Sample> samples;
  std::vector<std::vector<Sample>> by_swing;
  double th_mid = 0, th_scale = 0;
  int n_trials = 0;
  for (const ProcessedTrial* tp : trials) {
    const ProcessedTrial& t = *tp;
    if (t.trial.condition != Condition::kSteady || t.swings.empty()) continue;
    const double cad = TrialCadence(t);
    if (!train.empty() && std::none_of(train.begin(), train.end(), [&](double c) { return std::abs(c - cad) < 2.5; }))
      continue;
    // The thigh's range and rate range over the whole trial (the phase portrait's normalisation).
    const JointStates& js = t.states;
    double lo = 1e300, hi = -1e300, dlo = 1e300, dhi = -1e300;
    for (int k = 0; k < js.NumFrames(); ++k) {
      const double th = js.q1[k] + js.q2[k], thd = js.q1_dot[k] + js.q2_dot[k];
      if (!std::isfinite(th) || !std::isfinite(thd)) continue;
      lo = std::min(lo, th), hi = std::max(hi, th), dlo = std::min(dlo, thd), dhi = std::max(dhi, thd);
    }
    if (hi > lo && dhi > dlo) th_mid += 0.5 * (lo + hi), th_scale += (hi - lo) / (dhi - dlo), ++n_trials;
    for (int i = 0; i < static_cast<int>(t.swings.size()); ++i) {
      std::optional<SwingInputs> in;
      try {
        in = PrepareSwing(t, i, po);
      } catch (const InputError&) {
        continue;
      }
      const ProsthesisParams& p = in->prosthesis.link3;
      std::vector<Sample> sw;
      for (size_t k = 1; k + 1 < in->out_t_s.size(); ++k) {  // the frames inside the swing
        const double tt = in->out_t_s[k];
        Sample s;
        double qdd;
        in->q3_ref.Eval(tt, s.q3, s.q3_dot, qdd);
        const double a0 = CalcModelKneeAcceleration(in->Model(tt), s.q3, s.q3_dot, in->chain.l1_m, in->chain.l2_m,
                                                    in->chain.rocker_radius_m, p, 0.0, kf);
        s.tau_needed = p.h33_kgm2() * (qdd - a0);
        s.theta12 = in->SensedTheta12(tt);
        s.thigh = s.theta12[0] + s.theta12[2];
        s.thigh_dot = s.theta12[1] + s.theta12[3];
        sw.push_back(s);
      }
      if (sw.size() < 5) continue;
      samples.insert(samples.end(), sw.begin(), sw.end());
      by_swing.push_back(std::move(sw));
    }
  }
  out.num_swings = static_cast<int>(by_swing.size());
  if (out.num_swings < 3 || n_trials < 1)
    Unusable(std::to_string(out.num_swings) + " steady swings; at least 3 are needed");
  std::string cads;
  for (double c : train) cads += (cads.empty() ? "" : ", ") + FormatNumber(c);
  out.source = std::to_string(out.num_swings) + " steady swings of " + source + " at " +
               (cads.empty() ? std::string("every cadence") : cads + " steps/min");

  // ---- impedance: least squares per state on the torque the recorded knee needs.
  {
    std::vector<const Sample*> fl, ex;
    double max_flex = 0;
    for (const Sample& s : samples) {
      (s.q3_dot < 0 ? fl : ex).push_back(&s);
      max_flex = std::max(max_flex, kTwoPi - s.q3);
    }
    if (fl.size() < 10 || ex.size() < 10) Unusable("too few samples of swing flexion or extension");
    Eigen::MatrixXd a(fl.size(), 3);
    Eigen::VectorXd y(fl.size());
    for (size_t i = 0; i < fl.size(); ++i) {
      a.row(i) << -fl[i]->q3, 1.0, -fl[i]->q3_dot;
      y[i] = fl[i]->tau_needed;
    }
    const Eigen::Vector3d x = a.colPivHouseholderQr().solve(y);
    out.impedance_rms_flex_Nm = std::sqrt((a * x - y).squaredNorm() / y.size());
    Eigen::MatrixXd b(ex.size(), 2);
    Eigen::VectorXd z(ex.size());
    for (size_t i = 0; i < ex.size(); ++i) {
      b.row(i) << -(ex[i]->q3 - kTwoPi), -ex[i]->q3_dot;
      z[i] = ex[i]->tau_needed;
    }
    const Eigen::Vector2d w = b.colPivHouseholderQr().solve(z);
    out.impedance_rms_ext_Nm = std::sqrt((b * w - z).squaredNorm() / z.size());
    ImpedanceParams& ip = out.impedance;
    // A negative stiffness or damping is no impedance a controller would set: held at 0.
    ip.k_flex_Nm_per_rad = std::max(0.0, x[0]);
    ip.theta_flex_rad = x[0] > 1e-6 ? std::clamp(x[1] / x[0], kImpedanceAngleRange_rad.min, kTwoPi) : kTwoPi;
    ip.b_flex_Nms_per_rad = std::max(0.0, x[2]);
    ip.k_ext_Nm_per_rad = std::max(0.0, w[0]);
    ip.theta_ext_rad = kTwoPi;
    ip.b_ext_Nms_per_rad = std::max(0.0, w[1]);
    ip.switch_flexion_rad = std::min(kImpedanceSwitchRange_rad.max, max_flex);
  }

  // ---- CLME: one linear map theta12 -> recorded [q3, q3_dot].
  {
    Eigen::Matrix<double, 5, Eigen::Dynamic> t12(5, samples.size());
    Eigen::Matrix<double, 2, Eigen::Dynamic> t3(2, samples.size());
    for (size_t i = 0; i < samples.size(); ++i) {
      t12.col(i) = samples[i].theta12;
      t3(0, i) = samples[i].q3, t3(1, i) = samples[i].q3_dot;
    }
    try {
      out.clme = CalcFixedMap(t12, t3);
    } catch (const InputError& e) {
      Unusable(std::string("complementary limb motion: ") + e.message());
    }
    out.clme_rms_rad = std::sqrt((out.clme.row(0) * t12 - t3.row(0)).squaredNorm() / samples.size());
  }

  // ---- phase variable: the normalisation, then the knee per phase bin.
  {
    PhaseMap& pm = out.phase;
    pm.gamma_rad = th_mid / n_trials;
    pm.z_s = th_scale / n_trials;
    std::array<double, kPhaseBins> sum{}, cnt{};
    for (const Sample& s : samples) {
      const double u = (Wrap(pm.Phase(s.thigh, s.thigh_dot)) + kPi) / (kTwoPi / kPhaseBins);
      const int i = std::clamp(static_cast<int>(u), 0, kPhaseBins - 1);
      sum[i] += s.q3, cnt[i] += 1;
    }
    std::vector<int> filled;
    for (int i = 0; i < kPhaseBins; ++i)
      if (cnt[i] > 0) filled.push_back(i), pm.q3_rad[i] = sum[i] / cnt[i];
    if (filled.size() < 4) Unusable("the thigh's phase covers fewer than 4 of the bins");
    for (size_t j = 0; j < filled.size(); ++j) {  // fill the gaps circularly, linear between filled bins
      const int a = filled[j], b = filled[(j + 1) % filled.size()];
      const int gap = ((b - a) % kPhaseBins + kPhaseBins) % kPhaseBins;
      for (int g = 1; g < gap; ++g)
        pm.q3_rad[(a + g) % kPhaseBins] = pm.q3_rad[a] + (pm.q3_rad[b] - pm.q3_rad[a]) * g / gap;
    }
    double ss = 0;
    for (const Sample& s : samples) {
      double q, dq;
      pm.Knee(pm.Phase(s.thigh, s.thigh_dot), q, dq);
      ss += (q - s.q3) * (q - s.q3);
    }
    out.phase_rms_rad = std::sqrt(ss / samples.size());
  }
  return out;
}

}  // namespace kneesim
