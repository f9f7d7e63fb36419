#include "core/method/inertial.h"

#include <boost/math/tools/minima.hpp>
#include <boost/numeric/odeint/stepper/controlled_runge_kutta.hpp>
#include <boost/numeric/odeint/stepper/generation.hpp>
#include <boost/numeric/odeint/stepper/runge_kutta_dopri5.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <utility>

#include "core/error.h"

namespace kneesim {
namespace {

namespace odeint = boost::numeric::odeint;

constexpr double kMinFlexionDepth_rad = 0.005;    // flexion peak this far below both swing ends (0.3 deg)
constexpr double kMinExtensionSpeed_rad_s = 0.1;  // maximum extension velocity after the peak
constexpr int kMinSwingFrames = 5;
constexpr long kMaxOdeSteps = 200000;  // per leg; a guard against a stalled integration

// State integrated along a leg: q3, q3_dot, running integrals of e^2 and |e| (e = q3_ref - q3).
using OdeState = std::array<double, 4>;

// Right-hand side in the integration variable u >= 0, with t = t_via + dir u: dir = +1 is the
// ordinary problem Eq. (4), dir = -1 the reversal-time problem Eq. (3), dx/ds = -F(t_q - s, x).
// The integral components thus hold signed integrals from t_via to t.
struct KneeOde {
  const SwingReference* ref;
  double t_via, dir;
  double h33, m3lg3, m3lg3g, l1, l2;
  bool with_abs;  // also integrate |e| (Eq. (6)); off during the search (its kinks cost steps)

  void operator()(const OdeState& x, OdeState& dxdu, double u) const {
    const double t = t_via + dir * u;
    const IntactState s = ref->Intact(t);
    const double q3 = x[0];
    const double s3 = std::sin(q3), c3 = std::cos(q3);
    const double s23 = std::sin(s.q2 + q3), c23 = std::cos(s.q2 + q3);
    const double c123 = std::cos(s.q1 + s.q2 + q3);
    const double h32 = h33 + m3lg3 * l2 * c3;
    const double h31 = h32 + m3lg3 * l1 * c23;
    const double w12 = s.q1_dot + s.q2_dot;
    const double acc = -(h31 * s.q1_ddot + h32 * s.q2_ddot +
                         m3lg3 * (l1 * s23 * s.q1_dot * s.q1_dot + l2 * s3 * w12 * w12) + m3lg3g * c123) /
                       h33;
    const double e = ref->KneeRef(t) - q3;
    dxdu[0] = dir * x[1];
    dxdu[1] = dir * acc;
    dxdu[2] = dir * e * e;
    dxdu[3] = with_abs ? dir * std::abs(e) : 0.0;
  }
};

KneeOde MakeOde(const SwingReference& ref, const ProsthesisParams& p, double t_via, double dir, bool with_abs) {
  const double m3lg3 = p.mass_kg * p.com_from_knee_m;
  return {&ref, t_via, dir, p.h33_kgm2(), m3lg3, m3lg3 * kGravity_m_s2, ref.l1_m, ref.l2_m, with_abs};
}

// Integrates from the via state x at ode.t_via through the stop times (ordered away from t_via
// in the ode's direction), calling on_stop(i, x) at each. Steps never cross a frame of the
// interpolants: inside a sample interval the right-hand side is smooth.
template <class OnStop>
void IntegrateLeg(const KneeOde& ode, OdeState x, const double* stops, int num_stops, const InertialOptions& opt,
                  OnStop&& on_stop) {
  auto stepper = odeint::make_controlled(opt.abs_tol, opt.rel_tol, odeint::runge_kutta_dopri5<OdeState>());
  const double t0 = ode.ref->q1.t0_s(), h = ode.ref->q1.dt_s();
  double u = 0.0;
  double du = 0.5 * h;
  long steps = 0;
  for (int i = 0; i < num_stops; ++i) {
    const double u_target = ode.dir * (stops[i] - ode.t_via);
    while (u < u_target) {
      // The next frame beyond the current time, in the direction of integration.
      const double t = ode.t_via + ode.dir * u;
      const double k = (t - t0) / h;
      const double t_knot = ode.dir > 0 ? t0 + h * (std::floor(k + 1e-9) + 1.0) : t0 + h * (std::ceil(k - 1e-9) - 1.0);
      const double u_seg = std::min(u_target, ode.dir * (t_knot - ode.t_via));
      while (u < u_seg) {
        const bool clipped = du >= u_seg - u;
        double step = clipped ? u_seg - u : du;
        double u_try = u;
        if (stepper.try_step(ode, x, u_try, step) == odeint::success) {
          u = clipped ? u_seg : u_try;
          du = clipped ? std::max(step, du) : step;
          if (!std::isfinite(x[0]) || !std::isfinite(x[1]))
            throw std::runtime_error("inertial motion of " + ode.ref->trial_id +
                                     ": the knee state is not finite at t = " + FormatNumber(ode.t_via + ode.dir * u) +
                                     " s");
        } else {
          du = step;
        }
        if (++steps > kMaxOdeSteps || !(du > 1e-14))
          throw std::runtime_error("inertial motion of " + ode.ref->trial_id + ": the ODE integration stalled at t = " +
                                   FormatNumber(ode.t_via + ode.dir * u) + " s");
      }
    }
    on_stop(i, x);
  }
}

// Index of the extreme of v over [a, b]: the minimum when sign = +1, the maximum when sign = -1.
int ArgExtreme(const double* v, int a, int b, double sign) {
  int best = a;
  for (int k = a + 1; k <= b; ++k)
    if (sign * v[k] < sign * v[best]) best = k;
  return best;
}

// J(t_Q) of Eq. (5) for the warm search (CalcInertialMotionNear): Dormand-Prince 5 with fixed
// steps of one frame between knots (a partial step from t_Q and to t1, t2), no error control.
// The right-hand side needs the thigh and stance-leg motion only at the steps' stage times, and
// between knots those are the same for every t_Q: they are tabulated once per search (with sin
// and cos of q2 and q1 + q2) as the search first reaches them, so each evaluation costs one
// sincos of q3 per stage. Steps end at
// every knot, as in IntegrateLeg, because the interpolants are only C2 there. Measured on the
// built-in library's 282 training swings at L = 0.44 to 0.67 m against a tight (1e-11) adaptive
// integration: T_Q within 2.9e-6 s (the adaptive search at search_tol 1e-6: 4.0e-5 s), at 0.69
// times its CPU time per search (tests/core/test_inertial.cpp checks T_Q against the cold search).
class FrameStepCost {
 public:
  FrameStepCost(const SwingReference& ref, const ProsthesisParams& p)
      : ref_(ref),
        h33_(p.h33_kgm2()),
        m_(p.mass_kg * p.com_from_knee_m),
        mg_(m_ * kGravity_m_s2),
        t0_(ref.q1.t0_s()),
        dt_(ref.q1.dt_s()) {
    k0_ = static_cast<int>(std::floor((std::min(ref.toe_off_s, ref.t1_s) - t0_) / dt_)) - 1;
    const int k1 = static_cast<int>(std::ceil((std::max(ref.heel_contact_s, ref.t2_s) - t0_) / dt_)) + 1;
    const int n = k1 - k0_ + 1;
    fwd_.resize(static_cast<size_t>(n) * kStages);
    bwd_.resize(static_cast<size_t>(n) * kStages);
    have_fwd_.assign(n, 0);
    have_bwd_.assign(n, 0);
  }

  double operator()(double t_q) {
    double x[4] = {0, 0, 0, 0};
    ref_.KneeRef(t_q, x[0], x[1]);
    double g1 = 0, g2 = 0;  // signed integrals of e^2 from t_q to t1 and t2
    if (t_q <= ref_.t1_s) {
      Integrate(t_q, x, ref_.t1_s);
      g1 = x[2];
      Integrate(ref_.t1_s, x, ref_.t2_s);
      g2 = x[2];
    } else if (t_q >= ref_.t2_s) {
      Integrate(t_q, x, ref_.t2_s);
      g2 = x[2];
      Integrate(ref_.t2_s, x, ref_.t1_s);
      g1 = x[2];
    } else {
      double y[4] = {x[0], x[1], 0, 0};
      Integrate(t_q, y, ref_.t1_s);
      g1 = y[2];
      Integrate(t_q, x, ref_.t2_s);
      g2 = x[2];
    }
    return g2 - g1;
  }

  // The final motion through T_Q (FinishInertialMotionNear): x = (q3, q3_dot, signed integrals of
  // e^2 and |e|) from t to t_end in equal steps of at most half a frame, none across a knot, the
  // stage nodes evaluated (each is used once). On the built-in library q3 at the frames is within
  // 1.8e-7 rad of a 1e-11 adaptive integration (one step per frame: 4e-5 rad).
  void Track(double t, double* x, double t_end) {
    with_abs_ = true;
    const double dir = t_end >= t ? 1.0 : -1.0;
    while (dir * (t_end - t) > 1e-12) {
      const double kf = (t - t0_) / dt_;
      const double knot = dir > 0 ? t0_ + dt_ * (std::floor(kf + 1e-9) + 1.0)
                                  : t0_ + dt_ * (std::ceil(kf - 1e-9) - 1.0);
      const double te = dir > 0 ? std::min(knot, t_end) : std::max(knot, t_end);
      const int m = std::max(1, static_cast<int>(std::ceil(2.0 * std::abs(te - t) / dt_ - 1e-9)));
      const double h = (te - t) / m;
      std::array<Node, kStages> nodes;
      for (int j = 0; j < m; ++j) {
        const double tj = j + 1 == m ? te - h : t + j * h;
        for (int i = 0; i < kStages; ++i) nodes[i] = At(tj + kC[i] * h);
        Step(h, x, nodes.data());
      }
      t = te;
    }
    with_abs_ = false;
  }

 private:
  static constexpr int kStages = 6;
  static constexpr double kC[kStages] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0};
  // What the right-hand side needs of the prescribed motion at one time.
  struct Node {
    double s2, c2, s12, c12;  // sin, cos of q2 and of q1 + q2
    double q1_dot, q1_ddot, q2_ddot, w12, q3_ref;
  };
  struct Segment {  // a partial step at a fixed end (t1 or t2), tabulated on first use
    double t, h;
    std::array<Node, kStages> nodes;
  };

  Node At(double t) const {
    const IntactState s = ref_.Intact(t);
    Node n;
    n.s2 = std::sin(s.q2), n.c2 = std::cos(s.q2);
    n.s12 = std::sin(s.q1 + s.q2), n.c12 = std::cos(s.q1 + s.q2);
    n.q1_dot = s.q1_dot, n.q1_ddot = s.q1_ddot, n.q2_ddot = s.q2_ddot, n.w12 = s.q1_dot + s.q2_dot;
    n.q3_ref = ref_.KneeRef(t);
    return n;
  }
  // Eq. (4) as in KneeOde, with sin and cos of the sums by the addition theorems.
  void Rhs(const Node& n, const double* x, double* f) const {  // x, f: 4 components
    const double s3 = std::sin(x[0]), c3 = std::cos(x[0]);
    const double s23 = n.s2 * c3 + n.c2 * s3, c23 = n.c2 * c3 - n.s2 * s3, c123 = n.c12 * c3 - n.s12 * s3;
    const double l1 = ref_.l1_m, l2 = ref_.l2_m;
    const double h32 = h33_ + m_ * l2 * c3;
    const double h31 = h32 + m_ * l1 * c23;
    const double acc = -(h31 * n.q1_ddot + h32 * n.q2_ddot +
                         m_ * (l1 * s23 * n.q1_dot * n.q1_dot + l2 * s3 * n.w12 * n.w12) + mg_ * c123) /
                       h33_;
    const double e = n.q3_ref - x[0];
    f[0] = x[1];
    f[1] = acc;
    f[2] = e * e;
    f[3] = with_abs_ ? std::abs(e) : 0.0;
  }
  // One Dormand-Prince 5 step of size h (negative: backwards) with the stage nodes given.
  void Step(double h, double* x, const Node* nodes) const {
    constexpr double a21 = 1.0 / 5, a31 = 3.0 / 40, a32 = 9.0 / 40, a41 = 44.0 / 45, a42 = -56.0 / 15, a43 = 32.0 / 9,
                     a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561, a54 = -212.0 / 729,
                     a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247, a64 = 49.0 / 176,
                     a65 = -5103.0 / 18656, b1 = 35.0 / 384, b3 = 500.0 / 1113, b4 = 125.0 / 192, b5 = -2187.0 / 6784,
                     b6 = 11.0 / 84;
    double k1[4], k2[4], k3[4], k4[4], k5[4], k6[4], y[4];
    Rhs(nodes[0], x, k1);
    for (int d = 0; d < 4; ++d) y[d] = x[d] + h * a21 * k1[d];
    Rhs(nodes[1], y, k2);
    for (int d = 0; d < 4; ++d) y[d] = x[d] + h * (a31 * k1[d] + a32 * k2[d]);
    Rhs(nodes[2], y, k3);
    for (int d = 0; d < 4; ++d) y[d] = x[d] + h * (a41 * k1[d] + a42 * k2[d] + a43 * k3[d]);
    Rhs(nodes[3], y, k4);
    for (int d = 0; d < 4; ++d) y[d] = x[d] + h * (a51 * k1[d] + a52 * k2[d] + a53 * k3[d] + a54 * k4[d]);
    Rhs(nodes[4], y, k5);
    for (int d = 0; d < 4; ++d) y[d] = x[d] + h * (a61 * k1[d] + a62 * k2[d] + a63 * k3[d] + a64 * k4[d] + a65 * k5[d]);
    Rhs(nodes[5], y, k6);
    for (int d = 0; d < 4; ++d) x[d] += h * (b1 * k1[d] + b3 * k3[d] + b4 * k4[d] + b5 * k5[d] + b6 * k6[d]);
  }
  // A partial step [t, t + h]: its nodes from the table of fixed ends, or evaluated.
  void PartialStep(double t, double h, double* x) {
    const bool fixed = t == ref_.t1_s || t == ref_.t2_s || t + h == ref_.t1_s || t + h == ref_.t2_s;
    if (fixed)
      for (const Segment& s : segments_)
        if (s.t == t && s.h == h) return Step(h, x, s.nodes.data());
    std::array<Node, kStages> nodes;
    for (int i = 0; i < kStages; ++i) nodes[i] = At(t + kC[i] * h);
    if (fixed) segments_.push_back({t, h, nodes});
    Step(h, x, nodes.data());
  }
  // The stage nodes of the whole frame from knot k0_ + k in direction dir, tabulated on first use.
  const Node* Frame(int k, double dir) {
    std::vector<Node>& tab = dir > 0 ? fwd_ : bwd_;
    char& have = (dir > 0 ? have_fwd_ : have_bwd_)[k];
    if (!have) {
      for (int i = 0; i < kStages; ++i) tab[k * kStages + i] = At(t0_ + (k0_ + k) * dt_ + dir * kC[i] * dt_);
      have = 1;
    }
    return &tab[k * kStages];
  }
  // x from t to t_end (either direction), every step ending at a knot, t_end or both.
  void Integrate(double t, double* x, double t_end) {
    const double dir = t_end >= t ? 1.0 : -1.0;
    while (dir * (t_end - t) > 1e-12) {
      const double kf = (t - t0_) / dt_;
      const double kr = std::round(kf);
      const bool at_knot = std::abs(kf - kr) < 1e-9;
      const double knot = dir > 0 ? t0_ + dt_ * (std::floor(kf + 1e-9) + 1.0)
                                  : t0_ + dt_ * (std::ceil(kf - 1e-9) - 1.0);
      const int k = static_cast<int>(kr) - k0_;
      const bool tabulated = at_knot && dir * (t_end - knot) >= -1e-12 && k >= 0 &&
                             (k + 1) * kStages <= static_cast<int>(fwd_.size());
      if (tabulated) {
        Step(dir * dt_, x, Frame(k, dir));
        t = knot;
      } else {
        const double te = dir > 0 ? std::min(knot, t_end) : std::max(knot, t_end);
        PartialStep(t, te - t, x);
        t = te;
      }
    }
  }

  const SwingReference& ref_;
  const double h33_, m_, mg_, t0_, dt_;
  int k0_ = 0;
  std::vector<Node> fwd_, bwd_;  // per knot k0_ + j: stages of the frame after it (fwd) and before it (bwd)
  std::vector<char> have_fwd_, have_bwd_;
  bool with_abs_ = false;  // integrate |e| too (Track only)
  std::vector<Segment> segments_;
};

}  // namespace

void ProsthesisParams::Validate() const {
  CheckRange("mass_kg", mass_kg, kProsthesisMassRange_kg, "kg");
  CheckRange("length_m", length_m, kProsthesisLengthRange_m, "m");
  if (!(std::isfinite(com_from_knee_m) && com_from_knee_m > 0 && com_from_knee_m <= length_m))
    throw InputError("com_from_knee_m", FormatNumber(com_from_knee_m) + " m is out of range; allowed (0, length_m = " +
                                            FormatNumber(length_m) + "] m (the centre of mass lies on the shank)");
  CheckRange("inertia_kgm2", inertia_kgm2, kProsthesisInertiaRange_kgm2, "kg m^2");
}

double EquivalentPendulumLength(const ProsthesisParams& p) {
  return (p.inertia_kgm2 + p.mass_kg * p.com_from_knee_m * p.com_from_knee_m) / (p.mass_kg * p.com_from_knee_m);
}

ProsthesisParams PendulumOfLength(double length_m) {
  ProsthesisParams p;
  p.mass_kg = 1.0;
  p.com_from_knee_m = 0.5 * length_m;
  p.inertia_kgm2 = 0.25 * length_m * length_m;
  p.length_m = std::max(p.length_m, p.com_from_knee_m);
  return p;
}

void InertialOptions::Validate() const {
  CheckRange("abs_tol", abs_tol, 0.0, 1e-3, "", true);
  CheckRange("rel_tol", rel_tol, 0.0, 1e-3, "", true);
  CheckRange("search_tol", search_tol, 0.0, 1e-3, "", true);
  if (grid_points < 3 || grid_points > 1000)
    throw InputError("grid_points", std::to_string(grid_points) + " is out of range; allowed [3, 1000]");
  if (brent_bits < 4 || brent_bits > 52)
    throw InputError("brent_bits", std::to_string(brent_bits) + " is out of range; allowed [4, 52]");
  if (brent_max_iter < 1 || brent_max_iter > 1000)
    throw InputError("brent_max_iter", std::to_string(brent_max_iter) + " is out of range; allowed [1, 1000]");
}

double CalcKneeAcceleration(const IntactState& s, double q3, double q3_dot, double l1_m, double l2_m,
                            const ProsthesisParams& p, double tau_Nm) {
  (void)q3_dot;  // Eq. (19) has no q3_dot term besides the damping, which is not included here
  const double h33 = p.h33_kgm2();
  const double m3lg3 = p.mass_kg * p.com_from_knee_m;
  const double h32 = h33 + m3lg3 * l2_m * std::cos(q3);
  const double h31 = h32 + m3lg3 * l1_m * std::cos(s.q2 + q3);
  const double w12 = s.q1_dot + s.q2_dot;
  const double rest = h31 * s.q1_ddot + h32 * s.q2_ddot +
                      m3lg3 * (l1_m * std::sin(s.q2 + q3) * s.q1_dot * s.q1_dot + l2_m * std::sin(q3) * w12 * w12) +
                      m3lg3 * kGravity_m_s2 * std::cos(s.q1 + s.q2 + q3);
  return (tau_Nm - rest) / h33;
}

// ---------------------------------------------------------------------------------------------

QuinticHermite::QuinticHermite(double t0_s, double dt_s, const double* q, const double* qd, const double* qdd, int n)
    : t0_(t0_s), dt_(dt_s), inv_dt_(1.0 / dt_s) {
  if (n < 2 || !(dt_s > 0)) throw std::invalid_argument("QuinticHermite: needs n >= 2 samples and dt > 0");
  coef_.resize(n - 1);
  const double h = dt_s;
  for (int k = 0; k + 1 < n; ++k) {
    const double p0 = q[k], v0 = qd[k], a0 = qdd[k], p1 = q[k + 1], v1 = qd[k + 1], a1 = qdd[k + 1];
    // With X = c3 h^3, Y = c4 h^4, Z = c5 h^5: X + Y + Z = D, 3X + 4Y + 5Z = E h, 6X + 12Y + 20Z = F h^2.
    const double D = p1 - p0 - v0 * h - 0.5 * a0 * h * h;
    const double E = v1 - v0 - a0 * h;
    const double F = a1 - a0;
    const double Z = 0.5 * (F * h * h - 6.0 * E * h + 12.0 * D);
    const double Y = 7.0 * E * h - 15.0 * D - F * h * h;
    const double X = D - Y - Z;
    coef_[k] = {p0, v0, 0.5 * a0, X / (h * h * h), Y / (h * h * h * h), Z / (h * h * h * h * h)};
  }
}

int QuinticHermite::Interval(double t, double& tau) const {
  const double x = (t - t0_) * inv_dt_;
  const int last = static_cast<int>(coef_.size()) - 1;
  int k = x <= 0 ? 0 : static_cast<int>(x);
  if (k > last) k = last;
  tau = t - (t0_ + k * dt_);
  return k;
}

double QuinticHermite::Value(double t) const {
  double tau;
  const auto& c = coef_[Interval(t, tau)];
  return c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
}

void QuinticHermite::Eval(double t, double& q, double& q_dot, double& q_ddot) const {
  double tau;
  const auto& c = coef_[Interval(t, tau)];
  q = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
  q_dot = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])));
  q_ddot = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]));
}

IntactState SwingReference::Intact(double t) const {
  IntactState s;
  q1.Eval(t, s.q1, s.q1_dot, s.q1_ddot);
  q2.Eval(t, s.q2, s.q2_dot, s.q2_ddot);
  return s;
}

void SwingReference::KneeRef(double t, double& q, double& q_dot) const {
  double a;
  q3.Eval(t, q, q_dot, a);
}

// ---------------------------------------------------------------------------------------------

SwingReference MakeSwingReference(const JointStates& js, const Swing& sw, double l1_m, double l2_m,
                                  const std::string& trial_id, int swing_index) {
  const std::string what = "swing " + std::to_string(swing_index) + (trial_id.empty() ? "" : " of " + trial_id);
  if (!(std::isfinite(l1_m) && l1_m > 0.2 && l1_m < 2.0))
    throw InputError("l1_m",
                     what + ": stance leg length " + FormatNumber(l1_m) + " m is not usable; allowed (0.2, 2) m");
  if (!(std::isfinite(l2_m) && l2_m > 0.1 && l2_m < 1.0))
    throw InputError("l2_m", what + ": thigh length " + FormatNumber(l2_m) + " m is not usable; allowed (0.1, 1) m");
  const int n = js.NumFrames();
  const int first = sw.first_frame, last = sw.last_frame;
  if (first < 0 || last >= n || last - first + 1 < kMinSwingFrames)
    throw InputError("swing", what + ": " + std::to_string(std::max(0, last - first + 1)) +
                                  " frames inside the swing; at least " + std::to_string(kMinSwingFrames) +
                                  " are needed");
  const int k0 = std::max(0, first - 1), k1 = std::min(n - 1, last + 1);
  const int m = k1 - k0 + 1;
  const double dt = (js.t_s[k1] - js.t_s[k0]) / (m - 1);
  for (int k = k0; k <= k1; ++k) {
    for (const auto* v :
         {&js.q1, &js.q1_dot, &js.q1_ddot, &js.q2, &js.q2_dot, &js.q2_ddot, &js.q3, &js.q3_dot, &js.q3_ddot})
      if (static_cast<int>(v->size()) != n || !std::isfinite((*v)[k]))
        throw InputError("swing",
                         what + ": joint states are missing or not finite at t = " + FormatNumber(js.t_s[k]) + " s");
    if (k > k0 && std::abs(js.t_s[k] - js.t_s[k - 1] - dt) > 1e-6 * dt)
      throw InputError("swing", what + ": frames are not uniformly sampled near t = " + FormatNumber(js.t_s[k]) + " s");
  }
  if (!(dt > 0)) throw InputError("swing", what + ": frame times do not increase");

  SwingReference r;
  r.trial_id = trial_id;
  r.swing_index = swing_index;
  r.first_frame = first;
  r.last_frame = last;
  r.l1_m = l1_m;
  r.l2_m = l2_m;
  const double t0 = js.t_s[k0];
  r.q1 = QuinticHermite(t0, dt, &js.q1[k0], &js.q1_dot[k0], &js.q1_ddot[k0], m);
  r.q2 = QuinticHermite(t0, dt, &js.q2[k0], &js.q2_dot[k0], &js.q2_ddot[k0], m);
  r.q3 = QuinticHermite(t0, dt, &js.q3[k0], &js.q3_dot[k0], &js.q3_ddot[k0], m);
  r.toe_off_s = std::clamp(std::isfinite(sw.toe_off_s) ? sw.toe_off_s : js.t_s[first], js.t_s[k0], js.t_s[k1]);
  r.heel_contact_s = std::clamp(std::isfinite(sw.heel_contact_s) ? sw.heel_contact_s : js.t_s[last], js.t_s[k0],
                                js.t_s[k1]);
  for (int k = first; k <= last; ++k) r.frame_t_s.push_back(js.t_s[k]);

  // t1: maximum flexion, an interior minimum of q3 clearly below both ends of the swing.
  const double* q3 = js.q3.data();
  const int kf = ArgExtreme(q3, first, last, +1.0);
  const double depth = std::min(q3[first], q3[last]) - q3[kf];
  if (kf == first || kf == last || !(depth >= kMinFlexionDepth_rad))
    throw InputError("swing", what + ": no knee flexion peak inside the swing (q3 from " + FormatNumber(q3[first]) +
                                  " to " + FormatNumber(q3[last]) + " rad, minimum " + FormatNumber(q3[kf]) +
                                  " rad at t = " + FormatNumber(js.t_s[kf]) +
                                  " s; the minimum must lie inside the swing, at least " +
                                  FormatNumber(kMinFlexionDepth_rad) + " rad below both ends)");
  const int bits = 30;
  {
    const double a = std::max(r.toe_off_s, js.t_s[kf - 1]), b = std::min(r.heel_contact_s, js.t_s[kf + 1]);
    r.t1_s = boost::math::tools::brent_find_minima([&](double t) { return r.q3.Value(t); }, a, b, bits).first;
  }
  // t2: maximum extension velocity after t1.
  const int ke = ArgExtreme(js.q3_dot.data(), kf + 1, last, -1.0);
  {
    const double a = std::max(r.t1_s, js.t_s[ke - 1]),
                 b = std::min(r.heel_contact_s, js.t_s[ke + 1 <= k1 ? ke + 1 : ke]);
    auto neg_speed = [&](double t) {
      double q, qd, qdd;
      r.q3.Eval(t, q, qd, qdd);
      return -qd;
    };
    r.t2_s = boost::math::tools::brent_find_minima(neg_speed, a, b, bits).first;
    if (!(-neg_speed(r.t2_s) >= kMinExtensionSpeed_rad_s) || !(r.t2_s > r.t1_s))
      throw InputError("swing", what + ": the knee does not extend after its flexion peak (maximum q3_dot " +
                                    FormatNumber(-neg_speed(r.t2_s)) + " rad/s; at least " +
                                    FormatNumber(kMinExtensionSpeed_rad_s) + " rad/s is needed)");
  }
  return r;
}

SwingReference MakeSwingReference(const ProcessedTrial& t, int swing_index) {
  const SwingWindow w = MakeSwingWindow(t, swing_index);
  SwingReference r = MakeSwingReference(t.states, t.swings[swing_index], t.lengths.l1_m, t.lengths.l2_m, t.trial.id,
                                        swing_index);
  r.subject = w.subject;
  r.condition = w.condition;
  r.cadence_spm = w.cadence_spm;
  return r;
}

// ---------------------------------------------------------------------------------------------

double CalcViaPointCost(const SwingReference& ref, const ProsthesisParams& p, double t_q, const InertialOptions& opt) {
  OdeState x{};
  ref.KneeRef(t_q, x[0], x[1]);
  double g1 = 0, g2 = 0;  // signed integrals of e^2 from t_q to t1 and t2
  if (t_q <= ref.t1_s) {
    const double stops[2] = {ref.t1_s, ref.t2_s};
    IntegrateLeg(MakeOde(ref, p, t_q, +1, false), x, stops, 2, opt,
                 [&](int i, const OdeState& s) { (i == 0 ? g1 : g2) = s[2]; });
  } else if (t_q >= ref.t2_s) {
    const double stops[2] = {ref.t2_s, ref.t1_s};
    IntegrateLeg(MakeOde(ref, p, t_q, -1, false), x, stops, 2, opt,
                 [&](int i, const OdeState& s) { (i == 0 ? g2 : g1) = s[2]; });
  } else {
    IntegrateLeg(MakeOde(ref, p, t_q, -1, false), x, &ref.t1_s, 1, opt, [&](int, const OdeState& s) { g1 = s[2]; });
    IntegrateLeg(MakeOde(ref, p, t_q, +1, false), x, &ref.t2_s, 1, opt, [&](int, const OdeState& s) { g2 = s[2]; });
  }
  return g2 - g1;
}

namespace {

// Samples of the via-point solution at the given times (tags: what each stop is).
struct Stop {
  double t_s;
  int tag;
};

// Integrates the via-point solution from (t_via, x_via) to every stop on both sides.
template <class OnStop>
void IntegrateBothWays(const SwingReference& ref, const ProsthesisParams& p, double t_via, const OdeState& x_via,
                       std::vector<Stop> stops, bool with_abs, const InertialOptions& opt, OnStop&& on_stop) {
  std::vector<Stop> before, after;
  for (const Stop& s : stops) {
    if (s.t_s < t_via) before.push_back(s);
    else if (s.t_s > t_via) after.push_back(s);
    else on_stop(s.tag, x_via);
  }
  std::sort(before.begin(), before.end(), [](const Stop& a, const Stop& b) { return a.t_s > b.t_s; });
  std::sort(after.begin(), after.end(), [](const Stop& a, const Stop& b) { return a.t_s < b.t_s; });
  for (auto* leg : {&before, &after}) {
    if (leg->empty()) continue;
    std::vector<double> times(leg->size());
    for (size_t i = 0; i < leg->size(); ++i) times[i] = (*leg)[i].t_s;
    IntegrateLeg(MakeOde(ref, p, t_via, leg == &before ? -1.0 : 1.0, with_abs), x_via, times.data(),
                 static_cast<int>(times.size()), opt, [&](int i, const OdeState& x) { on_stop((*leg)[i].tag, x); });
  }
}

}  // namespace

namespace {

// What both finishes start from: the swing's window, the refined minima sorted best first, and
// T_Q the best of them.
InertialMotion StartInertialMotion(const SwingReference& ref, std::vector<CostMinimum> minima, int evaluations) {
  InertialMotion im;
  im.window() = ref.window();
  im.local_minima = std::move(minima);
  im.num_cost_evaluations = evaluations;
  std::sort(im.local_minima.begin(), im.local_minima.end(),
            [](const CostMinimum& x, const CostMinimum& y) { return x.cost_rad2s < y.cost_rad2s; });
  im.t_q_s = im.local_minima.front().t_q_s;
  return im;
}

// The mean |e| of each phase (Eq. (6)) from the integral of |e| at toe-off, t1, t2, heel contact.
void SetPhaseErrors(const SwingReference& ref, const double (&g_abs)[4], InertialMotion& im) {
  auto mean_abs = [&](int i, int j, double ta, double tb) { return tb > ta ? (g_abs[j] - g_abs[i]) / (tb - ta) : 0.0; };
  im.phase_error.initial_rad = mean_abs(0, 1, ref.toe_off_s, ref.t1_s);
  im.phase_error.mid_rad = mean_abs(1, 2, ref.t1_s, ref.t2_s);
  im.phase_error.terminal_rad = mean_abs(2, 3, ref.t2_s, ref.heel_contact_s);
}

// Sorts the refined minima (best first), takes T_Q, and solves the motion over the whole swing at
// the full tolerance, with the integrals of |e| for Eq. (6).
InertialMotion FinishInertialMotion(const SwingReference& ref, const ProsthesisParams& p, const InertialOptions& opt,
                                    std::vector<CostMinimum> minima, int evaluations) {
  InertialMotion im = StartInertialMotion(ref, std::move(minima), evaluations);
  // J(T_Q) at the full tolerance.
  if (opt.search_tol != opt.abs_tol || opt.search_tol != opt.rel_tol) {
    im.local_minima.front().cost_rad2s = CalcViaPointCost(ref, p, im.t_q_s, opt);
    ++im.num_cost_evaluations;
  }
  im.cost_rad2s = im.local_minima.front().cost_rad2s;
  enum Tag { kToeOff = -1, kT1 = -2, kT2 = -3, kHeelContact = -4 };
  std::vector<Stop> stops = {
      {ref.toe_off_s, kToeOff}, {ref.t1_s, kT1}, {ref.t2_s, kT2}, {ref.heel_contact_s, kHeelContact}};
  const int nf = static_cast<int>(ref.frame_t_s.size());
  for (int k = 0; k < nf; ++k) stops.push_back({ref.frame_t_s[k], k});
  im.t_s = ref.frame_t_s;
  im.q3_rad.assign(nf, kNaN);
  im.q3_dot_rad_s.assign(nf, kNaN);
  double g_abs[4] = {0, 0, 0, 0}, g_sq[4] = {0, 0, 0, 0};
  OdeState x_via{};
  ref.KneeRef(im.t_q_s, x_via[0], x_via[1]);
  IntegrateBothWays(ref, p, im.t_q_s, x_via, stops, true, opt, [&](int tag, const OdeState& x) {
    if (tag >= 0) {
      im.q3_rad[tag] = x[0];
      im.q3_dot_rad_s[tag] = x[1];
    } else {
      g_abs[-tag - 1] = x[3];
      g_sq[-tag - 1] = x[2];
      if (tag == kToeOff) {
        im.q3_toe_off_rad = x[0];
        im.q3_dot_toe_off_rad_s = x[1];
      }
    }
  });
  SetPhaseErrors(ref, g_abs, im);
  (void)g_sq;
  return im;
}

// FinishInertialMotion for the warm search: the same outputs from the fixed-step integration of
// FrameStepCost::Track (J(T_Q) from its integral of e^2 between t1 and t2, no separate evaluation).
InertialMotion FinishInertialMotionNear(const SwingReference& ref, FrameStepCost& stepper,
                                        std::vector<CostMinimum> minima, int evaluations) {
  InertialMotion im = StartInertialMotion(ref, std::move(minima), evaluations);
  enum Tag { kToeOff = -1, kT1 = -2, kT2 = -3, kHeelContact = -4 };
  std::vector<Stop> before, after;
  auto add = [&](double t, int tag) { (t < im.t_q_s ? before : after).push_back({t, tag}); };
  add(ref.toe_off_s, kToeOff), add(ref.t1_s, kT1), add(ref.t2_s, kT2), add(ref.heel_contact_s, kHeelContact);
  const int nf = static_cast<int>(ref.frame_t_s.size());
  for (int k = 0; k < nf; ++k) add(ref.frame_t_s[k], k);
  std::sort(before.begin(), before.end(), [](const Stop& a, const Stop& b) { return a.t_s > b.t_s; });
  std::sort(after.begin(), after.end(), [](const Stop& a, const Stop& b) { return a.t_s < b.t_s; });
  im.t_s = ref.frame_t_s;
  im.q3_rad.assign(nf, kNaN);
  im.q3_dot_rad_s.assign(nf, kNaN);
  double g_abs[4] = {0, 0, 0, 0}, g_sq[4] = {0, 0, 0, 0};
  double x_via[4] = {0, 0, 0, 0};
  ref.KneeRef(im.t_q_s, x_via[0], x_via[1]);
  for (const auto* leg : {&before, &after}) {
    double x[4] = {x_via[0], x_via[1], 0, 0}, t = im.t_q_s;
    for (const Stop& st : *leg) {
      stepper.Track(t, x, st.t_s);
      t = st.t_s;
      if (!std::isfinite(x[0]) || !std::isfinite(x[1]))
        throw std::runtime_error("inertial motion of " + ref.trial_id +
                                 ": the knee state is not finite at t = " + FormatNumber(t) + " s");
      if (st.tag >= 0) {
        im.q3_rad[st.tag] = x[0];
        im.q3_dot_rad_s[st.tag] = x[1];
      } else {
        g_sq[-st.tag - 1] = x[2];
        g_abs[-st.tag - 1] = x[3];
        if (st.tag == kToeOff) im.q3_toe_off_rad = x[0], im.q3_dot_toe_off_rad_s = x[1];
      }
    }
  }
  im.local_minima.front().cost_rad2s = im.cost_rad2s = g_sq[2] - g_sq[1];
  SetPhaseErrors(ref, g_abs, im);
  return im;
}

}  // namespace

InertialMotion CalcInertialMotion(const SwingReference& ref, const ProsthesisParams& p, const InertialOptions& opt) {
  p.Validate();
  opt.Validate();
  // Eq. (5): coarse grid, then Brent on every local minimum of the grid, at the search tolerance.
  const double a = opt.search_whole_swing ? ref.toe_off_s : ref.t1_s;
  const double b = opt.search_whole_swing ? ref.heel_contact_s : ref.t2_s;
  const int n = opt.grid_points;
  InertialOptions sopt = opt;
  sopt.abs_tol = sopt.rel_tol = opt.search_tol;
  std::vector<double> grid_t(n), grid_j(n);
  for (int i = 0; i < n; ++i) {
    grid_t[i] = a + (b - a) * i / (n - 1);
    grid_j[i] = CalcViaPointCost(ref, p, grid_t[i], sopt);
  }
  int evaluations = n;
  std::vector<CostMinimum> minima;
  for (int i = 0; i < n; ++i) {
    const bool left_ok = i == 0 || grid_j[i] < grid_j[i - 1];
    const bool right_ok = i == n - 1 || grid_j[i] <= grid_j[i + 1];
    if (!left_ok || !right_ok) continue;
    // Offsets u = t_Q - a keep Brent's relative tolerance meaningful.
    const double lo = grid_t[std::max(0, i - 1)] - a, hi = grid_t[std::min(n - 1, i + 1)] - a;
    std::uintmax_t iters = static_cast<std::uintmax_t>(opt.brent_max_iter);
    auto f = [&](double u) { return CalcViaPointCost(ref, p, a + u, sopt); };
    const auto best = boost::math::tools::brent_find_minima(f, lo, hi, opt.brent_bits, iters);
    evaluations += static_cast<int>(iters);
    CostMinimum cm{a + best.first, best.second};
    if (grid_j[i] < cm.cost_rad2s) cm = {grid_t[i], grid_j[i]};  // a minimum at the end of the range
    minima.push_back(cm);
  }
  return FinishInertialMotion(ref, p, opt, std::move(minima), evaluations);
}

InertialMotion CalcInertialMotionNear(const SwingReference& ref, const ProsthesisParams& p, const InertialOptions& opt,
                                      const std::vector<CostMinimum>& seeds) {
  p.Validate();
  opt.Validate();
  const double a = opt.search_whole_swing ? ref.toe_off_s : ref.t1_s;
  const double b = opt.search_whole_swing ? ref.heel_contact_s : ref.t2_s;
  const double spacing = (b - a) / (opt.grid_points - 1);
  FrameStepCost cost(ref, p);  // J at fixed frame steps (more accurate here than the adaptive search_tol)
  std::vector<CostMinimum> minima;
  int evaluations = 0;
  for (const CostMinimum& seed : seeds) {
    // Brent within one grid spacing of the seed (inside the search range): the bracket the cold
    // search would refine, had its grid found the minimum there.
    const double lo = std::max(a, seed.t_q_s - spacing) - a, hi = std::min(b, seed.t_q_s + spacing) - a;
    std::uintmax_t iters = static_cast<std::uintmax_t>(opt.brent_max_iter);
    auto f = [&](double u) { return cost(a + u); };
    const auto best = boost::math::tools::brent_find_minima(f, lo, hi, opt.brent_bits, iters);
    evaluations += static_cast<int>(iters);
    // A minimum that moved to the bracket's edge may have left it: search cold instead (unless the
    // edge is the end of the search range, where the cold search would stop too).
    const double edge = 1e-3 * spacing;
    const bool at_lo = best.first - lo < edge && lo > 0, at_hi = hi - best.first < edge && a + hi < b;
    if (at_lo || at_hi) return CalcInertialMotion(ref, p, opt);
    minima.push_back({a + best.first, best.second});
  }
  if (minima.empty()) return CalcInertialMotion(ref, p, opt);
  return FinishInertialMotionNear(ref, cost, std::move(minima), evaluations);
}

KneeTrajectory CalcInertialTrajectory(const SwingReference& ref, const ProsthesisParams& p, double t_via_s,
                                      double q3_via_rad, double q3_dot_via_rad_s, const std::vector<double>& times_s,
                                      const InertialOptions& opt) {
  p.Validate();
  opt.Validate();
  const double lo = ref.q1.t0_s() - 1e-9, hi = ref.q1.t_end_s() + 1e-9;
  for (double t : times_s)
    if (!(t >= lo && t <= hi))
      throw InputError("times_s", FormatNumber(t) + " s is outside the reference motion [" + FormatNumber(lo) + ", " +
                                      FormatNumber(hi) + "] s");
  if (!(t_via_s >= lo && t_via_s <= hi))
    throw InputError("t_via_s", FormatNumber(t_via_s) + " s is outside the reference motion [" + FormatNumber(lo) +
                                    ", " + FormatNumber(hi) + "] s");
  KneeTrajectory tr;
  tr.t_s = times_s;
  tr.q3_rad.assign(times_s.size(), kNaN);
  tr.q3_dot_rad_s.assign(times_s.size(), kNaN);
  std::vector<Stop> stops;
  for (size_t i = 0; i < times_s.size(); ++i) stops.push_back({times_s[i], static_cast<int>(i)});
  const OdeState x_via{q3_via_rad, q3_dot_via_rad_s, 0.0, 0.0};
  IntegrateBothWays(ref, p, t_via_s, x_via, stops, false, opt, [&](int i, const OdeState& x) {
    tr.q3_rad[i] = x[0];
    tr.q3_dot_rad_s[i] = x[1];
  });
  return tr;
}

}  // namespace kneesim
