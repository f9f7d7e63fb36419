// Debian's Simbody 3.7 libraries are built without NDEBUG, and some of the State's bookkeeping
// classes in its headers (StateImpl.h: CacheEntryInfo) have members only without NDEBUG. Code that
// includes Simbody must see the same layout, or the inline State functions it instantiates crash
// (in realizeTopology). Hence NDEBUG is off in this file, the only one that includes Simbody.
#ifdef NDEBUG
#undef NDEBUG
#endif
#include <Simbody.h>

#include "physics/swing_model.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <list>
#include <utility>

#include "core/error.h"

namespace kneesim {
namespace {

using SimTK::MobilizedBody;
using SimTK::Real;
using SimTK::State;
using SimTK::Vec3;

// The slope of Eq. (20)'s sigmoid at full extension, 1/rad.
constexpr double kDampingSharpness_per_rad = 300.0;

// Mass of each of the two point masses that stand for link 3: M >= S^2 / (2 J) is needed
// (S = m3 lg3, J = I3 + m3 lg3^2), and S^2 / J <= m3 <= 20 kg for every allowed prosthesis.
constexpr double kPointMass_kg = 10.0;

// Per-run values, held in the State.
struct RunContext {
  const SwingInputs* in = nullptr;
  const KneeTarget* target = nullptr;  // null: applied_torque_Nm instead of Eq. (21)
  double applied_torque_Nm = 0;
  KneeGains gains;
  double lock_angle = kTwoPi;
  bool lock = true;
  double mass_a_m = 0, mass_b_m = 0;  // point mass positions along link 3 from the knee
  long run_id = 0;                     // a new one for every run (see PrescribedAngles)
};

// The model's q1 and q2 (with first and second derivatives, cosines and sines) of run run_id at
// time t_s, which the Motions ask for 9 times per realization: a cache entry of the State that
// the first of them fills at a new run or time. It belongs to Instance stage because Simbody
// evaluates the Motions while it realizes Time, before a Time-stage entry of the force subsystem
// may be read.
struct PrescribedAngles {
  long run_id = -1;
  double t_s = kNaN;
  double q1 = 0, q1_dot = 0, q1_ddot = 0, c1 = 1, s1 = 0;
  double q2 = 0, q2_dot = 0, q2_ddot = 0, c2 = 1, s2 = 0;
};

// Indices into the State, filled in while the System's topology is realized.
struct Handles {
  SimTK::SubsystemIndex forces_ss;
  mutable SimTK::DiscreteVariableIndex ctx_dv;
  mutable SimTK::CacheEntryIndex angles_ce;
  mutable SimTK::ZIndex work_z;
  // The angles of the State's run at its time (allocated as a Value<PrescribedAngles>).
  const PrescribedAngles& Angles(const State& s, const RunContext& c) const {
    PrescribedAngles& a = static_cast<SimTK::Value<PrescribedAngles>&>(s.updCacheEntry(forces_ss, angles_ce)).upd();
    const double t = s.getTime();
    if (a.run_id != c.run_id || !(a.t_s == t)) {
      a.run_id = c.run_id, a.t_s = t;
      c.in->model_q1.Eval(t, a.q1, a.q1_dot, a.q1_ddot);
      c.in->model_q2.Eval(t, a.q2, a.q2_dot, a.q2_ddot);
      a.c1 = std::cos(a.q1), a.s1 = std::sin(a.q1), a.c2 = std::cos(a.q2), a.s2 = std::sin(a.q2);
    }
    return a;
  }
  // The variable is allocated as a Value<RunContext> below, so a static cast is safe (Simbody's
  // own downcast is a dynamic_cast in this NDEBUG-less build, evaluated ~20 times per realization).
  const RunContext& Ctx(const State& s) const {
    return static_cast<const SimTK::Value<RunContext>&>(s.getDiscreteVariable(forces_ss, ctx_dv)).get();
  }
};

// Positions of two equal point masses M on the shank axis with first moment S and second moment J
// about the knee: a + b = S / M, a^2 + b^2 = J / M.
std::pair<double, double> PointMassPositions(const ProsthesisParams& p) {
  const double S = p.mass_kg * p.com_from_knee_m, J = p.h33_kgm2();
  const double u = S / kPointMass_kg, w = J / kPointMass_kg;
  const double r = std::sqrt(std::max(0.0, 2.0 * w - u * u));
  return {0.5 * (u + r), 0.5 * (u - r)};
}

enum class Which { kLink1, kThigh, kTrunk, kMassA, kMassB };

// Prescribed motion of one mobilizer from the run's SwingInputs (exact derivatives of the
// quintic Hermite interpolants).
class Prescribed : public SimTK::Motion::Custom::Implementation {
 public:
  Prescribed(const Handles* h, Which w) : h_(h), w_(w) {}
  Implementation* clone() const override { return new Prescribed(*this); }
  SimTK::Motion::Level getLevel(const State&) const override { return SimTK::Motion::Position; }
  void calcPrescribedPosition(const State& s, int nq, Real* q) const override { Eval(s, 0, nq, q); }
  void calcPrescribedPositionDot(const State& s, int nq, Real* q) const override { Eval(s, 1, nq, q); }
  void calcPrescribedPositionDotDot(const State& s, int nq, Real* q) const override { Eval(s, 2, nq, q); }

 private:
  void Eval(const State& s, int order, int nq, Real* out) const {
    const RunContext& c = h_->Ctx(s);
    for (int i = 0; i < nq; ++i) out[i] = 0;
    if (!c.in) return;
    switch (w_) {
      case Which::kMassA:
        if (order == 0) out[0] = c.mass_a_m;
        return;
      case Which::kMassB:
        if (order == 0) out[0] = c.mass_b_m;
        return;
      default:
        break;
    }
    const PrescribedAngles& a = h_->Angles(s, c);
    const bool thigh = w_ == Which::kThigh;
    const double q = thigh ? a.q2 : a.q1, qd = thigh ? a.q2_dot : a.q1_dot, qdd = thigh ? a.q2_ddot : a.q1_ddot;
    if (w_ == Which::kTrunk) {  // absolute angle pi/2: relative to link 1, pi/2 - q1
      out[0] = order == 0 ? kPi / 2 - q : order == 1 ? -qd : -qdd;
      return;
    }
    // Planar mobilizers: [angle, x, y] of the child frame in the parent frame.
    const StanceChain& ch = c.in->chain;
    const double r = thigh ? ch.l2_m : ch.l1_m;
    const double roll = thigh ? 0.0 : ch.rocker_radius_m;
    const double cq = thigh ? a.c2 : a.c1, sq = thigh ? a.s2 : a.s1;
    if (order == 0) {
      out[0] = q;
      out[1] = (w_ == Which::kThigh ? 0.0 : ch.pivot_x0_m - roll * (q - kPi / 2)) + r * cq;
      out[2] = roll + r * sq;
    } else if (order == 1) {
      out[0] = qd;
      out[1] = -roll * qd - r * sq * qd;
      out[2] = r * cq * qd;
    } else {
      out[0] = qdd;
      out[1] = -roll * qdd - r * (cq * qd * qd + sq * qdd);
      out[2] = r * (-sq * qd * qd + cq * qdd);
    }
  }
  const Handles* h_;
  Which w_;
};

// tau (Eq. (21)) at a state; 0 when locked or without a run.
double ActuatorTorque(const RunContext& c, const State& s, const MobilizedBody& knee) {
  if (!c.in || knee.isLocked(s)) return 0.0;
  if (!c.target) return c.applied_torque_Nm;
  double q3d, q3d_dot;
  c.target->Eval(s.getTime(), q3d, q3d_dot);
  return CalcKneeTorque(c.gains, knee.getOneQ(s, 0), knee.getOneU(s, 0), q3d, q3d_dot);
}

// The knee actuator: Eq. (21) plus the damping of Eq. (20) on the knee mobility; also integrates
// the actuator's positive and negative work as two auxiliary states.
class KneeActuator : public SimTK::Force::Custom::Implementation {
 public:
  KneeActuator(const SimTK::GeneralForceSubsystem& forces, Handles* h, const MobilizedBody& knee)
      : forces_(forces), h_(h), knee_(knee) {}
  void realizeTopology(State& s) const override {
    h_->forces_ss = forces_.getMySubsystemIndex();
    // Time: nothing realized at Instance depends on the run's values, so a new run costs no
    // Instance realization.
    h_->ctx_dv = forces_.allocateDiscreteVariable(s, SimTK::Stage::Time, new SimTK::Value<RunContext>());
    h_->angles_ce = forces_.allocateCacheEntry(s, SimTK::Stage::Instance, new SimTK::Value<PrescribedAngles>());
    h_->work_z = forces_.allocateZ(s, SimTK::Vector(2, 0.0));
  }
  void calcForce(const State& s, SimTK::Vector_<SimTK::SpatialVec>&, SimTK::Vector_<Vec3>&,
                 SimTK::Vector& mobility_forces) const override {
    const RunContext& c = h_->Ctx(s);
    if (!c.in || knee_.isLocked(s)) return;
    const double f = ActuatorTorque(c, s, knee_) + CalcDampingTorque(knee_.getOneQ(s, 0), knee_.getOneU(s, 0), c.gains.kf_Nms_per_rad);
    knee_.applyOneMobilityForce(s, 0, f, mobility_forces);
  }
  Real calcPotentialEnergy(const State&) const override { return 0; }
  void realizeAcceleration(const State& s) const override {
    const RunContext& c = h_->Ctx(s);
    const double p = ActuatorTorque(c, s, knee_) * knee_.getOneU(s, 0);
    SimTK::Vector& zdot = forces_.updZDot(s);
    zdot[h_->work_z] = std::max(p, 0.0);
    zdot[h_->work_z + 1] = std::min(p, 0.0);
  }

 private:
  const SimTK::GeneralForceSubsystem& forces_;
  Handles* h_;
  MobilizedBody knee_;
};

SimTK::Body::Rigid SegmentBody(double mass_kg, double com_x_m, double inertia_kgm2) {
  // Planar: only Izz matters; Iyy = Izz and a small Ixx keep the inertia physical.
  const double i = std::max(inertia_kgm2, 1e-6);
  const SimTK::Inertia central(0.01 * i, i, i);
  return SimTK::Body::Rigid(SimTK::MassProperties(mass_kg, Vec3(com_x_m, 0, 0), central.shiftFromMassCenter(Vec3(com_x_m, 0, 0), mass_kg)));
}

// ---- The knee's integrator -------------------------------------------------------------------------
//
// Only the knee is free; q1, q2, the trunk and the point masses follow their Motions, which
// Simbody evaluates at every realization. The integrator advances x = (q3, q3_dot, positive work,
// negative work) with x' = (q3_dot, Simbody's knee acceleration, the actuator's two power
// integrands), each right-hand side one realization of the System to Acceleration (about 10 us
// with Debian's debug-checked Simbody: the realizations are the whole cost, see physics/README.md).
//
// The inputs are quintic Hermite interpolants on the trial's frame grid (knots t_k = t0 + k dt),
// C2 at the knots: the right-hand side holds q1'' and q2'', so its time derivative jumps at every
// knot, and a step across a knot loses the order of any Runge-Kutta method. Steps therefore never
// cross a knot, and between knots, where the right-hand side is smooth, the integrator takes one
// of two steps:
//  - Adams-Bashforth-Moulton of order 3 over one whole frame in PEC mode (predict with AB3 from
//    the right-hand sides at the last three knots, one realization at the predicted state, correct
//    with AM3; order 2 for the first frame with only two knots behind): one realization per frame.
//    Milne's estimate (yc - yp) / 10 of the local error must stay within the accuracy, else the
//    frame is redone with Dormand-Prince.
//  - Dormand-Prince 5(4) with its continuous extension and Hairer's PI step control (6
//    realizations per step, adaptive): from toe-off up to the second knot (the history), over
//    frames where the interpolated inputs wiggle between the knots (see RoughFrames: the knots
//    would not show it; only degenerate stance fits do this), within kLockZone_rad of full
//    extension (the damping of Eq. (20) and the lock), for the last partial frame before heel
//    contact, and for two frames after an AB3 step failed.
// On the built-in library at accuracy 1e-3 this takes 3.3 times fewer realizations than Simbody's
// Runge-Kutta-Merson at the same setting and is closer to a tight (1e-10) closed-form reference in
// every output (physics/README.md, "Speed").
using KneeX = std::array<double, 4>;  // q3 (rad), q3_dot (rad/s), positive and negative work (J)

// Eq. (20)'s damping is below 3e-7 K_f q3_dot this far from full extension (exp(-300 x 0.05)):
// the zone where Dormand-Prince resolves it, with steps that move the knee by at most 6 widths
// (1/300 rad) of its sigmoid (fewer rejected steps as the damping stiffens).
constexpr double kLockZone_rad = 15.0 / kDampingSharpness_per_rad;
constexpr double kLockZoneStep_rad = 6.0 / kDampingSharpness_per_rad;

struct KneeIntegration {
  double t0_s = 0;                  // toe-off
  KneeX x0{};                       // knee at toe-off
  const std::vector<double>* out_t_s = nullptr;  // output times, increasing, out[0] = t0
  double knot0_s = 0, knot_dt_s = 0;             // the inputs' frame grid (dt <= 0: none)
  std::vector<char> rough_frame;    // 1: frame k (from knot k) needs Dormand-Prince
  double accuracy = 1e-3;           // local error of q3 and q3_dot relative to 1 + |value|
  bool lock = true;
  double lock_angle_rad = kTwoPi;
};

struct KneeSolution {
  std::vector<double> t_s, q3_rad, q3_dot_rad_s;
  std::vector<char> locked;
  double locked_at_s = kNaN;
  KneeX x_end{};                    // at the last time reached (the lock, or heel contact)
  long num_steps = 0, num_evaluations = 0;
  std::string failure;
};

// Frames over which the interpolated model q1, q2 stray from what their knots show: a second
// derivative at a quarter point off its chord between the knots by more than 10 accuracy / dt^2
// (100 rad/s^2 at 100 Hz and accuracy 1e-3; the built-in library's swings: 2-50 rad/s^2, but
// 340-430 rad/s^2 on the degenerate stance fits of one initiation and three termination swings).
std::vector<char> RoughFrames(const QuinticHermite& a, const QuinticHermite& b, double t_end_s, double accuracy) {
  std::vector<char> rough;
  const double dt = a.dt_s(), limit = 10.0 * accuracy / (dt * dt);
  for (int k = 0;; ++k) {
    const double tk = a.t0_s() + k * dt;
    if (tk > t_end_s) break;
    double worst = 0;
    for (const QuinticHermite* f : {&a, &b}) {
      double q, qd, qdd0, qdd1, qddw;
      f->Eval(tk, q, qd, qdd0);
      f->Eval(tk + dt, q, qd, qdd1);
      for (double w : {0.25, 0.5, 0.75}) {
        f->Eval(tk + w * dt, q, qd, qddw);
        worst = std::max(worst, std::abs(qddw - ((1 - w) * qdd0 + w * qdd1)));
      }
    }
    rough.push_back(worst > limit ? 1 : 0);
  }
  return rough;
}

bool KneeDiverged(const KneeX& x) {
  return !(std::isfinite(x[0]) && std::isfinite(x[1]) && x[0] > 1.0 && x[0] < 10.0 && std::abs(x[1]) < 500.0);
}

// Integrates from t0 to the last output time (or the lock), with rhs(t, x, dx) the right-hand side.
template <class Rhs>
KneeSolution IntegrateKnee(const KneeIntegration& p, Rhs&& rhs_in) {
  KneeSolution sol;
  auto rhs = [&](double t, const KneeX& x, KneeX& dx) {
    ++sol.num_evaluations;
    rhs_in(t, x, dx);
  };
  const std::vector<double>& out = *p.out_t_s;
  const double t_end = out.back();
  const double dk = p.knot_dt_s;
  const double q_limit = (p.lock ? std::min(p.lock_angle_rad, kTwoPi) : kTwoPi) - kLockZone_rad;
  auto scaled = [&](double e, double a, double b) { return std::abs(e) / (p.accuracy * (1.0 + std::max(std::abs(a), std::abs(b)))); };
  // The first knot after t (a knot within 1e-9 dt of t counts as t itself).
  auto next_knot = [&](double t) { return dk > 0 ? p.knot0_s + dk * (std::floor((t - p.knot0_s) / dk + 1e-9) + 1.0) : 1e300; };
  auto at_knot = [&](double t) { return dk > 0 && std::abs((t - p.knot0_s) / dk - std::round((t - p.knot0_s) / dk)) < 1e-9; };

  double t = p.t0_s;
  KneeX x = p.x0, fx;
  rhs(t, x, fx);
  sol.t_s.push_back(out[0]), sol.q3_rad.push_back(x[0]), sol.q3_dot_rad_s.push_back(x[1]), sol.locked.push_back(0);
  size_t next = 1;
  std::array<KneeX, 3> hist;  // right-hand sides at the last knots, hist[n_hist - 1] the newest
  int n_hist = 0;
  auto push_hist = [&](const KneeX& f) {
    if (n_hist == 3) hist[0] = hist[1], hist[1] = hist[2], n_hist = 2;
    hist[n_hist++] = f;
  };
  if (at_knot(t)) push_hist(fx);
  double h_dp = dk > 0 ? dk : 0.01, facold = 1e-4;
  bool dp_rejected = false;
  int abm_cooldown = 0;  // knots to go before the next AB3 step after one failed
  // The accepted step [t, t + h] with its interpolant; dense(s, z) for s in [t, t + h].
  KneeX y1, f1;
  std::array<KneeX, 5> rc;  // Dormand-Prince continuous extension
  bool last_was_abm = false;
  double h = 0;
  auto dense = [&](double s, KneeX& z) {
    if (s >= t + h) { z = y1; return; }
    const double th = (s - t) / h, th1 = 1.0 - th;
    if (last_was_abm) {  // cubic Hermite through (x, fx) and (y1, f1)
      const double th2 = th * th, th3 = th2 * th;
      const double h00 = 2 * th3 - 3 * th2 + 1, h10 = th3 - 2 * th2 + th, h01 = -2 * th3 + 3 * th2, h11 = th3 - th2;
      for (int i = 0; i < 4; ++i) z[i] = h00 * x[i] + h10 * h * fx[i] + h01 * y1[i] + h11 * h * f1[i];
    } else {
      for (int i = 0; i < 4; ++i) z[i] = rc[0][i] + th * (rc[1][i] + th1 * (rc[2][i] + th * (rc[3][i] + th1 * rc[4][i])));
    }
  };

  while (next < out.size()) {
    if (sol.num_steps > 200000) {
      sol.failure = "the integration stalled at t = " + FormatNumber(t) + " s";
      return sol;
    }
    const double kn = next_knot(t);
    // ---- one Adams-Bashforth-Moulton (PEC) step over the frame [t, t + dk]?
    bool took = false;
    if (n_hist >= 2 && abm_cooldown == 0 && at_knot(t) && t + dk <= t_end + 1e-9 * dk && x[0] < q_limit) {
      const long k = std::lround((t - p.knot0_s) / dk);
      const bool rough = k < 0 || k >= static_cast<long>(p.rough_frame.size()) || p.rough_frame[k];
      const bool ab2 = n_hist == 2;  // the first frame with two knots of history: order 2
      const KneeX& fa = hist[n_hist - 1];  // at t
      const KneeX& fb = hist[n_hist - 2];  // at t - dt
      KneeX yp;
      for (int i = 0; i < 4; ++i)
        yp[i] = ab2 ? x[i] + dk / 2.0 * (3.0 * fa[i] - fb[i]) : x[i] + dk / 12.0 * (23.0 * fa[i] - 16.0 * fb[i] + 5.0 * hist[0][i]);
      if (!rough && yp[0] < q_limit && !KneeDiverged(yp)) {
        KneeX fp;
        rhs(t + dk, yp, fp);
        KneeX yc;
        for (int i = 0; i < 4; ++i) yc[i] = ab2 ? x[i] + dk / 2.0 * (fp[i] + fa[i]) : x[i] + dk / 12.0 * (5.0 * fp[i] + 8.0 * fa[i] - fb[i]);
        const double milne = ab2 ? 1.0 / 6.0 : 0.1;  // local error of the corrector / (yc - yp)
        const double err = std::max(scaled(milne * (yc[0] - yp[0]), x[0], yc[0]), scaled(milne * (yc[1] - yp[1]), x[1], yc[1]));
        if (err <= 1.0 && yc[0] < q_limit + 0.5 * kLockZone_rad) {
          y1 = yc, f1 = fp, h = dk, last_was_abm = true, took = true;
        } else {
          abm_cooldown = 2;
          h_dp = std::min(h_dp, dk);
        }
      }
    }
    // ---- else one Dormand-Prince step, clipped at the next knot and at the last output
    if (!took) {
      if (x[0] >= q_limit && std::abs(x[1]) * h_dp > kLockZoneStep_rad) h_dp = kLockZoneStep_rad / std::abs(x[1]);
      // Equal steps up to the next knot (or the end): no sliver of a step just before it.
      const double span = std::min(t_end, kn) - t;
      const bool clipped = h_dp >= span;
      double hs = clipped ? span : span / std::ceil(span / h_dp - 1e-9);
      if (!(hs > 1e-12 * std::max(1.0, std::abs(t)))) {
        sol.failure = "the integration stalled at t = " + FormatNumber(t) + " s (step size " + FormatNumber(hs) + " s)";
        return sol;
      }
      static constexpr double a21 = 1.0 / 5, a31 = 3.0 / 40, a32 = 9.0 / 40, a41 = 44.0 / 45, a42 = -56.0 / 15, a43 = 32.0 / 9,
                              a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561, a54 = -212.0 / 729,
                              a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247, a64 = 49.0 / 176, a65 = -5103.0 / 18656,
                              b1 = 35.0 / 384, b3 = 500.0 / 1113, b4 = 125.0 / 192, b5 = -2187.0 / 6784, b6 = 11.0 / 84;
      static constexpr double e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920, e5 = -17253.0 / 339200, e6 = 22.0 / 525,
                              e7 = -1.0 / 40;
      static constexpr double d1 = -12715105075.0 / 11282082432, d3 = 87487479700.0 / 32700410799,
                              d4 = -10690763975.0 / 1880347072, d5 = 701980252875.0 / 199316789632,
                              d6 = -1453857185.0 / 822651844, d7 = 69997945.0 / 29380423;
      const KneeX& k1 = fx;
      KneeX k2, k3, k4, k5, k6, k7, y, yn;
      for (int i = 0; i < 4; ++i) y[i] = x[i] + hs * a21 * k1[i];
      rhs(t + 0.2 * hs, y, k2);
      for (int i = 0; i < 4; ++i) y[i] = x[i] + hs * (a31 * k1[i] + a32 * k2[i]);
      rhs(t + 0.3 * hs, y, k3);
      for (int i = 0; i < 4; ++i) y[i] = x[i] + hs * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
      rhs(t + 0.8 * hs, y, k4);
      for (int i = 0; i < 4; ++i) y[i] = x[i] + hs * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
      rhs(t + 8.0 / 9.0 * hs, y, k5);
      for (int i = 0; i < 4; ++i) y[i] = x[i] + hs * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
      rhs(t + hs, y, k6);
      for (int i = 0; i < 4; ++i) yn[i] = x[i] + hs * (b1 * k1[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i] + b6 * k6[i]);
      rhs(t + hs, yn, k7);
      double err = 0;
      for (int i = 0; i < 2; ++i)
        err = std::max(err, scaled(hs * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]), x[i], yn[i]));
      if (!std::isfinite(err)) err = 1e10;
      const double fac11 = std::pow(std::max(err, 1e-300), 0.17);  // Hairer's PI control, beta 0.04
      if (err > 1.0) {
        h_dp = hs / std::min(5.0, fac11 / 0.9);
        dp_rejected = true;
        continue;
      }
      double fac = std::clamp(fac11 / std::pow(facold, 0.04) / 0.9, 0.1, 5.0);
      facold = std::max(err, 1e-4);
      double h_new = hs / fac;
      if (dp_rejected) h_new = std::min(h_new, hs);
      else if (clipped) h_new = std::max(h_new, h_dp);  // a step cut short by a knot does not shrink the next
      dp_rejected = false;
      h_dp = h_new;
      for (int i = 0; i < 4; ++i) {
        const double dy = yn[i] - x[i], bs = hs * k1[i] - dy;
        rc[0][i] = x[i], rc[1][i] = dy, rc[2][i] = bs, rc[3][i] = dy - hs * k7[i] - bs;
        rc[4][i] = hs * (d1 * k1[i] + d3 * k3[i] + d4 * k4[i] + d5 * k5[i] + d6 * k6[i] + d7 * k7[i]);
      }
      y1 = yn, f1 = k7, h = hs, last_was_abm = false;
    }
    ++sol.num_steps;
    // ---- the accepted step [t, t + h]: divergence, the lock, outputs
    if (KneeDiverged(y1)) {
      sol.failure = "the knee diverged at t = " + FormatNumber(t + h) + " s (q3 = " + FormatNumber(y1[0]) + " rad, q3_dot = " +
                    FormatNumber(y1[1]) + " rad/s); lower the gains or check the map";
      return sol;
    }
    double t_stop = t + h;
    if (p.lock && y1[0] >= p.lock_angle_rad) {  // where the step's interpolant reaches the lock angle (bisection)
      double a = t, b = t + h;
      KneeX z;
      for (int it = 0; it < 60 && b - a > 1e-15; ++it) {
        const double mid = 0.5 * (a + b);
        dense(mid, z);
        (z[0] >= p.lock_angle_rad ? b : a) = mid;
      }
      sol.locked_at_s = t_stop = b;
    }
    while (next < out.size() && out[next] <= t_stop + 1e-12) {
      KneeX z;
      if (std::abs(out[next] - (t + h)) <= 1e-12) z = y1;
      else dense(std::min(out[next], t_stop), z);
      sol.t_s.push_back(out[next]), sol.q3_rad.push_back(z[0]), sol.q3_dot_rad_s.push_back(z[1]), sol.locked.push_back(0);
      ++next;
    }
    if (std::isfinite(sol.locked_at_s)) {
      dense(t_stop, sol.x_end);
      for (; next < out.size(); ++next)
        sol.t_s.push_back(out[next]), sol.q3_rad.push_back(p.lock_angle_rad), sol.q3_dot_rad_s.push_back(0.0), sol.locked.push_back(1);
      return sol;
    }
    t += h, x = y1, fx = f1;
    if (at_knot(t)) {
      push_hist(fx);
      if (abm_cooldown > 0) --abm_cooldown;
    }
  }
  sol.x_end = x;
  return sol;
}

}  // namespace

SimTrace PrescribedKneeTrace(const SwingInputs& in) {
  SimTrace tr;
  for (double t : in.out_t_s) {
    double q, u, qdd;
    in.q3_ref.Eval(t, q, u, qdd);
    tr.t_s.push_back(t), tr.q3_rad.push_back(q), tr.q3_dot_rad_s.push_back(u), tr.locked.push_back(0);
  }
  tr.completed = true;
  return tr;
}

SimTrace IntegrateKneeSwing(const SwingInputs& in, const SimulationSettings& st, const KneeRhs& rhs) {
  const std::vector<double>& out = in.out_t_s;
  KneeIntegration p;
  p.t0_s = in.toe_off_s;
  double q3, q3_dot, q3_ddot;
  in.q3_ref.Eval(in.toe_off_s, q3, q3_dot, q3_ddot);
  p.x0 = {q3, q3_dot, 0.0, 0.0};
  p.out_t_s = &out;
  p.knot0_s = in.model_q1.t0_s();
  p.knot_dt_s = in.model_q1.dt_s();
  p.rough_frame = RoughFrames(in.model_q1, in.model_q2, out.back(), st.accuracy);
  p.accuracy = st.accuracy;
  p.lock = st.lock;
  p.lock_angle_rad = st.lock_angle_rad;
  KneeSolution sol = IntegrateKnee(p, rhs);
  SimTrace tr;
  tr.t_s = std::move(sol.t_s);
  tr.q3_rad = std::move(sol.q3_rad);
  tr.q3_dot_rad_s = std::move(sol.q3_dot_rad_s);
  tr.locked = std::move(sol.locked);
  tr.locked_at_s = sol.locked_at_s;
  tr.positive_work_J = sol.x_end[2];
  tr.negative_work_J = sol.x_end[3];
  tr.num_steps = sol.num_steps;
  tr.num_evaluations = sol.num_evaluations;
  tr.failure = std::move(sol.failure);
  tr.completed = tr.failure.empty() && tr.t_s.size() == out.size();
  if (tr.failure.empty() && !tr.completed)
    tr.failure = "the integration stopped at t = " + FormatNumber(tr.t_s.empty() ? in.toe_off_s : tr.t_s.back()) + " s";
  return tr;
}

// ---- Closed forms ----------------------------------------------------------------------------------

void KneeGains::Validate() const {
  CheckRange("kp", kp_Nm_per_rad, 0.0, 1e4, "N m/rad");
  CheckRange("kd", kd_Nms_per_rad, 0.0, 1e3, "N m s/rad");
  CheckRange("kf", kf_Nms_per_rad, 0.0, 1e3, "N m s/rad");
}

void SimulationSettings::Validate() const {
  gains.Validate();
  CheckRange("lock_angle_rad", lock_angle_rad, 5.5, 7.0, "rad");
  CheckRange("accuracy", accuracy, 1e-10, 1e-1, "");
}

double CalcDampingTorque(double q3, double q3_dot, double kf) {
  if (kf == 0.0) return 0.0;
  const double sigma = 1.0 / (1.0 + std::exp(-kDampingSharpness_per_rad * (kTwoPi - q3)));
  return kf * (sigma - 1.0) * q3_dot;
}

double CalcModelKneeAcceleration(const IntactState& s, double q3, double q3_dot, double l1, double l2, double R,
                                 const ProsthesisParams& p, double tau, double kf) {
  const double m3lg3 = p.mass_kg * p.com_from_knee_m;
  const double roll = m3lg3 * R * s.q1_ddot * std::sin(s.q1 + s.q2 + q3) / p.h33_kgm2();
  return CalcKneeAcceleration(s, q3, q3_dot, l1, l2, p, tau + CalcDampingTorque(q3, q3_dot, kf)) - roll;
}

// ---- The Simbody system --------------------------------------------------------------------------

struct SwingModel::Impl {
  BodySegments body;
  SimTK::MultibodySystem system;
  SimTK::SimbodyMatterSubsystem matter{system};
  SimTK::GeneralForceSubsystem forces{system};
  Handles handles;
  MobilizedBody::Planar link1, thigh;
  MobilizedBody::Pin trunk, knee;
  MobilizedBody::Slider mass_a, mass_b;
  State default_state;
  // The runs' States, reused (a copy of default_state costs about 2 realizations): work for
  // the integration (knee free), locked for the knee held by the lock at locked_angle_rad.
  State work, locked;
  double locked_angle_rad = kNaN;
  long last_run_id = 0;

  explicit Impl(const BodySegments& b) : body(b) {
    SimTK::Force::UniformGravity(forces, matter, Vec3(0, -kGravity_m_s2, 0));
    // Link 1: stance thigh + shank + foot, frame at the hip, the leg along -x.
    const SegmentParams& th = b.thigh;
    const SegmentParams& sh = b.shank;
    const SegmentParams& ft = b.foot;
    const double m1 = th.mass_kg + sh.mass_kg + ft.mass_kg;
    const double r_th = th.com_from_proximal_m, r_sh = th.length_m + sh.com_from_proximal_m, r_ft = b.leg_length_m();
    const double c1 = (th.mass_kg * r_th + sh.mass_kg * r_sh + ft.mass_kg * r_ft) / m1;
    const double i1 = th.inertia_kgm2 + th.mass_kg * (r_th - c1) * (r_th - c1) + sh.inertia_kgm2 +
                      sh.mass_kg * (r_sh - c1) * (r_sh - c1) + ft.inertia_kgm2 + ft.mass_kg * (r_ft - c1) * (r_ft - c1);
    link1 = MobilizedBody::Planar(matter.Ground(), SimTK::Transform(), SegmentBody(m1, -c1, i1), SimTK::Transform());
    // Trunk + head + arms, upright above the hip.
    trunk = MobilizedBody::Pin(link1, SimTK::Transform(), SegmentBody(b.hat.mass_kg, b.hat.com_from_proximal_m, b.hat.inertia_kgm2),
                               SimTK::Transform());
    // Residual thigh + socket, frame at the knee, the thigh along -x towards the hip.
    thigh = MobilizedBody::Planar(link1, SimTK::Transform(),
                                  SegmentBody(th.mass_kg, -(th.length_m - th.com_from_proximal_m), th.inertia_kgm2),
                                  SimTK::Transform());
    // Link 3: a massless frame on the free knee pin carrying the two point masses.
    knee = MobilizedBody::Pin(thigh, SimTK::Transform(), SimTK::Body::Massless(), SimTK::Transform());
    const SimTK::Body::Rigid point(SimTK::MassProperties(kPointMass_kg, Vec3(0), SimTK::Inertia(0)));
    mass_a = MobilizedBody::Slider(knee, SimTK::Transform(), point, SimTK::Transform());
    mass_b = MobilizedBody::Slider(knee, SimTK::Transform(), point, SimTK::Transform());

    SimTK::Motion::Custom(link1, new Prescribed(&handles, Which::kLink1));
    SimTK::Motion::Custom(trunk, new Prescribed(&handles, Which::kTrunk));
    SimTK::Motion::Custom(thigh, new Prescribed(&handles, Which::kThigh));
    SimTK::Motion::Custom(mass_a, new Prescribed(&handles, Which::kMassA));
    SimTK::Motion::Custom(mass_b, new Prescribed(&handles, Which::kMassB));
    SimTK::Force::Custom(forces, new KneeActuator(forces, &handles, knee));
    system.realizeTopology();
    default_state = system.getDefaultState();
    system.realizeModel(default_state);
    work = default_state;
    locked = default_state;
  }

  // Sets the run context c and the knee (q3, q3_dot) at time t in s (a copy of default_state).
  void SetUp(State& s, const RunContext& c, double t, double q3, double q3_dot) {
    RunContext& sc = SimTK::Value<RunContext>::updDowncast(s.updDiscreteVariable(handles.forces_ss, handles.ctx_dv)).upd();
    sc = c;
    sc.run_id = ++last_run_id;
    if (knee.isLocked(s)) knee.unlock(s);
    s.setTime(t);
    knee.setOneQ(s, 0, q3);
    knee.setOneU(s, 0, q3_dot);
  }
  // Forgets the run context (its pointers) in s once the run is over.
  void Clear(State& s) const {
    SimTK::Value<RunContext>::updDowncast(s.updDiscreteVariable(handles.forces_ss, handles.ctx_dv)) = RunContext();
  }
  // The knee held by the mechanical lock at angle_rad (Simbody's lock: q3 fixed, q3_dot and
  // q3_ddot zero) at time t of the run c, realized to Acceleration. A State of its own, locked
  // once per lock angle, so that no run changes Instance-stage variables (a realization of
  // Instance and the stages above costs about 2 realizations).
  const State& Lock(const RunContext& c, double t, double angle_rad) {
    RunContext& sc = SimTK::Value<RunContext>::updDowncast(locked.updDiscreteVariable(handles.forces_ss, handles.ctx_dv)).upd();
    sc = c;
    sc.run_id = ++last_run_id;
    if (!(locked_angle_rad == angle_rad)) {
      knee.lockAt(locked, angle_rad, SimTK::Motion::Position);
      locked_angle_rad = angle_rad;
    }
    locked.setTime(t);
    knee.setOneQ(locked, 0, angle_rad);
    knee.setOneU(locked, 0, 0.0);
    RealizeAcceleration(locked);
    return locked;
  }
  State MakeState(const RunContext& c, double t, double q3, double q3_dot) {
    State s = default_state;
    SetUp(s, c, t, q3, q3_dot);
    return s;
  }
  // Realizes s to Acceleration (the prescribed coordinates from their Motions at s's time).
  void RealizeAcceleration(State& s) const {
    system.realize(s, SimTK::Stage::Time);
    system.prescribeQ(s);
    system.realize(s, SimTK::Stage::Position);
    system.prescribeU(s);
    system.realize(s, SimTK::Stage::Acceleration);
  }

  static RunContext Context(const SwingInputs& in, const SimulationSettings& st) {
    RunContext c;
    c.in = &in;
    c.gains = st.gains;
    c.lock_angle = st.lock_angle_rad;
    c.lock = st.lock;
    std::tie(c.mass_a_m, c.mass_b_m) = PointMassPositions(in.prosthesis.link3);
    return c;
  }
};

SwingModel::SwingModel(const BodySegments& body) : impl_(std::make_unique<Impl>(body)) {}
SwingModel::~SwingModel() = default;
const BodySegments& SwingModel::body() const { return impl_->body; }

SimTrace SwingModel::Simulate(const SwingInputs& in, const KneeTarget& target, const SimulationSettings& st) {
  Impl& m = *impl_;
  SimTrace tr;
  RunContext c = Impl::Context(in, st);
  c.target = &target;
  if (target.prescribed()) return PrescribedKneeTrace(in);  // replay: exactly the recorded knee
  double q3, q3_dot, q3_ddot;
  in.q3_ref.Eval(in.toe_off_s, q3, q3_dot, q3_ddot);
  State& s = m.work;
  try {
    m.SetUp(s, c, in.toe_off_s, q3, q3_dot);
    const MobilizedBody::Pin& knee = m.knee;
    const SimTK::ZIndex w = m.handles.work_z;
    tr = IntegrateKneeSwing(in, st, [&](double t, const KneeX& x, KneeX& dx) {
      s.setTime(t);
      knee.setOneQ(s, 0, x[0]);
      knee.setOneU(s, 0, x[1]);
      m.RealizeAcceleration(s);
      const SimTK::Vector& zdot = m.forces.getZDot(s);
      dx = {x[1], knee.getOneUDot(s, 0), zdot[w], zdot[w + 1]};
    });
    if (std::isfinite(tr.locked_at_s)) {
      // The mechanical lock: from here on Simbody holds the knee at the lock angle, the lock
      // carries the load and the actuator's torque (and power) is zero.
      const State& ls = m.Lock(c, tr.locked_at_s, st.lock_angle_rad);
      for (size_t i = 0; i < tr.locked.size(); ++i)
        if (tr.locked[i]) tr.q3_rad[i] = knee.getOneQ(ls, 0), tr.q3_dot_rad_s[i] = knee.getOneU(ls, 0);
      m.Clear(m.locked);
    }
  } catch (const std::exception& e) {
    tr = SimTrace{};
    tr.failure = std::string("the integration failed: ") + e.what();
  }
  m.Clear(s);
  return tr;
}

double SwingModel::CalcKneeAcceleration(const SwingInputs& in, double t, double q3, double q3_dot, double tau,
                                        const SimulationSettings& st) {
  Impl& m = *impl_;
  RunContext c = Impl::Context(in, st);
  c.applied_torque_Nm = tau;
  State s = m.MakeState(c, t, q3, q3_dot);
  m.RealizeAcceleration(s);
  return m.knee.getOneUDot(s, 0);
}

double SwingModel::CalcLink3Energy(const SwingInputs& in, double t, double q3, double q3_dot) {
  Impl& m = *impl_;
  SimulationSettings st;
  RunContext c = Impl::Context(in, st);
  State s = m.MakeState(c, t, q3, q3_dot);
  m.system.realize(s, SimTK::Stage::Time);
  m.system.prescribeQ(s);
  m.system.realize(s, SimTK::Stage::Position);
  m.system.prescribeU(s);
  m.system.realize(s, SimTK::Stage::Velocity);
  double e = 0;
  for (const MobilizedBody* b : {&m.mass_a, &m.mass_b}) {
    const Vec3 v = b->getBodyOriginVelocity(s);
    e += 0.5 * kPointMass_kg * SimTK::dot(v, v) + kPointMass_kg * kGravity_m_s2 * b->getBodyOriginLocation(s)[1];
  }
  return e;
}

SwingModel& ThreadSwingModel(const BodySegments& body) {
  struct Entry {
    double height_m, mass_kg;
    std::unique_ptr<SwingModel> model;
  };
  thread_local std::list<Entry> cache;  // most recently used first
  for (auto it = cache.begin(); it != cache.end(); ++it)
    if (it->height_m == body.height_m && it->mass_kg == body.mass_kg) {
      cache.splice(cache.begin(), cache, it);
      return *cache.front().model;
    }
  cache.push_front({body.height_m, body.mass_kg, std::make_unique<SwingModel>(body)});
  if (cache.size() > 8) cache.pop_back();
  return *cache.front().model;
}

}  // namespace kneesim
