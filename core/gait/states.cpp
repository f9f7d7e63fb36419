#include "core/gait/states.h"

#include <algorithm>
#include <cmath>

#include "core/gait/filter.h"

namespace kneesim {
namespace {

double Angle(const Eigen::Vector2d& from, const Eigen::Vector2d& to) {
  return std::atan2(to.y() - from.y(), to.x() - from.x());
}

// Makes a wrapped series continuous, then shifts it by whole turns so that its median lies in
// (lo, lo + 2 pi].
void Unwrap(std::vector<double>& a, double lo) {
  for (size_t i = 1; i < a.size(); ++i) {
    double d = a[i] - a[i - 1];
    a[i] -= kTwoPi * std::round(d / kTwoPi);
  }
  if (a.empty()) return;
  std::vector<double> s = a;
  std::nth_element(s.begin(), s.begin() + s.size() / 2, s.end());
  const double med = s[s.size() / 2];
  const double shift = WrapAngle(med, lo) - med;
  for (double& x : a) x += shift;
}

// The points of the model's chain: stance ankle and hip, prosthetic hip, knee and ankle.
struct ChainPoints {
  const std::vector<Eigen::Vector2d>& ankle_s;
  const std::vector<Eigen::Vector2d>& hip_s;
  const std::vector<Eigen::Vector2d>& hip_p;
  const std::vector<Eigen::Vector2d>& knee_p;
  const std::vector<Eigen::Vector2d>& ankle_p;
};
ChainPoints ModelPoints(const SagittalTrial& t) {
  const Side ps = t.prosthetic_side, ss = Other(ps);
  return {t.P(RoleOf(ss, PointRole::kRightAnkle)), t.P(RoleOf(ss, PointRole::kRightHip)),
          t.P(RoleOf(ps, PointRole::kRightHip)), t.P(RoleOf(ps, PointRole::kRightKnee)),
          t.P(RoleOf(ps, PointRole::kRightAnkle))};
}

double MedianOf(std::vector<double> v) {
  if (v.empty()) return kNaN;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

double WrapAngle(double a, double lo) {
  double r = std::fmod(a - lo, kTwoPi);
  if (r <= 0) r += kTwoPi;
  return lo + r;
}

JointStates ComputeJointStates(const SagittalTrial& t) {
  const auto [ankle_s, hip_s, hip_p, knee_p, ankle_p] = ModelPoints(t);
  const int n = t.NumFrames();
  JointStates js;
  js.t_s = t.t_s;
  js.q1.resize(n);
  js.q2.resize(n);
  js.q3.resize(n);
  for (int i = 0; i < n; ++i) {
    const double phi1 = Angle(ankle_s[i], hip_s[i]);
    const double phi2 = Angle(hip_p[i], knee_p[i]);
    const double phi3 = Angle(knee_p[i], ankle_p[i]);
    js.q1[i] = WrapAngle(phi1, -0.5 * kPi);
    js.q2[i] = WrapAngle(phi2 - phi1, 0.0);
    js.q3[i] = WrapAngle(phi3 - phi2, kPi);
  }
  Unwrap(js.q1, -0.5 * kPi);
  Unwrap(js.q2, 0.0);
  Unwrap(js.q3, kPi);
  const double dt = 1.0 / t.rate_hz;
  js.q1_dot = Derivative(js.q1, dt);
  js.q2_dot = Derivative(js.q2, dt);
  js.q3_dot = Derivative(js.q3, dt);
  js.q1_ddot = Derivative(js.q1_dot, dt);
  js.q2_ddot = Derivative(js.q2_dot, dt);
  js.q3_ddot = Derivative(js.q3_dot, dt);
  return js;
}

std::vector<Swing> FindSwings(const SagittalTrial& t, const JointStates& js) {
  std::vector<Swing> out;
  const Side ps = t.prosthetic_side;
  const int n = t.NumFrames();
  if (n == 0) return out;
  const double t0 = t.t_s.front();
  for (size_t i = 0; i < t.events.size(); ++i) {
    const GaitEvent& to = t.events[i];
    if (to.side != ps || to.type != EventType::kToeOff) continue;
    for (size_t j = i + 1; j < t.events.size(); ++j) {
      const GaitEvent& e = t.events[j];
      if (e.side != ps) continue;
      if (e.type == EventType::kToeOff) break;  // two toe-offs in a row: no heel contact seen
      Swing s;
      s.toe_off_s = to.time_s;
      s.heel_contact_s = e.time_s;
      s.first_frame = std::clamp(static_cast<int>(std::ceil((to.time_s - t0) * t.rate_hz - 1e-9)), 0, n - 1);
      s.last_frame = std::clamp(static_cast<int>(std::floor((e.time_s - t0) * t.rate_hz + 1e-9)), 0, n - 1);
      bool ok = s.last_frame - s.first_frame >= 3;
      for (int f = s.first_frame; ok && f <= s.last_frame; ++f) ok = t.frame_ok.empty() || t.frame_ok[f];
      if (ok) {
        double peak = -1e9;
        for (int f = s.first_frame; f <= s.last_frame; ++f) peak = std::max(peak, kTwoPi - js.q3[f]);
        s.peak_knee_flexion_rad = peak;
        out.push_back(s);
      }
      break;
    }
  }
  return out;
}

SegmentLengths MeasureSegmentLengths(const SagittalTrial& t, const std::vector<Swing>& swings) {
  const auto [ankle_s, hip_s, hip_p, knee_p, ankle_p] = ModelPoints(t);
  std::vector<double> l1, l2, l3;
  auto add = [&](int f) {
    if (!t.frame_ok.empty() && !t.frame_ok[f]) return;
    l1.push_back((hip_s[f] - ankle_s[f]).norm());
    l2.push_back((knee_p[f] - hip_p[f]).norm());
    l3.push_back((ankle_p[f] - knee_p[f]).norm());
  };
  if (swings.empty()) {
    for (int f = 0; f < t.NumFrames(); ++f) add(f);
  } else {
    for (const auto& s : swings)
      for (int f = s.first_frame; f <= s.last_frame; ++f) add(f);
  }
  return {MedianOf(l1), MedianOf(l2), MedianOf(l3)};
}

double CadenceFromEvents(const std::vector<GaitEvent>& events) {
  for (EventType type : {EventType::kHeelContact, EventType::kToeOff}) {
    std::vector<GaitEvent> ev;
    for (const auto& e : events)
      if (e.type == type) ev.push_back(e);
    std::sort(ev.begin(), ev.end(), [](auto& a, auto& b) { return a.time_s < b.time_s; });
    // Steps: consecutive events of alternate feet; strides: the same foot twice (two steps).
    double steps = 0, time = 0;
    for (size_t i = 1; i < ev.size(); ++i) {
      const double dt = ev[i].time_s - ev[i - 1].time_s;
      if (ev[i].side != ev[i - 1].side) {
        steps += 1;
        time += dt;
      }
    }
    if (steps == 0) {
      for (size_t i = 0; i < ev.size(); ++i)
        for (size_t j = i + 1; j < ev.size(); ++j)
          if (ev[j].side == ev[i].side) {
            steps += 2;
            time += ev[j].time_s - ev[i].time_s;
            break;
          }
    }
    if (steps > 0 && time > 0) return 60.0 * steps / time;
  }
  return kNaN;
}

}  // namespace kneesim
