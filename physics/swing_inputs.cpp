#include "physics/swing_inputs.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>

#include "core/error.h"
#include "core/gait/states.h"

namespace kneesim {
namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + m, v.end());
  double med = v[m];
  if (v.size() % 2 == 0) med = 0.5 * (med + *std::max_element(v.begin(), v.begin() + m));
  return med;
}

Eigen::Vector2d Dir(double a) { return {std::cos(a), std::sin(a)}; }

// Central differences (one-sided at the ends), as the pipeline differentiates its angles.
std::vector<double> Differentiate(const std::vector<double>& v, double dt) {
  const int n = static_cast<int>(v.size());
  std::vector<double> d(n, kNaN);
  if (n < 2) return d;
  for (int k = 0; k < n; ++k) {
    const int a = std::max(0, k - 1), b = std::min(n - 1, k + 1);
    d[k] = (v[b] - v[a]) / ((b - a) * dt);
  }
  return d;
}

// Model q1 that puts the rocker's hip at forward position hip_x: solves
// hip_x = x0 - R (q - pi/2) + l1 cos q, strictly decreasing in q on (0, pi). q_guess: warm start.
double SolveQ1(double hip_x, const StanceChain& c, double q_guess) {
  const double R = c.rocker_radius_m, l1 = c.l1_m;
  auto f = [&](double q) { return c.pivot_x0_m - R * (q - kPi / 2) + l1 * std::cos(q) - hip_x; };
  double lo = 1e-3, hi = kPi - 1e-3;
  if (f(lo) <= 0) return lo;  // hip too far ahead or behind for this chain: clamp
  if (f(hi) >= 0) return hi;
  double q = std::clamp(q_guess, lo, hi);
  for (int it = 0; it < 60; ++it) {
    const double fq = f(q);
    if (fq > 0) lo = q;
    else hi = q;
    const double fp = -R - l1 * std::sin(q);
    double qn = q - fq / fp;
    if (!(qn > lo && qn < hi)) qn = 0.5 * (lo + hi);  // safeguarded Newton
    if (std::abs(qn - q) < 1e-14) return qn;
    q = qn;
  }
  return q;
}

const char* kStanceNames[] = {"rollover", "fixed-pivot", "ankle"};

}  // namespace

// ---- Prosthesis --------------------------------------------------------------------------------

void FootGeometry::Validate() const {
  CheckRange("foot_length_m", length_m, kFootLengthRange_m, "m");
  CheckRange("foot_height_m", height_m, kFootHeightRange_m, "m");
  CheckRange("foot_width_m", width_m, kFootWidthRange_m, "m");
  if (!(std::isfinite(heel_behind_axis_m) && heel_behind_axis_m >= 0 && heel_behind_axis_m <= length_m))
    throw InputError("heel_behind_axis_m",
                     FormatNumber(heel_behind_axis_m) +
                         " m is out of range; allowed [0, foot_length_m = " + FormatNumber(length_m) + "] m");
  CheckRange("foot_dorsiflexion_rad", dorsiflexion_rad, kFootDorsiflexionRange_rad, "rad");
  CheckRange("foot_ball_fraction", ball_fraction, kFootBallFractionRange, "");
  CheckRange("foot_toe_spring_m", toe_spring_m, 0.0, 0.5 * height_m, "m (half the foot height)");
}

std::array<Eigen::Vector2d, kFootVertices> FootOutline(double l3, const FootGeometry& f) {
  const double heel_y = -f.heel_behind_axis_m, toe_y = f.length_m - f.heel_behind_axis_m;
  const double ball_y = heel_y + f.ball_fraction * f.length_m;
  const double toe_top = f.toe_spring_m + 0.35 * f.height_m;  // the toe box, about a third of the ankle height
  std::array<Eigen::Vector2d, kFootVertices> v;
  v[kFootHeel] = FootToLink3(l3, f, l3, heel_y);
  v[kFootBall] = FootToLink3(l3, f, l3, ball_y);
  v[kFootToe] = FootToLink3(l3, f, l3 - f.toe_spring_m, toe_y);
  v[kFootToeTop] = FootToLink3(l3, f, l3 - toe_top, toe_y);
  v[kFootAnkleTop] = FootToLink3(l3, f, l3 - f.height_m, 0.0);
  v[kFootHeelTop] = FootToLink3(l3, f, l3 - f.height_m, heel_y);
  return v;
}

Eigen::Vector2d FootToLink3(double l3, const FootGeometry& f, double x, double y) {
  // Turn toe-up by the dorsiflexion about the sole point under the axis, (l3, 0).
  const double c = std::cos(f.dorsiflexion_rad), s = std::sin(f.dorsiflexion_rad);
  const double dx = x - l3, dy = y;
  return {l3 + c * dx - s * dy, s * dx + c * dy};
}

const char* ToString(MassRule r) { return r == MassRule::kSameShape ? "same_shape" : "same_inertia"; }

MassRule ParseMassRule(const std::string& s) {
  if (s == "same_shape") return MassRule::kSameShape;
  if (s == "same_inertia") return MassRule::kSameInertia;
  throw InputError("mass_rule", "'" + s + "' is not a mass rule (same_shape, same_inertia)", "out_of_range");
}

ProsthesisParams WithAddedMasses(const ProsthesisParams& p, const std::vector<AddedMass>& masses) {
  if (masses.empty()) return p;
  double m = p.mass_kg, first_moment = p.mass_kg * p.com_from_knee_m;
  for (const AddedMass& a : masses) m += a.mass_kg, first_moment += a.mass_kg * a.from_knee_m;
  ProsthesisParams out = p;
  out.mass_kg = m;
  out.com_from_knee_m = first_moment / m;
  // Parallel-axis theorem about the new centre of mass.
  const double d0 = p.com_from_knee_m - out.com_from_knee_m;
  out.inertia_kgm2 = p.inertia_kgm2 + p.mass_kg * d0 * d0;
  for (const AddedMass& a : masses) {
    const double d = a.from_knee_m - out.com_from_knee_m;
    out.inertia_kgm2 += a.mass_kg * d * d;
  }
  return out;
}

ProsthesisParams ResolveLink3(const ProsthesisSettings& s, double length_m) {
  ProsthesisParams p;
  p.length_m = length_m;
  const double scale = length_m / kTableILength_m;
  p.mass_kg = std::isnan(s.mass_kg) ? kTableIMass_kg : s.mass_kg;
  p.com_from_knee_m = std::isnan(s.com_from_knee_m) ? kTableIComFromKnee_m * scale : s.com_from_knee_m;
  const double shape = s.mass_rule == MassRule::kSameShape ? p.mass_kg / kTableIMass_kg : 1.0;
  p.inertia_kgm2 = std::isnan(s.inertia_kgm2) ? kTableIInertia_kgm2 * scale * scale * shape : s.inertia_kgm2;
  return WithAddedMasses(p, s.added_masses);
}

void ResolvedProsthesis::Validate() const {
  for (size_t i = 0; i < added_masses.size(); ++i) {
    const std::string f = "added_masses[" + std::to_string(i) + "]";
    CheckRange((f + ".mass_kg").c_str(), added_masses[i].mass_kg, kAddedMassRange_kg, "kg");
    CheckRange((f + ".from_knee_m").c_str(), added_masses[i].from_knee_m, 0.0, base.length_m,
               "m (on the shank: at most its length)");
  }
  base.Validate();
  link3.Validate();
  foot.Validate();
  if (foot.height_m >= link3.length_m)
    throw InputError("foot_height_m", FormatNumber(foot.height_m) +
                                          " m does not fit under the shank: it must be below the "
                                          "prosthesis length (knee axis to sole) " +
                                          FormatNumber(link3.length_m) + " m");
}

ResolvedProsthesis ResolveProsthesis(const ProsthesisSettings& s, const SubjectBody& body,
                                     double prosthetic_knee_to_sole_m, double intact_knee_to_sole_m) {
  ResolvedProsthesis r;
  const double h = body.height_m;
  if (!std::isnan(s.length_m)) {
    r.link3.length_m = s.length_m;
    r.length_source = "set";
  } else if (std::isfinite(prosthetic_knee_to_sole_m)) {
    r.link3.length_m = prosthetic_knee_to_sole_m;
    r.length_source = "prosthetic side";
  } else if (std::isfinite(intact_knee_to_sole_m)) {
    r.link3.length_m = intact_knee_to_sole_m;
    r.length_source = "intact side";
  } else {
    r.link3.length_m = kTableILength_m * h / kTableIHeight_m;
    r.length_source = "stature";
  }
  ProsthesisSettings bare = s;
  bare.added_masses.clear();
  r.base = ResolveLink3(bare, r.link3.length_m);
  r.added_masses = s.added_masses;
  r.link3 = WithAddedMasses(r.base, s.added_masses);
  const BodySegments& b = body.segments;
  r.foot.length_m = std::isnan(s.foot_length_m) ? b.foot.length_m : s.foot_length_m;
  r.foot.height_m = std::isnan(s.foot_height_m) ? b.ankle_height_m : s.foot_height_m;
  r.foot.width_m = std::isnan(s.foot_width_m) ? b.foot_width_m : s.foot_width_m;
  r.foot.heel_behind_axis_m = std::isnan(s.heel_behind_axis_m) ? 0.23 * r.foot.length_m : s.heel_behind_axis_m;
  r.foot.dorsiflexion_rad = std::isnan(s.foot_dorsiflexion_rad) ? 0.0 : s.foot_dorsiflexion_rad;
  // The ball of the foot at 72.5 % of its length from the heel (the joint line of shoe lasts); a toe
  // spring of 5.8 % of the length (15 mm on a 0.258 m foot, within the 10-20 mm of walking shoes).
  r.foot.toe_spring_m = std::isnan(s.foot_toe_spring_m) ? 0.058 * r.foot.length_m : s.foot_toe_spring_m;
  return r;
}

// ---- Stance chain -------------------------------------------------------------------------------

const char* ToString(StanceModel m) { return kStanceNames[static_cast<int>(m)]; }

StanceModel ParseStanceModel(const std::string& s) {
  for (int i = 0; i < 3; ++i)
    if (s == kStanceNames[i]) return static_cast<StanceModel>(i);
  throw InputError("stance", "unknown stance model '" + s + "'; allowed: rollover, fixed-pivot, ankle");
}

Eigen::Vector2d Link3Point(const Eigen::Vector2d& knee, double phi3, double x_m, double y_m) {
  const double c = std::cos(phi3), s = std::sin(phi3);
  return {knee.x() + c * x_m - s * y_m, knee.y() + s * x_m + c * y_m};
}

ChainPoints CalcChainPoints(const StanceChain& ch, const ProsthesisParams& link3, const FootGeometry& foot,
                            double trunk_length_m, double q1, double q2, double q3) {
  ChainPoints p;
  p.centre = ch.Centre(q1);
  p.contact = ch.Contact(q1);
  p.hip = p.centre + ch.l1_m * Dir(q1);
  p.knee = p.hip + ch.l2_m * Dir(q1 + q2);
  p.phi3_rad = q1 + q2 + q3;
  const double l3 = link3.length_m;
  auto at = [&](const Eigen::Vector2d& q) { return Link3Point(p.knee, p.phi3_rad, q.x(), q.y()); };
  const auto outline = FootOutline(l3, foot);
  p.ankle = at(outline[kFootAnkleTop]);
  p.heel = at(outline[kFootHeel]);
  p.ball = at(outline[kFootBall]);
  p.toe = at(outline[kFootToe]);
  p.trunk_top = p.hip + Eigen::Vector2d(0.0, trunk_length_m);
  return p;
}

// ---- Subject ------------------------------------------------------------------------------------

SubjectBody MakeSubjectBody(const ProcessedTrial& t) {
  SubjectBody b;
  b.height_m = t.trial.body_height_m;
  b.mass_kg = t.trial.body_mass_kg;
  if (!(b.height_m >= 1.0 && b.height_m <= 2.5)) {
    // Stature from the measured thigh + shank, in de Leva's proportion to stature.
    const BodySegments ref = MaleBodySegments(kTableIHeight_m, 70.0);
    const double leg = t.lengths.l2_m + t.lengths.l3_m;
    b.height_m = std::isfinite(leg) ? std::clamp(leg / ref.leg_length_m() * kTableIHeight_m, 1.0, 2.5)
                                    : kTableIHeight_m;
    b.height_estimated = true;
  }
  if (!(b.mass_kg >= 20.0 && b.mass_kg <= 250.0)) {
    b.mass_kg = std::clamp(22.5 * b.height_m * b.height_m, 20.0, 250.0);
    b.mass_estimated = true;
  }
  b.segments = MaleBodySegments(b.height_m, b.mass_kg);
  return b;
}

StanceChain FitStanceChain(const ProcessedTrial& t, int first, int last, StanceModel model) {
  const SagittalTrial& f = t.filtered;
  const Side ps = f.prosthetic_side, ss = Other(ps);
  StanceChain c;
  c.model = model;
  c.l2_m = t.lengths.l2_m;
  const auto& hip = f.P(RoleOf(ps, PointRole::kRightHip));
  const int n = f.NumFrames();
  if (!f.has_point[static_cast<int>(RoleOf(ps, PointRole::kRightHip))] || static_cast<int>(hip.size()) != n)
    throw InputError("swing", t.trial.id + ": no " + std::string(ToString(ps)) + " hip positions for the stance chain");
  for (int k = first; k <= last; ++k)
    if (!hip[k].allFinite())
      throw InputError("swing", t.trial.id + ": the " + std::string(ToString(ps)) +
                                    " hip is missing at t = " + FormatNumber(f.t_s[k]) + " s");
  double hip_top = 0;
  for (int k = first; k <= last; ++k) hip_top = std::max(hip_top, hip[k].y());

  if (model == StanceModel::kAnkle) {
    const auto& ankle = f.P(RoleOf(ss, PointRole::kRightAnkle));
    c.pivot_x0_m = static_cast<int>(ankle.size()) == n && ankle[first].allFinite() ? ankle[first].x() : hip[first].x();
    c.rocker_radius_m = 0;
    c.l1_m = t.lengths.l1_m;
    double se = 0;
    for (int k = first; k <= last; ++k) {
      const double y = c.l1_m * std::sin(t.states.q1[k]);
      se += (y - hip[k].y()) * (y - hip[k].y());
    }
    c.hip_fit_rms_m = std::sqrt(se / (last - first + 1));
    return c;
  }

  // Least squares of the model's hip height at the recorded forward hip positions, by
  // Levenberg-Marquardt in (x0, R, l1) with the implicit derivatives of q1(hip_x):
  // residual r_k = R + l1 sin q_k - y_k, with x0 - R (q_k - pi/2) + l1 cos q_k = x_k.
  const bool roll = model == StanceModel::kRollover;
  const int m = last - first + 1;
  auto evaluate = [&](const Eigen::Vector3d& p, Eigen::VectorXd* r, Eigen::MatrixXd* jac) {
    StanceChain ch = c;
    ch.pivot_x0_m = p[0], ch.rocker_radius_m = p[1], ch.l1_m = p[2];
    double se = 0, q = kPi / 2;
    for (int i = 0; i < m; ++i) {
      const int k = first + i;
      q = SolveQ1(hip[k].x(), ch, q);
      const double sq = std::sin(q), cq = std::cos(q);
      const double res = p[1] + p[2] * sq - hip[k].y();
      se += res * res;
      if (r) (*r)[i] = res;
      if (jac) {
        const double fq = -p[1] - p[2] * sq;                 // d(hip_x)/dq
        const Eigen::Vector3d fth(1.0, -(q - kPi / 2), cq);  // d(hip_x)/d(x0, R, l1)
        const Eigen::Vector3d dq = -fth / fq;
        jac->row(i) = (Eigen::Vector3d(0.0, 1.0, sq) + p[2] * cq * dq).transpose();
      }
    }
    return se / m;
  };
  auto clamp = [&](Eigen::Vector3d p) {
    p[1] = roll ? std::clamp(p[1], 0.0, 2.0) : 0.0;
    p[2] = std::max(p[2], 0.1);
    return p;
  };
  auto fit = [&](Eigen::Vector3d p) {
    Eigen::VectorXd r(m);
    Eigen::MatrixXd jac(m, 3);
    double cost = evaluate(p, &r, &jac), lambda = 1e-3;
    for (int it = 0; it < 100; ++it) {
      Eigen::Matrix3d h = jac.transpose() * jac;
      const Eigen::Vector3d g = jac.transpose() * r;
      if (!roll) h.row(1).setZero(), h.col(1).setZero(), h(1, 1) = 1.0;
      bool improved = false;
      for (int tries = 0; tries < 20 && !improved; ++tries) {
        Eigen::Matrix3d a = h;
        a.diagonal() += lambda * h.diagonal().cwiseMax(1e-12);
        Eigen::Vector3d step = a.ldlt().solve(-g);
        if (!roll) step[1] = 0;
        const Eigen::Vector3d pn = clamp(p + step);
        const double cn = evaluate(pn, nullptr, nullptr);
        if (cn < cost) {
          improved = true;
          const double gain = cost - cn;
          p = pn, cost = cn, lambda = std::max(lambda * 0.3, 1e-12);
          evaluate(p, &r, &jac);
          if (gain < 1e-9 * cost || step.norm() < 1e-8) return std::make_pair(p, cost);
        } else {
          lambda *= 10;
        }
      }
      if (!improved) break;
    }
    return std::make_pair(p, cost);
  };
  const double mid_x = 0.5 * (hip[first].x() + hip[last].x());
  std::array<double, 3> best{mid_x, 0.0, hip_top};
  double best_cost = 1e300;
  const std::vector<double> radii = roll ? std::vector<double>{0.0, 0.25 * hip_top} : std::vector<double>{0.0};
  for (double r0 : radii) {
    const auto [p, cost] = fit(clamp(Eigen::Vector3d(mid_x, r0, hip_top - r0)));
    if (cost < best_cost) best_cost = cost, best = {p[0], p[1], p[2]};
  }
  c.pivot_x0_m = best[0];
  c.rocker_radius_m = roll ? std::max(0.0, best[1]) : 0.0;
  c.l1_m = best[2];
  c.hip_fit_rms_m = std::sqrt(best_cost);
  return c;
}

// ---- One swing -----------------------------------------------------------------------------------

IntactState SwingInputs::Sensed(double t) const {
  IntactState s;
  q1.Eval(t, s.q1, s.q1_dot, s.q1_ddot);
  q2.Eval(t, s.q2, s.q2_dot, s.q2_ddot);
  return s;
}

Theta12 SwingInputs::SensedTheta12(double t) const {
  const IntactState s = Sensed(t);
  Theta12 th;
  th << s.q1, s.q1_dot, s.q2, s.q2_dot, 1.0;
  return th;
}

IntactState SwingInputs::Model(double t) const {
  IntactState s;
  model_q1.Eval(t, s.q1, s.q1_dot, s.q1_ddot);
  model_q2.Eval(t, s.q2, s.q2_dot, s.q2_ddot);
  return s;
}

namespace {

// The frames a swing's interpolants span: the swing's frames and one more on each side where the
// trial has them, uniformly sampled.
struct SwingSpan {
  int k0 = 0, k1 = 0, m = 0;  // first and last frame, number of frames
  double t0_s = 0, dt_s = 0;  // time of frame k0, frame interval
};

bool HasPoint(const SagittalTrial& f, int num_frames, Side s, PointRole right_role) {
  const int i = static_cast<int>(RoleOf(s, right_role));
  return f.has_point[i] && static_cast<int>(f.points[i].size()) == num_frames;
}

// Step 1, the window: usable toe-off and heel contact, at least 5 frames, finite and uniformly
// sampled joint states over the span, usable segment lengths. Throws InputError (field "swing").
SwingSpan CheckSwingSpan(const ProcessedTrial& t, const SwingWindow& w, const std::string& what) {
  const JointStates& js = t.states;
  const int n = js.NumFrames();
  if (!(std::isfinite(w.toe_off_s) && std::isfinite(w.heel_contact_s) && w.heel_contact_s > w.toe_off_s))
    throw InputError("swing", what + ": toe-off and heel contact times are not usable");
  const int first = w.first_frame, last = w.last_frame;
  if (first < 0 || last >= n || last - first + 1 < 5)
    throw InputError("swing", what + ": " + std::to_string(std::max(0, last - first + 1)) +
                                  " frames inside the swing; at least 5 are needed");
  SwingSpan sp;
  sp.k0 = std::max(0, first - 1), sp.k1 = std::min(n - 1, last + 1), sp.m = sp.k1 - sp.k0 + 1;
  sp.dt_s = (js.t_s[sp.k1] - js.t_s[sp.k0]) / (sp.m - 1);
  sp.t0_s = js.t_s[sp.k0];
  for (int k = sp.k0; k <= sp.k1; ++k) {
    for (const auto* v :
         {&js.q1, &js.q1_dot, &js.q1_ddot, &js.q2, &js.q2_dot, &js.q2_ddot, &js.q3, &js.q3_dot, &js.q3_ddot})
      if (static_cast<int>(v->size()) != n || !std::isfinite((*v)[k]))
        throw InputError("swing",
                         what + ": joint states are missing or not finite at t = " + FormatNumber(js.t_s[k]) + " s");
    if (k > sp.k0 && std::abs(js.t_s[k] - js.t_s[k - 1] - sp.dt_s) > 1e-6 * sp.dt_s)
      throw InputError("swing", what + ": frames are not uniformly sampled near t = " + FormatNumber(js.t_s[k]) + " s");
  }
  if (!(t.lengths.l1_m > 0.2 && t.lengths.l2_m > 0.1))
    throw InputError("swing", what + ": segment lengths l1 = " + FormatNumber(t.lengths.l1_m) +
                                  " m, l2 = " + FormatNumber(t.lengths.l2_m) + " m are not usable");
  return sp;
}

// Step 1, the output times: toe-off, every frame strictly inside the swing, heel contact.
std::vector<double> OutputTimes(const JointStates& js, const SwingWindow& w) {
  std::vector<double> out{w.toe_off_s};
  for (int k = w.first_frame; k <= w.last_frame; ++k)
    if (js.t_s[k] > w.toe_off_s + 1e-9 && js.t_s[k] < w.heel_contact_s - 1e-9) out.push_back(js.t_s[k]);
  out.push_back(w.heel_contact_s);
  return out;
}

// Step 2, the body: a leg's knee-ankle length plus its ankle's lowest height, that side's knee axis
// to sole (NaN without those markers or with fewer than 10 frames of them).
double KneeToSole(const ProcessedTrial& t, Side ss) {
  const SagittalTrial& f = t.filtered;
  const int n = t.states.NumFrames();
  if (!(HasPoint(f, n, ss, PointRole::kRightKnee) && HasPoint(f, n, ss, PointRole::kRightAnkle))) return kNaN;
  const auto& kn = f.P(RoleOf(ss, PointRole::kRightKnee));
  const auto& an = f.P(RoleOf(ss, PointRole::kRightAnkle));
  std::vector<double> shank;
  double ankle_low = kNaN;
  for (int k = 0; k < n; ++k) {
    if (!(kn[k].allFinite() && an[k].allFinite())) continue;
    shank.push_back((kn[k] - an[k]).norm());
    if (!(an[k].y() >= ankle_low)) ankle_low = an[k].y();
  }
  return shank.size() >= 10 && ankle_low > 0 ? Median(shank) + ankle_low : kNaN;
}

// Step 3, the model's q1 and q2 over the span: the pipeline's for the ankle chain; otherwise q1
// the angle that puts the chain's hip at the recorded forward hip position (with derivatives from
// the hip's, by the implicit function), q2 keeping the recorded thigh angle q1 + q2.
void SetModelAngles(const ProcessedTrial& t, const SwingSpan& sp, StanceModel stance, const std::string& what,
                    SwingInputs& in) {
  const JointStates& js = t.states;
  const SagittalTrial& f = t.filtered;
  const int n = js.NumFrames(), k0 = sp.k0, k1 = sp.k1, m = sp.m;
  const double dt = sp.dt_s;
  std::vector<double> mq1(m), mq1d(m), mq1dd(m), mq2(m), mq2d(m), mq2dd(m);
  if (stance == StanceModel::kAnkle) {
    for (int i = 0; i < m; ++i) {
      mq1[i] = js.q1[k0 + i], mq1d[i] = js.q1_dot[k0 + i], mq1dd[i] = js.q1_ddot[k0 + i];
      mq2[i] = js.q2[k0 + i], mq2d[i] = js.q2_dot[k0 + i], mq2dd[i] = js.q2_ddot[k0 + i];
    }
  } else {
    const Side ps = f.prosthetic_side;
    const auto& hip = f.P(RoleOf(ps, PointRole::kRightHip));
    // Hip x and its derivatives over the window plus one frame on each side, where available.
    const int a = std::max(0, k0 - 1), b = std::min(n - 1, k1 + 1);
    std::vector<double> hx;
    for (int k = a; k <= b; ++k) {
      if (!hip[k].allFinite())
        throw InputError("swing", what + ": the " + std::string(ToString(ps)) +
                                      " hip is missing at t = " + FormatNumber(js.t_s[k]) + " s");
      hx.push_back(hip[k].x());
    }
    const std::vector<double> hxd = Differentiate(hx, dt), hxdd = Differentiate(hxd, dt);
    const StanceChain& c = in.chain;
    double q = kPi / 2;
    for (int i = 0; i < m; ++i) {
      const int j = k0 + i - a;
      q = SolveQ1(hx[j], c, q);
      const double fp = -c.rocker_radius_m - c.l1_m * std::sin(q), fpp = -c.l1_m * std::cos(q);
      const double qd = hxd[j] / fp;
      const double qdd = (hxdd[j] - fpp * qd * qd) / fp;
      const int k = k0 + i;
      mq1[i] = q, mq1d[i] = qd, mq1dd[i] = qdd;
      // Thigh angle q1 + q2 as recorded.
      mq2[i] = js.q1[k] + js.q2[k] - q;
      mq2d[i] = js.q1_dot[k] + js.q2_dot[k] - qd;
      mq2dd[i] = js.q1_ddot[k] + js.q2_ddot[k] - qdd;
    }
  }
  in.model_q1 = QuinticHermite(sp.t0_s, dt, mq1.data(), mq1d.data(), mq1dd.data(), m);
  in.model_q2 = QuinticHermite(sp.t0_s, dt, mq2.data(), mq2d.data(), mq2dd.data(), m);
}

// Step 4, the heel marker's height above the sole along the shank axis, measured on the trial's
// own flat-foot frames of the prosthetic foot: frames where its heel and toe markers are both
// within kFlatFootBand_m of their lowest heights and both slower than kFlatFootSpeed_m_s (the foot
// at rest on the floor, between foot flat and heel rise). There, the heel marker's distance from
// the knee marker along the knee-ankle axis (median over those frames) subtracted from that side's
// knee axis to sole. The lowest height of the marker over the trial, which it was before, is
// pressed down at heel strike (the heel pad loaded, up to 1 cm below its flat-foot height on
// ../shared/gait) and is the fallback when no frame qualifies or that side's length is not measured.
// The lowest height (y) of a marker over the trial; NaN when it is never seen.
double LowestHeight(const std::vector<Eigen::Vector2d>& points) {
  double lowest = kNaN;
  for (const auto& p : points)
    if (p.allFinite() && !(p.y() >= lowest)) lowest = p.y();
  return lowest;
}

double HeelMarkerAboveSole(const ProcessedTrial& t, double knee_to_sole_m) {
  constexpr double kFlatFootBand_m = 0.02;     // both markers this close to their lowest heights
  constexpr double kFlatFootSpeed_m_s = 0.10;  // and both this slow (walking: 1-1.5 m/s)
  const SagittalTrial& f = t.filtered;
  const int n = t.states.NumFrames();
  const Side ps = f.prosthetic_side;
  if (!HasPoint(f, n, ps, PointRole::kRightHeel)) return kNaN;
  const auto& heel = f.P(RoleOf(ps, PointRole::kRightHeel));
  const double lowest = LowestHeight(heel);
  // (A finite knee_to_sole_m comes from this side's knee and ankle markers: KneeToSole.)
  if (!(std::isfinite(knee_to_sole_m) && HasPoint(f, n, ps, PointRole::kRightToe) &&
        HasPoint(f, n, ps, PointRole::kRightKnee) && HasPoint(f, n, ps, PointRole::kRightAnkle) && n >= 3))
    return lowest;
  const auto& toe = f.P(RoleOf(ps, PointRole::kRightToe));
  const auto& knee = f.P(RoleOf(ps, PointRole::kRightKnee));
  const auto& ankle = f.P(RoleOf(ps, PointRole::kRightAnkle));
  const double toe_lowest = LowestHeight(toe);
  std::vector<double> along;
  for (int k = 1; k + 1 < n; ++k) {
    bool ok = true;
    for (int j = k - 1; j <= k + 1; ++j)
      ok = ok && heel[j].allFinite() && toe[j].allFinite() && knee[j].allFinite() && ankle[j].allFinite();
    if (!ok || heel[k].y() > lowest + kFlatFootBand_m || toe[k].y() > toe_lowest + kFlatFootBand_m) continue;
    const double dt = f.t_s[k + 1] - f.t_s[k - 1];
    if ((heel[k + 1] - heel[k - 1]).norm() / dt > kFlatFootSpeed_m_s ||
        (toe[k + 1] - toe[k - 1]).norm() / dt > kFlatFootSpeed_m_s)
      continue;
    const Eigen::Vector2d axis = (ankle[k] - knee[k]).normalized();
    along.push_back((heel[k] - knee[k]).dot(axis));
  }
  return along.empty() ? lowest : knee_to_sole_m - Median(along);
}

// Step 4, the recorded markers: the prosthetic heel and toe heights as imported at the output
// times, and the heel marker's height above the sole (HeelMarkerAboveSole).
void SetRecordedMarkers(const ProcessedTrial& t, double dt, SwingInputs& in) {
  const JointStates& js = t.states;
  const int n = js.NumFrames();
  auto sample = [&](const std::vector<Eigen::Vector2d>& p, double tt, int axis = 1) {
    const double x = (tt - js.t_s[0]) / dt;
    const int k = std::clamp(static_cast<int>(std::floor(x)), 0, n - 2);
    const double w = std::clamp(x - k, 0.0, 1.0);
    return (1 - w) * p[k][axis] + w * p[k + 1][axis];
  };
  const Side ps = t.filtered.prosthetic_side;
  const int heel_role = static_cast<int>(RoleOf(ps, PointRole::kRightHeel));
  const int toe_role = static_cast<int>(RoleOf(ps, PointRole::kRightToe));
  const SagittalTrial& raw = t.trial;
  if (raw.has_point[heel_role] && static_cast<int>(raw.points[heel_role].size()) == n && n >= 2)
    for (double tt : in.out_t_s) {
      in.recorded_heel_y_m.push_back(sample(raw.points[heel_role], tt));
      in.recorded_heel_x_m.push_back(sample(raw.points[heel_role], tt, 0));
    }
  if (raw.has_point[toe_role] && static_cast<int>(raw.points[toe_role].size()) == n && n >= 2)
    for (double tt : in.out_t_s) {
      in.recorded_toe_y_m.push_back(sample(raw.points[toe_role], tt));
      in.recorded_toe_x_m.push_back(sample(raw.points[toe_role], tt, 0));
    }
  in.heel_marker_flat_height_m = HeelMarkerAboveSole(t, in.prosthetic_knee_to_sole_m);
}

// Step 5, the intact knee for echo: the stance side's latest toe-off and heel contact before this
// toe-off, and its knee angle over the trial from its hip, knee and ankle markers.
std::optional<IntactKneeSwing> FindIntactKneeSwing(const ProcessedTrial& t, double toe_off_s, double dt) {
  const JointStates& js = t.states;
  const SagittalTrial& f = t.filtered;
  const int n = js.NumFrames();
  const Side ss = Other(f.prosthetic_side);
  if (!(HasPoint(f, n, ss, PointRole::kRightHip) && HasPoint(f, n, ss, PointRole::kRightKnee) &&
        HasPoint(f, n, ss, PointRole::kRightAnkle)))
    return std::nullopt;
  double to = kNaN, hc = kNaN;
  for (const GaitEvent& e : f.events) {
    if (e.side != ss || e.time_s > toe_off_s + 1e-9) continue;
    if (e.type == EventType::kToeOff) to = e.time_s, hc = kNaN;
    else if (std::isfinite(to)) hc = e.time_s;
  }
  if (!(std::isfinite(to) && std::isfinite(hc) && to >= js.t_s.front() && hc <= js.t_s.back())) return std::nullopt;
  const auto& hp = f.P(RoleOf(ss, PointRole::kRightHip));
  const auto& kn = f.P(RoleOf(ss, PointRole::kRightKnee));
  const auto& an = f.P(RoleOf(ss, PointRole::kRightAnkle));
  std::vector<double> q3(n);
  for (int k = 0; k < n; ++k) {
    if (!(hp[k].allFinite() && kn[k].allFinite() && an[k].allFinite())) return std::nullopt;
    const Eigen::Vector2d th = kn[k] - hp[k], sh = an[k] - kn[k];
    double a = WrapAngle(std::atan2(sh.y(), sh.x()) - std::atan2(th.y(), th.x()), kPi);
    if (k > 0) a += kTwoPi * std::round((q3[k - 1] - a) / kTwoPi);
    q3[k] = a;
  }
  const std::vector<double> qd = Differentiate(q3, dt), qdd = Differentiate(qd, dt);
  IntactKneeSwing ik;
  ik.toe_off_s = to;
  ik.heel_contact_s = hc;
  ik.q3 = QuinticHermite(js.t_s[0], dt, q3.data(), qd.data(), qdd.data(), n);
  return ik;
}

// Step 6, the method's reference of the recorded swing: mid-swing t1, t2 (25-75 % of the swing
// when the recorded knee has no flexion peak) and the inertial motion (paper II-C) with the run's
// prosthesis, or why there is none.
void SetInertialMotion(const ProcessedTrial& t, int swing_index, const PrepareOptions& opt, SwingInputs& in) {
  const double duration_s = t.swings[swing_index].duration_s();
  in.t1_s = in.toe_off_s + 0.25 * duration_s;
  in.t2_s = in.toe_off_s + 0.75 * duration_s;
  try {
    const SwingReference ref = MakeSwingReference(t, swing_index);
    in.t1_s = ref.t1_s;
    in.t2_s = ref.t2_s;
    if (opt.inertial_motion) {
      in.prosthesis.link3.Validate();
      in.inertial = CalcInertialMotion(ref, in.prosthesis.link3, opt.inertial);
    } else {
      in.inertial_error = "not computed";
    }
  } catch (const std::exception& e) {
    in.inertial_error = e.what();
    in.notes.push_back("no inertial motion: " + in.inertial_error + "; mid-swing taken as 25-75 % of the swing");
  }
}

}  // namespace

SwingInputs PrepareSwing(const ProcessedTrial& t, int swing_index, const PrepareOptions& opt) {
  SwingInputs in;
  in.window() = MakeSwingWindow(t, swing_index);
  const std::string what = "swing " + std::to_string(swing_index) + " of " + t.trial.id;
  // 1. Window and output times; the sensed states and the recorded knee over the span.
  const SwingSpan sp = CheckSwingSpan(t, in.window(), what);
  in.out_t_s = OutputTimes(t.states, in.window());
  const JointStates& js = t.states;
  const int k0 = sp.k0, m = sp.m;
  in.q1 = QuinticHermite(sp.t0_s, sp.dt_s, &js.q1[k0], &js.q1_dot[k0], &js.q1_ddot[k0], m);
  in.q2 = QuinticHermite(sp.t0_s, sp.dt_s, &js.q2[k0], &js.q2_dot[k0], &js.q2_ddot[k0], m);
  in.q3_ref = QuinticHermite(sp.t0_s, sp.dt_s, &js.q3[k0], &js.q3_dot[k0], &js.q3_ddot[k0], m);
  {  // the sensing model's history: its lead-in and the largest latency before toe-off
    const int lead = static_cast<int>(std::ceil(0.45 / sp.dt_s));
    const int ks = std::max(0, k0 - lead), ms = sp.k1 - ks + 1;
    bool finite = true;
    for (int k = ks; k < k0; ++k)
      finite = finite && std::isfinite(js.q1[k]) && std::isfinite(js.q1_dot[k]) && std::isfinite(js.q1_ddot[k]) &&
               std::isfinite(js.q2[k]) && std::isfinite(js.q2_dot[k]) && std::isfinite(js.q2_ddot[k]);
    const int k_first = finite ? ks : k0, m_first = finite ? ms : m;
    const double t_first = sp.t0_s - (k0 - k_first) * sp.dt_s;  // knots on the span's grid
    in.sense_q1 = QuinticHermite(t_first, sp.dt_s, &js.q1[k_first], &js.q1_dot[k_first], &js.q1_ddot[k_first], m_first);
    in.sense_q2 = QuinticHermite(t_first, sp.dt_s, &js.q2[k_first], &js.q2_dot[k_first], &js.q2_ddot[k_first], m_first);
  }
  // 2. Body and prosthesis.
  in.body = MakeSubjectBody(t);
  in.prosthetic_knee_to_sole_m = KneeToSole(t, t.filtered.prosthetic_side);
  in.intact_knee_to_sole_m = KneeToSole(t, Other(t.filtered.prosthetic_side));
  in.prosthesis = ResolveProsthesis(opt.prosthesis, in.body, in.prosthetic_knee_to_sole_m, in.intact_knee_to_sole_m);
  // 3. Stance chain and the model's q1, q2.
  in.chain = FitStanceChain(t, in.first_frame, in.last_frame, opt.stance);
  SetModelAngles(t, sp, opt.stance, what, in);
  // 4. Recorded heel and toe.
  SetRecordedMarkers(t, sp.dt_s, in);
  // 5. The intact side's previous swing (echo).
  in.intact_knee = FindIntactKneeSwing(t, in.toe_off_s, sp.dt_s);
  // 6. Mid-swing and the inertial motion of the recorded swing.
  SetInertialMotion(t, swing_index, opt, in);
  return in;
}

}  // namespace kneesim
