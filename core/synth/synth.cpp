// Built-in reference gait (see synth.h). How a trial is made:
//  1. Event plan: heel contacts and toe-offs of both feet from the cadence, the stance fraction and
//     the condition (steady, initiation, termination); speed from the step length (walk ratio).
//  2. Desired sagittal joint curves (thigh from vertical, knee flexion, ankle): key points of
//     normative curves whose values depend on walking speed, time-scaled to the stance/swing
//     split, reduced to a Fourier series evaluated analytically. The thigh excursion is scaled so
//     that the postures at heel contact and toe-off span the step length.
//  3. Pelvis: forward position from the speed profile; height lowest at heel contact (the height
//     that puts the landing heel on the floor), a dip in loading response (deep enough for the
//     trailing leg to reach the floor at toe-off), a crest at mid-stance; lateral sway towards the
//     stance foot; transverse rotation that moves each hip fore-aft.
//  4. Stance legs: the foot rolls without slipping, about the heel marker from heel contact to foot
//     flat, lies flat, then rolls about the toe marker once the leg with its desired knee flexion
//     no longer reaches the hip; the knee follows from the hip-ankle distance.
//  5. Swing legs: forward kinematics from the hip. Each joint runs from its stance posture at
//     toe-off to its posture at heel contact along the desired curve's shape, velocity-continuous
//     at toe-off; an unconstrained landing is where the desired posture puts the heel, a
//     constrained one (the last step of a termination) is reached by inverse kinematics. Ankle
//     guards keep the toe clear of the floor and bring the heel down from above.
#include "core/synth/synth.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <sstream>

#include "core/error.h"

namespace kneesim {
namespace {

constexpr double kDeg = kPi / 180.0;
constexpr double kInf = std::numeric_limits<double>::infinity();
using Vec2 = Eigen::Vector2d;

// ---------------------------------------------------------------------------------------------
// Seeded random numbers. The standard distributions are implementation-defined; these draws come
// from mt19937_64's standardised output only, so a seed gives the same trials on every platform.

uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
uint64_t MixSeed(uint64_t seed, uint64_t value) { return SplitMix64(seed ^ SplitMix64(value)); }
uint64_t HashString(const std::string& s) {  // FNV-1a
  uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ull;
  return h;
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  double Normal() {  // standard normal (Box-Muller)
    const double u1 = 1.0 - Uniform();
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  double Normal(double sd, double clip_sd = 2.5) { return sd * std::clamp(Normal(), -clip_sd, clip_sd); }

 private:
  std::mt19937_64 engine_;
};

// ---------------------------------------------------------------------------------------------
// Normative joint curves over the gait cycle (0 % = heel contact), at a reference walking speed of
// 1.35 m/s with toe-off at 62 %, and their change per m/s of walking speed. Values are our reading
// of the sagittal ensemble curves at natural cadence in Winter DA, The Biomechanics and Motor
// Control of Human Gait (1991) / Biomechanics and Motor Control of Human Movement (2009), and
// Perry J & Burnfield JM, Gait Analysis (2010); the speed slopes follow the trends of Lelas JL et
// al. (2003) Predicting peak kinematic and kinetic parameters from gait speed, Gait Posture
// 17:106-112 (peak swing knee flexion and hip flexion/extension peaks grow with speed, loading
// response knee flexion grows with speed): about +7 deg per m/s for the swing knee peak (57 deg
// near 0.5 m/s, 68 deg near 1.9 m/s before the pipeline's filtering) and +10 deg per m/s for the
// thigh range, which SolveThighGain then scales to the step length.

struct Key {
  double pct;                // % of the gait cycle at the reference stance fraction
  double deg;                // value at the reference speed
  double slope_deg_per_mps;  // change per m/s of walking speed
};
constexpr double kRefSpeed_m_s = 1.35;
constexpr double kRefToeOffPct = 62.0;

// Thigh angle from the downward vertical, flexion (forward) positive.
constexpr Key kThighKeys[] = {
    {0, 22.0, 4.0},   {10, 21.0, 3.0},  {30, 6.0, 0.0},   {50, -13.0, -4.0}, {56, -14.0, -5.0},
    {62, -9.0, -4.0}, {67, -2.0, -3.0}, {72, 6.0, -1.0},  {80, 17.0, 2.0},   {87, 22.5, 4.5},
    {95, 23.0, 4.5},
};
// Knee flexion.
constexpr Key kKneeKeys[] = {
    {0, 4.0, 0.0},   {6, 11.0, 4.0},  {14, 18.0, 6.0}, {25, 12.0, 3.0}, {38, 5.0, 1.0},
    {45, 5.0, 1.0},  {52, 12.0, 2.0}, {58, 26.0, 2.0}, {62, 38.0, 1.0}, {67, 53.0, 3.0},
    {73, 64.5, 7.0}, {78, 59.0, 7.0}, {84, 41.0, 5.0}, {90, 21.0, 2.0}, {95, 8.0, 0.0},
};
// Ankle: foot sole relative to the perpendicular of the shank (knee-malleolus line), dorsiflexion
// positive; the foot is lifted in mid and terminal swing for toe clearance.
constexpr Key kAnkleKeys[] = {
    {0, 3.0, 0.0},    {7, -4.0, -2.0}, {20, 5.0, 0.0}, {45, 10.0, 0.0}, {55, 4.0, -2.0},
    {62, -4.0, -3.0}, {66, -4.0, -3.0}, {72, 3.0, -1.0}, {78, 7.0, 0.0}, {85, 8.0, 0.0},
    {95, 6.0, 0.0},
};

// Step length from cadence: the walk ratio (step length / step rate) stays nearly constant from
// slow to fast walking (Sekiya N & Nagasaki H (1998) Gait Posture 7:225-227; Rota V et al. (2011)
// J Neuroeng Rehabil 8:2), about 0.0064 m per step/min in young men, 0.0037 statures per step/min;
// step length thus grows with cadence as in Grieve DW & Gear RJ (1966) Ergonomics 9:379-399.
constexpr double kWalkRatio_per_spm = 0.0037;
// Vertical excursion of the pelvis (trough at heel contact to crest at mid-stance) grows with
// speed, about 2-5 cm (Orendurff MS et al. (2004) J Rehabil Res Dev 41:829-834); capped by what a
// nearly straight stance leg reaches.
double PelvisExcursion_m(double speed_m_s) { return 0.012 + 0.018 * speed_m_s; }
// Pelvic rotation (transverse plane) towards the leading leg, peaking at each heel contact and
// growing with speed: about +-3 deg slow to +-6.5 deg fast (Murray MP et al. (1964) J Bone Joint
// Surg 46A:335; Stokes VP et al. (1989) J Orthop Res 7:355). It lengthens the step a little
// beyond what the thigh angles give.
double PelvicRotation_rad(double speed_m_s) { return (2.0 + 2.5 * speed_m_s) * kDeg; }

constexpr int kHarmonics = 10;    // Fourier harmonics per joint curve
constexpr int kFitSamples = 128;  // samples of the key-point interpolant for the Fourier fit

enum Joint { kThigh = 0, kKnee = 1, kAnkle = 2 };
using Angles = std::array<double, 3>;  // thigh, knee, ankle in rad

// Three joint curves as Fourier series of the gait phase p (cycles, 0 = heel contact).
struct GaitCurves {
  std::array<double, 3> a0{};
  std::array<std::array<double, kHarmonics>, 3> a{}, b{};
  double stance_fraction = 0.6;  // toe-off phase
  double speed_m_s = 0;          // walking speed the curves are for

  // Values and derivatives with respect to p.
  void Eval(double p, Angles* q, Angles* dq_dp) const {
    const double w = 2.0 * kPi * p;
    const double c1 = std::cos(w), s1 = std::sin(w);
    double ck = c1, sk = s1;
    Angles v = a0, d{0, 0, 0};
    for (int k = 0; k < kHarmonics; ++k) {
      const double wk = 2.0 * kPi * (k + 1);
      for (int j = 0; j < 3; ++j) {
        v[j] += a[j][k] * ck + b[j][k] * sk;
        d[j] += wk * (b[j][k] * ck - a[j][k] * sk);
      }
      const double cn = ck * c1 - sk * s1;
      sk = sk * c1 + ck * s1;
      ck = cn;
    }
    *q = v;
    if (dq_dp) *dq_dp = d;
  }
  // Value of one joint's curve at p.
  double EvalJoint(int j, double p) const {
    const double w = 2.0 * kPi * p;
    const double c1 = std::cos(w), s1 = std::sin(w);
    double ck = c1, sk = s1, v = a0[j];
    for (int k = 0; k < kHarmonics; ++k) {
      v += a[j][k] * ck + b[j][k] * sk;
      const double cn = ck * c1 - sk * s1;
      sk = sk * c1 + ck * s1;
      ck = cn;
    }
    return v;
  }
};

// Walking-style numbers that shape one set of curves.
struct CurveStyle {
  double thigh_offset_rad = 0, thigh_gain = 1, knee_gain = 1, knee_shift = 0, ankle_offset_rad = 0;
};

// Samples the periodic shape-preserving cubic (Fritsch-Butland) through (p[i], y[i]), p ascending
// in [0, 1) with p[0] = 0, at m uniform phases.
void SamplePeriodicPchip(const double* p, const double* y, int n, double* out, int m) {
  std::array<double, 32> h{}, delta{}, slope{};
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    h[i] = (j == 0 ? 1.0 : p[j]) - p[i];
    delta[i] = (y[j] - y[i]) / h[i];
  }
  for (int i = 0; i < n; ++i) {
    const int im = (i + n - 1) % n;
    const double d0 = delta[im], d1 = delta[i];
    if (d0 * d1 <= 0) {
      slope[i] = 0;
    } else {
      const double w1 = 2 * h[i] + h[im], w2 = h[i] + 2 * h[im];
      slope[i] = (w1 + w2) / (w1 / d0 + w2 / d1);
    }
  }
  int i = 0;
  for (int s = 0; s < m; ++s) {
    const double q = static_cast<double>(s) / m;
    while (i + 1 < n && q >= p[i + 1]) ++i;
    const int j = (i + 1) % n;
    const double t = (q - p[i]) / h[i];
    const double t2 = t * t, t3 = t2 * t;
    out[s] = (2 * t3 - 3 * t2 + 1) * y[i] + (t3 - 2 * t2 + t) * h[i] * slope[i] +
             (-2 * t3 + 3 * t2) * y[j] + (t3 - t2) * h[i] * slope[j];
  }
}

// Curves for walking at this speed with this stance fraction (toe-off phase).
GaitCurves BuildCurves(double speed_m_s, double stance_fraction, const CurveStyle& style) {
  GaitCurves c;
  c.speed_m_s = speed_m_s;
  c.stance_fraction = stance_fraction;
  const double dv = std::clamp(speed_m_s, 0.3, 2.3) - kRefSpeed_m_s;
  const double s = stance_fraction;
  auto phase = [s](double pct) {
    return pct <= kRefToeOffPct ? pct / kRefToeOffPct * s
                                : s + (pct - kRefToeOffPct) / (100.0 - kRefToeOffPct) * (1.0 - s);
  };
  std::array<std::array<double, kFitSamples>, 3> samples{};
  auto fill = [&](const Key* keys, int n, double* out) {
    std::array<double, 32> p{}, y{};
    for (int i = 0; i < n; ++i) {
      p[i] = phase(keys[i].pct);
      y[i] = (keys[i].deg + keys[i].slope_deg_per_mps * dv) * kDeg;
    }
    SamplePeriodicPchip(p.data(), y.data(), n, out, kFitSamples);
  };
  fill(kThighKeys, static_cast<int>(std::size(kThighKeys)), samples[kThigh].data());
  fill(kKneeKeys, static_cast<int>(std::size(kKneeKeys)), samples[kKnee].data());
  fill(kAnkleKeys, static_cast<int>(std::size(kAnkleKeys)), samples[kAnkle].data());

  // Discrete Fourier transform, twiddles by rotation.
  for (int j = 0; j < 3; ++j) {
    double sum = 0;
    for (double v : samples[j]) sum += v;
    c.a0[j] = sum / kFitSamples;
  }
  const double w = 2.0 * kPi / kFitSamples;
  const double c1 = std::cos(w), s1 = std::sin(w);
  double cn = 1.0, sn = 0.0;  // cos, sin of w * n
  for (int n = 0; n < kFitSamples; ++n) {
    double ck = cn, sk = sn;
    for (int k = 0; k < kHarmonics; ++k) {
      for (int j = 0; j < 3; ++j) {
        c.a[j][k] += samples[j][n] * ck;
        c.b[j][k] += samples[j][n] * sk;
      }
      const double t = ck * cn - sk * sn;
      sk = sk * cn + ck * sn;
      ck = t;
    }
    const double t = cn * c1 - sn * s1;
    sn = sn * c1 + cn * s1;
    cn = t;
  }
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < kHarmonics; ++k) {
      c.a[j][k] *= 2.0 / kFitSamples;
      c.b[j][k] *= 2.0 / kFitSamples;
    }

  // Style: thigh offset and gain about its mean, knee gain and delay, ankle offset.
  c.a0[kThigh] += style.thigh_offset_rad;
  for (int k = 0; k < kHarmonics; ++k) {
    c.a[kThigh][k] *= style.thigh_gain;
    c.b[kThigh][k] *= style.thigh_gain;
    const double phi = 2.0 * kPi * (k + 1) * style.knee_shift;
    const double cs = std::cos(phi), sn2 = std::sin(phi);
    const double ak = c.a[kKnee][k] * style.knee_gain, bk = c.b[kKnee][k] * style.knee_gain;
    c.a[kKnee][k] = ak * cs - bk * sn2;
    c.b[kKnee][k] = ak * sn2 + bk * cs;
  }
  c.a0[kKnee] *= style.knee_gain;
  c.a0[kAnkle] += style.ankle_offset_rad;
  return c;
}

// ---------------------------------------------------------------------------------------------
// Leg geometry and kinematics (sagittal plane, x forward, y up).

Vec2 Rot(double phi, const Vec2& v) {
  const double c = std::cos(phi), s = std::sin(phi);
  return {c * v.x() - s * v.y(), s * v.x() + c * v.y()};
}
double Smooth3(double u) { return u * u * (3.0 - 2.0 * u); }  // 0..1, zero slope at both ends

struct LegGeom {
  double l_thigh = 0, l_shank = 0;  // hip -> knee, knee -> ankle, m
  FootMarkers foot;
  double Reach(double knee_flex) const {  // hip-ankle distance at this knee flexion
    return std::sqrt(l_thigh * l_thigh + l_shank * l_shank + 2 * l_thigh * l_shank * std::cos(knee_flex));
  }
};

struct LegPose {
  Vec2 knee, ankle, heel, mt5, toe;
  Angles q{};        // thigh, knee, ankle (rad)
  double pitch = 0;  // foot pitch, toe up positive (rad)
};

void PlaceFoot(const LegGeom& g, double pitch, LegPose* pose) {
  pose->pitch = pitch;
  const double c = std::cos(pitch), s = std::sin(pitch);
  auto at = [&](const Vec2& m) { return Vec2(pose->ankle.x() + c * m.x() - s * m.y(), pose->ankle.y() + s * m.x() + c * m.y()); };
  pose->heel = at(g.foot.heel_m);
  pose->mt5 = at(g.foot.mt5_m);
  pose->toe = at(g.foot.toe_m);
}

// Forward kinematics from the hip; a hyperextended knee is clamped straight.
LegPose Forward(const LegGeom& g, const Vec2& hip, Angles q) {
  LegPose pose;
  q[kKnee] = std::max(q[kKnee], 0.0);
  const double sigma = q[kThigh] - q[kKnee];
  pose.knee = hip + g.l_thigh * Vec2(std::sin(q[kThigh]), -std::cos(q[kThigh]));
  pose.ankle = pose.knee + g.l_shank * Vec2(std::sin(sigma), -std::cos(sigma));
  pose.q = q;
  PlaceFoot(g, sigma + q[kAnkle], &pose);
  return pose;
}

// Thigh angle and knee flexion that join hip and ankle, knee forward of the line. Returns false
// (and straightens the leg along the line) when the ankle is out of reach.
bool KneeIk(const LegGeom& g, const Vec2& hip, const Vec2& ankle, double* thigh, double* knee_flex) {
  const Vec2 dv = ankle - hip;
  double d = dv.norm();
  const double d_max = g.l_thigh + g.l_shank;
  bool ok = true;
  if (d > d_max) {
    d = d_max;
    ok = false;
  }
  d = std::max(d, std::abs(g.l_thigh - g.l_shank) + 1e-6);
  const double l1 = g.l_thigh, l2 = g.l_shank;
  const double cos_inner = std::clamp((l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2), -1.0, 1.0);
  const double cos_hip = std::clamp((l1 * l1 + d * d - l2 * l2) / (2 * l1 * d), -1.0, 1.0);
  *knee_flex = kPi - std::acos(cos_inner);
  *thigh = std::atan2(dv.x(), -dv.y()) + std::acos(cos_hip);
  return ok;
}

// Thigh gain (excursion about the mean) at which the desired postures span the step: the leading
// heel at heel contact and the trailing toe at the next toe-off, the pelvis moving on by
// speed x double-support time in between, lie one step length (heel to heel) apart. The thigh's
// range thus grows with step length, as it does with speed (Lelas et al. 2003).
double SolveThighGain(const LegGeom& geom, CurveStyle style, double speed_m_s, double stance_fraction,
                      double stride_s, double pelvis_half_width_m) {
  style.thigh_gain = 1.0;
  const GaitCurves g = BuildCurves(speed_m_s, stance_fraction, style);
  Angles q_hc, q_to;
  g.Eval(0.0, &q_hc, nullptr);
  g.Eval(stance_fraction, &q_to, nullptr);
  const double mean = g.a0[kThigh];
  const double step_m = 0.5 * speed_m_s * stride_s;
  const double ds_s = (stance_fraction - 0.5) * stride_s;
  const double heel_to_toe_m = geom.foot.toe_m.x() - geom.foot.heel_m.x();
  // Pelvic rotation: leading hip forward at heel contact, trailing hip back at toe-off.
  const double rot = PelvicRotation_rad(speed_m_s);
  const double rot_to = rot * (1.0 - 2.0 * Smooth3(std::clamp(ds_s / (0.5 * stride_s), 0.0, 1.0)));
  const double pelvis_m = pelvis_half_width_m * (std::sin(rot) + std::sin(rot_to));
  auto mismatch = [&](double gain) {
    Angles h = q_hc, t = q_to;
    h[kThigh] = mean + gain * (q_hc[kThigh] - mean);
    t[kThigh] = mean + gain * (q_to[kThigh] - mean);
    const Vec2 zero(0, 0);
    return Forward(geom, zero, h).heel.x() - Forward(geom, zero, t).toe.x() + pelvis_m - speed_m_s * ds_s -
           (step_m - heel_to_toe_m);
  };
  double g0 = 1.0, g1 = 1.1, f0 = mismatch(g0), f1 = mismatch(g1);
  for (int it = 0; it < 8 && std::abs(f1) > 1e-5 && f1 != f0; ++it) {
    const double g2 = std::clamp(g1 - f1 * (g1 - g0) / (f1 - f0), 0.5, 2.0);
    g0 = g1, f0 = f1;
    g1 = g2, f1 = mismatch(g1);
  }
  return std::clamp(g1, 0.5, 2.0);
}

// The knee point of KneeIk without trigonometric calls (same result, faster for rendering).
bool KneePoint(const LegGeom& g, const Vec2& hip, const Vec2& ankle, Vec2* knee) {
  const Vec2 dv = ankle - hip;
  const double len = dv.norm();
  const double d_max = g.l_thigh + g.l_shank;
  const double d = std::clamp(len, std::abs(g.l_thigh - g.l_shank) + 1e-6, d_max);
  const Vec2 u = len > 0 ? Vec2(dv / len) : Vec2(0, -1);
  const double cb = std::clamp((g.l_thigh * g.l_thigh + d * d - g.l_shank * g.l_shank) / (2 * g.l_thigh * d), -1.0, 1.0);
  const double sb = std::sqrt(1.0 - cb * cb);
  *knee = hip + g.l_thigh * Vec2(cb * u.x() - sb * u.y(), sb * u.x() + cb * u.y());
  return len <= d_max;
}

// ---------------------------------------------------------------------------------------------
// Trial plan.

enum class ContactKind {
  kWalk,        // heel contact .. toe-off of walking
  kStandStart,  // standing from the start of the trial until the first toe-off
  kFinal,       // last heel contact of a termination, standing to the end
};

// One stance of one foot.
struct Contact {
  ContactKind kind = ContactKind::kWalk;
  double t_hc = -kInf, t_ff = -kInf, t_to = kInf;  // heel contact, foot flat, toe-off (s)
  double heel_x = 0;        // heel marker x with the foot flat (m)
  double pitch_hc = 0;      // foot pitch at heel contact (rad)
  int curves = 0;           // curve set of the swing that follows (desired knee in pre-swing)
  double t_rock = -kInf;    // the heel may rise only after this time (s)
  double t_ramp = 0;        // kStandStart: the desired knee ramps from here to toe-off (s)
  double knee_to = 0;       // kStandStart: desired knee flexion at toe-off (rad)
  double knee_rate_to = 0;  // kStandStart: its rate (rad/s)
};

// One swing of one foot, between two contacts.
// Each joint follows the chord from its posture at toe-off to its posture at heel contact plus the
// desired curve's swing shape (the curve minus its own chord) times shape_gain, plus a rate
// correction fading out over tau_start that keeps velocities continuous at toe-off.
struct SwingPlan {
  double t_to = 0, t_hc = 0;           // s
  int curves = 0;                      // desired joint curves
  Angles start{}, end{};               // joint angles at toe-off (stance posture) and heel contact (rad)
  bool constrained_end = false;        // end set by the planner (else the curves' heel-contact posture)
  Angles shape_gain{1.0, 1.0, 1.0};    // scales the curve's swing shape
  Angles curve_to{}, curve_hc{};       // the curves at toe-off and heel contact (rad)
  Angles start_rate_fix{};             // rate correction at toe-off (rad/s)
  double tau_start = 0;                // its fade-out time (s)
};

// contacts[k] is followed by swings[k] (when contacts[k] ends), which ends at contacts[k + 1].
struct LegPlan {
  std::vector<Contact> contacts;
  std::vector<SwingPlan> swings;
};

// Pelvis (hip) forward position: pieces of constant, linear, accelerating or decelerating motion.
struct XPiece {
  enum Kind { kConst, kLinear, kRamp, kQuintic } kind = kConst;
  double t0 = -kInf, t1 = kInf;
  double x0 = 0, v = 0;  // start position (kLinear: at t = 0) (m), speed (m/s) (kRamp: final)
  double dist = 0;       // kQuintic: distance to rest (m)
};
// Pelvis height between two times: y0 -> y1 with a bump (crest above the chord) in between.
struct YPiece {
  double t0 = 0, t1 = 0, y0 = 0, y1 = 0, bump = 0;
};
// A value at a time, for piecewise-smooth interpolation (lateral sway, pelvic rotation).
struct Knot {
  double t = 0, g = 0;
};

// Smooth3 interpolation through sorted knots, constant outside.
double KnotValue(const std::vector<Knot>& k, double t) {
  if (k.empty()) return 0;
  if (t <= k.front().t) return k.front().g;
  auto it = std::lower_bound(k.begin(), k.end(), t, [](const Knot& a, double v) { return a.t < v; });
  if (it == k.end()) return k.back().g;
  const Knot& a = *(it - 1);
  return a.g + (it->g - a.g) * Smooth3((t - a.t) / (it->t - a.t));
}

constexpr double kMaxDip_m = 0.035;  // deepest loading-response dip of the pelvis

struct HipPath {
  std::vector<XPiece> x;
  std::vector<YPiece> y;  // sorted, contiguous; constant before the first and after the last
  std::vector<double> dip_t;  // heel contacts followed by a loading-response dip, sorted
  double dip_m = 0, dip_s = 0;  // depth (m) and duration (s) of the dip
  std::vector<Knot> z;    // lateral shift over the right (+1) or left (-1) foot, sorted
  double sway_m = 0;      // lateral shift amplitude (m)
  std::vector<Knot> rot;  // pelvic rotation (rad), right hip forward positive, sorted
  double half_width_m = 0;  // greater trochanter to the pelvis centre line

  double X(double t) const {
    auto it = std::upper_bound(x.begin(), x.end(), t, [](double v, const XPiece& q) { return v < q.t0; });
    const XPiece* p = it == x.begin() ? &x.front() : &*(it - 1);
    switch (p->kind) {
      case XPiece::kConst: return p->x0;
      case XPiece::kLinear: return p->x0 + p->v * t;  // x0: position at t = 0
      case XPiece::kRamp: {  // speed 0 -> v along a cubic smoothstep; position is its integral
        const double tau = p->t1 - p->t0;
        const double u = std::clamp((t - p->t0) / tau, 0.0, 1.0);
        const double u3 = u * u * u;
        return p->x0 + p->v * tau * (u3 - 0.5 * u3 * u) + p->v * std::max(0.0, t - p->t1);
      }
      case XPiece::kQuintic: {  // speed v -> 0, zero acceleration at both ends
        const double tau = p->t1 - p->t0;
        const double u = std::clamp((t - p->t0) / tau, 0.0, 1.0);
        const double u3 = u * u * u;
        const double b = u3 * (10 - 15 * u + 6 * u * u);
        const double h = u - 6 * u3 + 8 * u3 * u - 3 * u3 * u * u;
        return p->x0 + p->dist * b + p->v * tau * h;
      }
    }
    return p->x0;
  }
  double Y(double t) const { return Pattern(t) - Dip(t); }
  double Pattern(double t) const {
    if (t <= y.front().t0) return y.front().y0;
    auto it = std::lower_bound(y.begin(), y.end(), t, [](const YPiece& p, double v) { return p.t1 < v; });
    if (it == y.end()) return y.back().y1;
    const double u = (t - it->t0) / (it->t1 - it->t0);
    const double s = std::sin(kPi * u);
    return it->y0 + (it->y1 - it->y0) * Smooth3(u) + it->bump * s * s;
  }
  // The pelvis keeps sinking for a moment after heel contact (loading response).
  double Dip(double t) const {
    auto it = std::upper_bound(dip_t.begin(), dip_t.end(), t);
    if (it == dip_t.begin()) return 0;
    const double t0 = *(it - 1);
    if (t >= t0 + dip_s) return 0;
    const double s = std::sin(kPi * (t - t0) / dip_s);
    return dip_m * s * s;
  }
  double Z(double t) const { return sway_m * KnotValue(z, t); }
  Vec2 At(double t) const { return {X(t), Y(t)}; }
  // Hip (greater trochanter) of one leg (0 right, 1 left), moved fore-aft by the pelvic rotation.
  double LegHipX(int leg, double t) const {
    const double dx = half_width_m * std::sin(KnotValue(rot, t));
    return X(t) + (leg == 0 ? dx : -dx);
  }
  Vec2 LegHip(int leg, double t) const { return {LegHipX(leg, t), Y(t)}; }
  // Mid-hip and both legs' hips at once.
  void Hips(double t, Vec2* mid, std::array<Vec2, 2>* legs) const {
    *mid = At(t);
    const double dx = half_width_m * std::sin(KnotValue(rot, t));
    (*legs)[0] = {mid->x() + dx, mid->y()};
    (*legs)[1] = {mid->x() - dx, mid->y()};
  }
};

// Everything a trial is rendered from.
struct Plan {
  LegGeom geom;                      // leg segment lengths and foot markers
  std::vector<GaitCurves> curves;    // desired joint curves: [0] steady walking, others special steps
  CurveStyle style;                  // the trial's walking style
  double stance_offset = 0;          // added to the normative stance fraction
  HipPath hip;                       // pelvis motion
  std::array<LegPlan, 2> legs;       // contacts and swings, 0 right, 1 left
  double duration_s = 0;             // trial length
  double foot_flat_fraction = 0.09;  // heel contact to foot flat, fraction of the stride
  double stride_s = 1;               // steady stride time
  double stand_knee_rad = 4 * kDeg;  // knee flexion in quiet standing
  double stand_lead_m = 0.02;        // hip ahead of the malleoli in quiet standing
  double trunk_lean_rad = 0;         // forward lean of the trunk markers
};

// A walking contact of the plan: heel contact at t_hc, foot flat a foot_flat_fraction of the stride
// later, toe-off at t_to, followed by a swing on curve set `curves`.
Contact WalkContact(const Plan& plan, double t_hc, double t_to, int curves) {
  Contact c;
  c.t_hc = t_hc;
  c.t_ff = t_hc + plan.foot_flat_fraction * plan.stride_s;
  c.t_to = t_to;
  c.curves = curves;
  return c;
}

// Curves for this walking speed in the trial's style.
GaitCurves MakeCurves(const Plan& plan, double speed_m_s) {
  const double s = std::clamp(NormativeStanceFraction(speed_m_s) + plan.stance_offset, 0.54, 0.70);
  return BuildCurves(speed_m_s, s, plan.style);
}
int AddCurves(Plan* plan, double speed_m_s) {
  plan->curves.push_back(MakeCurves(*plan, speed_m_s));
  return static_cast<int>(plan->curves.size()) - 1;
}

// Desired knee flexion of a stance leg that decides when its heel rises.
double RockKnee(const Plan& plan, const Contact& c, double t) {
  switch (c.kind) {
    case ContactKind::kWalk: {
      const GaitCurves& g = plan.curves[c.curves];
      const double u = std::clamp((t - c.t_hc) / (c.t_to - c.t_hc), 0.0, 1.0);
      return g.EvalJoint(kKnee, u * g.stance_fraction);
    }
    case ContactKind::kStandStart: {
      const double k0 = 1.0 * kDeg;
      if (t <= c.t_ramp) return k0;
      const double tau = c.t_to - c.t_ramp;
      const double u = std::min((t - c.t_ramp) / tau, 1.0);
      const double u2 = u * u, u3 = u2 * u;
      return k0 * (2 * u3 - 3 * u2 + 1) + c.knee_to * (3 * u2 - 2 * u3) + c.knee_rate_to * tau * (u3 - u2);
    }
    case ContactKind::kFinal: return 0.5 * kDeg;  // rolls only when a straight leg no longer reaches
  }
  return 0.0;
}

// Foot pitch (toe up +) that rolls the foot about a marker at `pivot` (offset `m` from the
// ankle in the foot frame) until the ankle is `reach` from the hip; `ccw` picks the solution
// counter-clockwise of the pivot-hip line (toe rocker) rather than clockwise (heel rocker).
double PitchAbout(const Vec2& pivot, const Vec2& m, const Vec2& hip, double reach, bool ccw) {
  const Vec2 d = hip - pivot;
  const double len = d.norm(), r = m.norm();
  const double cos_g = std::clamp((len * len + r * r - reach * reach) / (2 * len * r), -1.0, 1.0);
  const double dir = std::atan2(d.y(), d.x()) + (ccw ? 1.0 : -1.0) * std::acos(cos_g);
  return std::remainder(dir - std::atan2(-m.y(), -m.x()), 2.0 * kPi);
}

constexpr double kStraightKnee_rad = 0.5 * kDeg;  // straightest knee a stance leg is given
constexpr double kMinFootPitch_rad = -75 * kDeg;   // steepest push-off (heel up)

// Pose of a leg in stance: the foot rolls on the heel marker (heel rocker: scheduled from heel
// contact to foot flat, longer while the hip is behind and out of reach), lies flat, or rolls on
// the toe marker once the leg with its desired knee flexion no longer reaches the hip.
// Joint angles (pose.q) only when need_angles; the points always.
LegPose StancePose(const Plan& plan, const Contact& c, double t, const Vec2& hip, int* unreachable,
                   bool need_angles = true) {
  const LegGeom& g = plan.geom;
  const FootMarkers& f = g.foot;
  const Vec2 heel_pivot(c.heel_x, f.heel_height_m());
  const Vec2 ankle_flat(c.heel_x - f.heel_m.x(), f.ankle_height_m);
  LegPose pose;
  double pitch = 0;
  if (t < c.t_ff) {
    const double u = std::clamp((t - c.t_hc) / (c.t_ff - c.t_hc), 0.0, 1.0);
    pitch = c.pitch_hc * (1.0 - Smooth3(u));
  }
  const double straight = g.Reach(kStraightKnee_rad);
  enum { kHeel, kFlat, kToe } pivot = kFlat;
  if (pitch > 0 || hip.x() < ankle_flat.x()) {  // on the heel: the foot comes down no faster than the leg reaches
    pivot = kHeel;
    const Vec2 ankle = heel_pivot - Rot(pitch, f.heel_m);
    if ((hip - ankle).squaredNorm() > straight * straight)
      pitch = std::max(pitch, PitchAbout(heel_pivot, f.heel_m, hip, straight, false));
  } else if (t > c.t_rock) {
    const double reach = g.Reach(RockKnee(plan, c, t));
    if ((hip - ankle_flat).squaredNorm() > reach * reach) {
      pivot = kToe;
      pitch = std::clamp(PitchAbout(ankle_flat + f.toe_m, f.toe_m, hip, reach, true), kMinFootPitch_rad, 0.0);
    }
  }
  const double cp = std::cos(pitch), sp = std::sin(pitch);
  auto rotated = [cp, sp](const Vec2& m) { return Vec2(cp * m.x() - sp * m.y(), sp * m.x() + cp * m.y()); };
  pose.ankle = pivot == kHeel  ? Vec2(heel_pivot - rotated(f.heel_m))
               : pivot == kToe ? Vec2(ankle_flat + f.toe_m - rotated(f.toe_m))
                               : ankle_flat;
  double thigh = 0, knee = 0;
  const bool reached = need_angles ? KneeIk(g, hip, pose.ankle, &thigh, &knee) : KneePoint(g, hip, pose.ankle, &pose.knee);
  if (!reached && unreachable) {
    ++*unreachable;
  }
  if (need_angles) {
    pose.knee = hip + g.l_thigh * Vec2(std::sin(thigh), -std::cos(thigh));
    pose.q = {thigh, knee, pitch - (thigh - knee)};
  }
  pose.pitch = pitch;
  pose.heel = pose.ankle + rotated(f.heel_m);
  pose.mt5 = pose.ankle + rotated(f.mt5_m);
  pose.toe = pose.ankle + rotated(f.toe_m);
  return pose;
}

constexpr double kToeClearance_m = 0.006;  // least toe-marker lift above its flat-foot height in mid-swing
constexpr double kGuardSoftness_m = 0.0005;  // rounding of the guards' onset
constexpr double kHeelApproach_m_s = 0.08;  // least descent speed of the heel marker onto the floor
constexpr double kHeelApproachCap_m = 0.006;  // the heel guard acts only this close

// Desired swing angles at time t (see SwingPlan).
Angles SwingAngles(const Plan& plan, const SwingPlan& w, double t) {
  const GaitCurves& g = plan.curves[w.curves];
  const double s = g.stance_fraction;
  const double u = (t - w.t_to) / (w.t_hc - w.t_to);
  Angles c;
  g.Eval(s + (1.0 - s) * u, &c, nullptr);
  Angles q;
  for (int j = 0; j < 3; ++j) {
    const double chord = w.curve_to[j] + (w.curve_hc[j] - w.curve_to[j]) * u;
    q[j] = w.start[j] + (w.end[j] - w.start[j]) * u + w.shape_gain[j] * (c[j] - chord);
  }
  const double ts = t - w.t_to;
  if (ts < w.tau_start) {
    const double v = ts / w.tau_start;
    const double h10 = v * (1 - v) * (1 - v);  // zero value at both ends, unit slope at toe-off
    for (int j = 0; j < 3; ++j) q[j] += w.start_rate_fix[j] * w.tau_start * h10;
  }
  return q;
}

// Swing pose: forward kinematics of the desired angles. Two guards act on the ankle only (so
// thigh and knee keep their curves): the heel comes down onto the floor from above, and the toe
// marker clears the floor (this one wins); each moves the foot just enough (C1 ramps).
LegPose SwingPose(const Plan& plan, const SwingPlan& w, double t, const Vec2& hip) {
  const Angles q = SwingAngles(plan, w, t);
  LegPose pose = Forward(plan.geom, hip, q);
  const FootMarkers& f = plan.geom.foot;
  const double e = kGuardSoftness_m;
  auto ramp = [e](double deficit) {  // C1 version of max(0, deficit - e/2)
    return deficit <= 0 ? 0.0 : deficit < 2 * e ? deficit * deficit / (4 * e) : deficit - e;
  };
  // Heel: comes down onto the floor, never from below: at least its flat-foot height plus a line
  // descending at kHeelApproach_m_s to heel contact; plantarflexion lifts it.
  const double line = std::min(kHeelApproachCap_m, kHeelApproach_m_s * (w.t_hc - t));
  const double heel_lift = ramp(f.heel_height_m() + line - pose.heel.y());
  const double heel_lever = pose.ankle.x() - pose.heel.x();  // d(heel height)/d(-pitch)
  if (heel_lift > 0 && heel_lever > 1e-3) {
    pose.q[kAnkle] -= heel_lift / heel_lever;
    PlaceFoot(plan.geom, pose.pitch - heel_lift / heel_lever, &pose);
  }
  // Toe: at least its flat-foot height plus the clearance (fading in after toe-off and out before
  // heel contact); dorsiflexion lifts it.
  const double u = (t - w.t_to) / (w.t_hc - w.t_to);
  const double window = Smooth3(std::clamp(u / 0.3, 0.0, 1.0)) * Smooth3(std::clamp((1.0 - u) / 0.3, 0.0, 1.0));
  const double toe_lift = ramp(f.toe_height_m() + (kToeClearance_m + e) * window - pose.toe.y());
  const double toe_lever = pose.toe.x() - pose.ankle.x();  // d(toe height)/d(pitch)
  if (toe_lift > 0 && toe_lever > 1e-3) {
    pose.q[kAnkle] += toe_lift / toe_lever;
    PlaceFoot(plan.geom, pose.pitch + toe_lift / toe_lever, &pose);
  }
  return pose;
}

// Heel marker relative to the hip, and foot pitch, in the desired posture at heel contact.
struct ContactPosture {
  Vec2 heel_from_hip;
  double pitch = 0;
};
ContactPosture PostureAtContact(const Plan& plan, int curves) {
  Angles q;
  plan.curves[curves].Eval(0.0, &q, nullptr);
  const LegPose pose = Forward(plan.geom, Vec2(0, 0), q);
  return {pose.heel, pose.pitch};
}

// Finishes the swings: start posture (the stance posture at toe-off), end posture (the curves' at
// heel contact unless constrained), and the rate correction at toe-off.
void PlanSwingEnds(Plan* plan) {
  for (LegPlan& leg : plan->legs) {
    for (size_t k = 0; k < leg.swings.size(); ++k) {
      SwingPlan& w = leg.swings[k];
      const Contact& c = leg.contacts[k];
      const double dur = w.t_hc - w.t_to;
      w.tau_start = 0.5 * dur;
      const double h = 1e-4;
      const int li = static_cast<int>(&leg - &plan->legs[0]);
      const LegPose p1 = StancePose(*plan, c, w.t_to, plan->hip.LegHip(li, w.t_to), nullptr);
      const LegPose p0 = StancePose(*plan, c, w.t_to - h, plan->hip.LegHip(li, w.t_to - h), nullptr);
      const GaitCurves& g = plan->curves[w.curves];
      const double s = g.stance_fraction;
      Angles c_to, dc_to, c_hc;
      g.Eval(s, &c_to, &dc_to);
      g.Eval(1.0, &c_hc, nullptr);
      w.start = p1.q;
      w.curve_to = c_to;
      w.curve_hc = c_hc;
      if (!w.constrained_end) w.end = c_hc;
      for (int j = 0; j < 3; ++j) {
        // Swing rate at toe-off without the fix: chord plus the shape's slope, per second.
        const double shape_slope = dc_to[j] * (1.0 - s) - (c_hc[j] - c_to[j]);
        const double rate = ((w.end[j] - w.start[j]) + w.shape_gain[j] * shape_slope) / dur;
        w.start_rate_fix[j] = (p1.q[j] - p0.q[j]) / h - rate;
      }
    }
  }
}

// A heel contact, for the pelvis height pattern.
struct ContactRef {
  double t;
  int leg, index;
};

// Crest of the pelvis between t0 and t1 above the chord y0..y1, over a stance foot whose ankle is
// at ankle_x: the normative excursion, limited to what the stance leg reaches.
double PelvisBump(const Plan& plan, int leg, double t0, double t1, double y0, double y1, double ankle_x,
                  double knee_cap_rad) {
  const LegGeom& g = plan.geom;
  const double reach = g.Reach(knee_cap_rad);
  const double speed = (plan.hip.X(t1) - plan.hip.X(t0)) / (t1 - t0);
  const double dx = plan.hip.LegHipX(leg, 0.5 * (t0 + t1)) - ankle_x;
  const double cap = g.foot.ankle_height_m + std::sqrt(std::max(0.0, reach * reach - dx * dx)) - 5e-4;
  const double mid = 0.5 * (y0 + y1);
  return std::min(PelvisExcursion_m(speed), cap - mid);
}

// Pelvis height pieces through every heel contact (heights given in y_hc, by contact).
void PlanPelvisHeight(Plan* plan, const std::vector<ContactRef>& hcs, const std::vector<double>& y_hc,
                      double knee_cap_rad) {
  for (const ContactRef& r : hcs) plan->hip.dip_t.push_back(r.t);
  for (size_t k = 0; k + 1 < hcs.size(); ++k) {
    YPiece p;
    p.t0 = hcs[k].t;
    p.t1 = hcs[k + 1].t;
    p.y0 = y_hc[k];
    p.y1 = y_hc[k + 1];
    const Contact& c = plan->legs[hcs[k].leg].contacts[hcs[k].index];
    p.bump = PelvisBump(*plan, hcs[k].leg, p.t0, p.t1, p.y0, p.y1, c.heel_x - plan->geom.foot.heel_m.x(), knee_cap_rad);
    plan->hip.y.push_back(p);
  }
}

// Depth of the pelvis dip after heel contact such that at the next toe-off the trailing leg, in its
// desired posture, puts its toe marker on the floor (t_hc: a heel contact of steady walking).
void PlanLoadingDip(Plan* plan, int curves, double t_hc) {
  const GaitCurves& g = plan->curves[curves];
  Angles q_to;
  g.Eval(g.stance_fraction, &q_to, nullptr);
  const double y_needed = plan->geom.foot.toe_height_m() - Forward(plan->geom, Vec2(0, 0), q_to).toe.y();
  const double ds_s = (g.stance_fraction - 0.5) * plan->stride_s;
  const double w = std::sin(kPi * std::min(ds_s / plan->hip.dip_s, 0.5));
  plan->hip.dip_m = std::clamp((plan->hip.Pattern(t_hc + ds_s) - y_needed) / (w * w), 0.0, kMaxDip_m);
}

// Heel-contact point and pelvis height for an unconstrained landing of contact c at t.
void PlaceContact(Plan* plan, int leg, Contact* c, int curves, double* y_hc) {
  const ContactPosture post = PostureAtContact(*plan, curves);
  c->heel_x = plan->hip.LegHipX(leg, c->t_hc) + post.heel_from_hip.x();
  c->pitch_hc = post.pitch;
  *y_hc = plan->geom.foot.heel_height_m() - post.heel_from_hip.y();
}

double StandHeight(const Plan& plan, double lead_m) {
  const double r = plan.geom.Reach(plan.stand_knee_rad);
  return plan.geom.foot.ankle_height_m + std::sqrt(r * r - lead_m * lead_m);
}

// Lateral sway knots: over the right foot in mid right single support, over the left in mid left
// single support, centred while standing.
void PlanSway(Plan* plan, double t_walk_start, double t_walk_end) {
  std::vector<Knot> z;
  if (std::isfinite(t_walk_start)) z.push_back({t_walk_start, 0.0});
  for (int leg = 0; leg < 2; ++leg)
    for (const SwingPlan& w : plan->legs[leg].swings)
      z.push_back({0.5 * (w.t_to + w.t_hc), leg == 0 ? -1.0 : 1.0});  // right swings: over the left
  if (std::isfinite(t_walk_end)) z.push_back({t_walk_end, 0.0});
  std::sort(z.begin(), z.end(), [](const Knot& a, const Knot& b) { return a.t < b.t; });
  plan->hip.z = z;
}

// Pelvic rotation knots at every heel contact; zero while standing (before t_still_before, after
// t_still_after, and at the final heel contact that brings the feet together).
void PlanPelvisRotation(Plan* plan, const std::vector<ContactRef>& hcs, double t_still_before, double t_still_after) {
  std::vector<Knot> k;
  if (std::isfinite(t_still_before)) k.push_back({t_still_before, 0.0});
  for (const ContactRef& r : hcs) {
    const Contact& c = plan->legs[r.leg].contacts[r.index];
    if (c.kind == ContactKind::kFinal && std::isfinite(t_still_after) && r.leg == 0) {
      k.push_back({r.t, 0.0});  // feet together: square pelvis
      continue;
    }
    const double v = r.index > 0 ? plan->curves[plan->legs[r.leg].swings[r.index - 1].curves].speed_m_s
                                 : plan->curves[0].speed_m_s;
    k.push_back({r.t, (r.leg == 0 ? 1.0 : -1.0) * PelvicRotation_rad(v)});
  }
  if (std::isfinite(t_still_after)) k.push_back({t_still_after, 0.0});
  plan->hip.rot = k;
}

std::vector<ContactRef> SortedContacts(const Plan& plan) {
  std::vector<ContactRef> hcs;
  for (int leg = 0; leg < 2; ++leg)
    for (size_t i = 0; i < plan.legs[leg].contacts.size(); ++i)
      if (std::isfinite(plan.legs[leg].contacts[i].t_hc))
        hcs.push_back({plan.legs[leg].contacts[i].t_hc, leg, static_cast<int>(i)});
  std::sort(hcs.begin(), hcs.end(), [](const ContactRef& a, const ContactRef& b) { return a.t < b.t; });
  return hcs;
}

// Per-trial numbers drawn on top of the subject's style.
struct TrialDraw {
  double stride_s;   // steady stride time
  double speed_m_s;  // steady walking speed
  double phase;      // right-stride phase at t = 0 (steady trials), 0..1
  double x0_m;       // pelvis x at t = 0 (standing position for initiation)
};

// Steady walking: about 2.5 strides, starting at a random phase of the right stride.
void PlanSteady(Plan* plan, const TrialDraw& d) {
  const double T = d.stride_s;
  plan->stride_s = T;
  const int g0 = AddCurves(plan, d.speed_m_s);
  const double s = plan->curves[g0].stance_fraction;
  plan->duration_s = 2.0 * T + 0.6;
  plan->hip.x = {XPiece{XPiece::kLinear, -kInf, kInf, d.x0_m, d.speed_m_s, 0}};  // x0 at t = 0
  const double t_r0 = -d.phase * T;
  for (int leg = 0; leg < 2; ++leg) {
    LegPlan& lp = plan->legs[leg];
    const double first = t_r0 + (leg == 0 ? -2.0 : -1.5) * T;
    for (double t = first; t < plan->duration_s + 2 * T; t += T) lp.contacts.push_back(WalkContact(*plan, t, t + s * T, g0));
    for (size_t k = 0; k + 1 < lp.contacts.size(); ++k) {
      SwingPlan w;
      w.t_to = lp.contacts[k].t_to;
      w.t_hc = lp.contacts[k + 1].t_hc;
      w.curves = g0;
      lp.swings.push_back(w);
    }
  }
  const std::vector<ContactRef> hcs = SortedContacts(*plan);
  PlanPelvisRotation(plan, hcs, -kInf, kInf);
  std::vector<double> y(hcs.size());
  for (size_t k = 0; k < hcs.size(); ++k)
    PlaceContact(plan, hcs[k].leg, &plan->legs[hcs[k].leg].contacts[hcs[k].index], g0, &y[k]);
  PlanPelvisHeight(plan, hcs, y, 4 * kDeg);
  PlanLoadingDip(plan, g0, hcs[hcs.size() / 2].t);
  PlanSway(plan, -kInf, kInf);
  PlanSwingEnds(plan);
}

// The first step leaves from beside the other foot with the thigh already flexed: it flexes the
// thigh faster and the knee less than a walking swing, or the foot would move backwards.
constexpr Angles kFirstStepShapeGain = {1.5, 0.5, 1.0};

// Gait initiation: quiet standing, then the right foot steps first; two more steps follow.
void PlanInitiation(Plan* plan, const TrialDraw& d, Rng* rng) {
  const double T = d.stride_s;
  plan->stride_s = T;
  const int g0 = AddCurves(plan, d.speed_m_s);
  const double s = plan->curves[g0].stance_fraction;
  const double t_on = rng->Uniform(0.6, 1.0);          // end of quiet standing
  const double to_r1 = t_on + rng->Uniform(0.50, 0.60);  // anticipatory phase, then right toe-off
  const double sw = (1.0 - s) * T, ds = (s - 0.5) * T;
  const double hc_r1 = to_r1 + 1.05 * sw;
  const double to_l1 = hc_r1 + 1.2 * ds;
  const double hc_l1 = to_l1 + sw;
  plan->duration_s = hc_l1 + ds + sw + 0.4;  // through the second right swing

  // Pelvis: standing, accelerating to the walking speed by the second heel contact (later for fast
  // walking, so that the left foot, still where it stood, reaches the pelvis until it leaves).
  const double ankle_x = d.x0_m - plan->stand_lead_m;
  const double t_walking = t_on + std::max(hc_l1 - t_on, 0.6 + 1.0 * d.speed_m_s);
  plan->hip.x = {XPiece{XPiece::kConst, -kInf, t_on, d.x0_m, 0, 0},
                 XPiece{XPiece::kRamp, t_on, t_walking, d.x0_m, d.speed_m_s, 0}};

  // Contacts: standing start for both feet, then steady steps.
  const double heel_x = ankle_x + plan->geom.foot.heel_m.x();
  const double to_r2 = hc_l1 + ds, hc_r2 = to_r2 + sw;
  for (int leg = 0; leg < 2; ++leg) {
    LegPlan& lp = plan->legs[leg];
    Contact c0;
    c0.kind = ContactKind::kStandStart;
    c0.t_to = leg == 0 ? to_r1 : to_l1;
    c0.heel_x = heel_x;
    c0.t_rock = t_on;
    c0.t_ramp = leg == 0 ? std::max(t_on + 0.05, to_r1 - 0.3) : hc_r1 - 0.1;
    lp.contacts.push_back(c0);
    std::vector<std::pair<double, double>> steps;  // heel contact, toe-off
    if (leg == 0) steps.push_back({hc_r1, to_r2});
    for (double t = leg == 0 ? hc_r2 : hc_l1; t < plan->duration_s + 2 * T; t += T) steps.push_back({t, t + s * T});
    for (const auto& [hc, to] : steps) lp.contacts.push_back(WalkContact(*plan, hc, to, g0));
  }
  // Curves per swing from the pelvis speed over it (accelerating steps walk slower).
  for (int leg = 0; leg < 2; ++leg) {
    LegPlan& lp = plan->legs[leg];
    for (size_t k = 0; k + 1 < lp.contacts.size(); ++k) {
      SwingPlan w;
      w.t_to = lp.contacts[k].t_to;
      w.t_hc = lp.contacts[k + 1].t_hc;
      const double v = (plan->hip.X(w.t_hc) - plan->hip.X(w.t_to)) / (w.t_hc - w.t_to);
      w.curves = std::abs(v - d.speed_m_s) < 1e-6 ? g0 : AddCurves(plan, v);
      if (leg == 0 && k == 0) w.shape_gain = kFirstStepShapeGain;
      lp.contacts[k].curves = w.curves;
      lp.swings.push_back(w);
    }
  }
  for (int leg = 0; leg < 2; ++leg) {  // knee at the first toe-off, for the standing-start ramp
    Contact& c0 = plan->legs[leg].contacts[0];
    const SwingPlan& w = plan->legs[leg].swings[0];
    const GaitCurves& g = plan->curves[w.curves];
    Angles q, dq;
    g.Eval(g.stance_fraction, &q, &dq);
    c0.knee_to = q[kKnee];
    c0.knee_rate_to = dq[kKnee] * (1.0 - g.stance_fraction) / (w.t_hc - w.t_to);
  }
  const std::vector<ContactRef> hcs = SortedContacts(*plan);
  PlanPelvisRotation(plan, hcs, t_on, kInf);
  std::vector<double> y(hcs.size());
  for (size_t k = 0; k < hcs.size(); ++k) {
    const ContactRef& r = hcs[k];
    const int curves = plan->legs[r.leg].swings[r.index - 1].curves;
    PlaceContact(plan, r.leg, &plan->legs[r.leg].contacts[r.index], curves, &y[k]);
  }
  const double y_stand = StandHeight(*plan, plan->stand_lead_m);
  const double bump = PelvisBump(*plan, 1, t_on, hcs.front().t, y_stand, y.front(), ankle_x, 4 * kDeg);
  plan->hip.y.push_back(YPiece{t_on, hcs.front().t, y_stand, y.front(), std::max(0.0, bump)});
  PlanPelvisHeight(plan, hcs, y, 4 * kDeg);
  PlanLoadingDip(plan, g0, hcs[hcs.size() - 3].t);
  PlanSway(plan, t_on, kInf);
  PlanSwingEnds(plan);
}

constexpr double kMinLandingPitch_rad = 5 * kDeg;  // the heel lands first, toe up at least this

// Gait termination: 1.5 strides of steady walking, a shorter left step while slowing down, the
// right foot placed beside the left, quiet standing.
void PlanTermination(Plan* plan, const TrialDraw& d, Rng* rng) {
  const double T = d.stride_s;
  plan->stride_s = T;
  const int g0 = AddCurves(plan, d.speed_m_s);
  const double s = plan->curves[g0].stance_fraction;
  const double sw = (1.0 - s) * T, ds = (s - 0.5) * T;
  const double t_d = 1.5 * T;            // right heel contact where slowing down starts
  const double t_l = t_d + 0.5 * T;      // last left heel contact
  const double to_f = t_l + 1.1 * ds;    // right toe-off of the final step
  const double hc_f = to_f + 1.1 * sw;   // right foot placed beside the left
  const double t_rest = hc_f + rng->Uniform(0.55, 0.70);
  plan->duration_s = t_rest + rng->Uniform(0.55, 0.70);
  const double beside_m = rng->Normal(0.008);  // right heel ahead of the left at the end

  // Contacts: steady up to t_d (right) and t_l (left), then the final ones.
  for (int leg = 0; leg < 2; ++leg) {
    LegPlan& lp = plan->legs[leg];
    const double last = leg == 0 ? t_d : t_l;
    for (double t = last - 3 * T; t <= last + 1e-9; t += T) lp.contacts.push_back(WalkContact(*plan, t, t + s * T, g0));
    if (leg == 0) {
      lp.contacts.back().t_to = to_f;
      Contact f;
      f.kind = ContactKind::kFinal;
      f.t_hc = hc_f;
      f.t_ff = hc_f + plan->foot_flat_fraction * T;
      lp.contacts.push_back(f);
    } else {
      lp.contacts.back().kind = ContactKind::kFinal;
      lp.contacts.back().t_to = kInf;
    }
    for (size_t k = 0; k + 1 < lp.contacts.size(); ++k) {
      SwingPlan w;
      w.t_to = lp.contacts[k].t_to;
      w.t_hc = lp.contacts[k + 1].t_hc;
      w.curves = g0;
      lp.swings.push_back(w);
    }
  }

  // Pelvis: steady, then a quintic slow-down to rest over the feet. The rest position follows
  // from the last left contact point, which follows from the pelvis position at that contact.
  const double x_d = d.x0_m + d.speed_m_s * t_d;
  const double tau = t_rest - t_d;
  const double m = d.speed_m_s * tau;
  const double lead = plan->stand_lead_m - plan->geom.foot.heel_m.x();  // rest hip ahead of the heels
  LegPlan& left = plan->legs[1];
  SwingPlan& last_left = left.swings.back();
  const double u_l = (t_l - t_d) / tau;
  const double u3 = u_l * u_l * u_l;
  const double b_l = u3 * (10 - 15 * u_l + 6 * u_l * u_l);
  const double h_l = u_l - 6 * u3 + 8 * u3 * u_l - 3 * u3 * u_l * u_l;
  plan->hip.x = {XPiece{XPiece::kLinear, -kInf, t_d, d.x0_m, d.speed_m_s, 0},
                 XPiece{XPiece::kQuintic, t_d, t_rest, x_d, d.speed_m_s, 0},
                 XPiece{XPiece::kConst, t_rest, kInf, 0, 0, 0}};
  const int g_left = AddCurves(plan, d.speed_m_s);
  for (int iter = 0; iter < 3; ++iter) {  // the left step's speed depends on the rest position
    const double heel_dx = PostureAtContact(*plan, g_left).heel_from_hip.x() +
                           plan->hip.half_width_m * std::sin(PelvicRotation_rad(plan->curves[g_left].speed_m_s));
    const double dist = (m * h_l + heel_dx + lead) / (1.0 - b_l);
    plan->hip.x[1].dist = dist;
    plan->hip.x[2].x0 = x_d + dist;
    const double v = (plan->hip.X(last_left.t_hc) - plan->hip.X(last_left.t_to)) / (last_left.t_hc - last_left.t_to);
    plan->curves[g_left] = MakeCurves(*plan, v);
  }
  last_left.curves = g_left;
  left.contacts[left.contacts.size() - 2].curves = g_left;
  // Other swings during the slow-down walk at their own speeds.
  LegPlan& right = plan->legs[0];
  SwingPlan& final_swing = right.swings.back();
  {
    const double v = (plan->hip.X(final_swing.t_hc) - plan->hip.X(final_swing.t_to)) / (final_swing.t_hc - final_swing.t_to);
    final_swing.curves = AddCurves(plan, v);
    right.contacts[right.contacts.size() - 2].curves = final_swing.curves;
  }

  // Contact points and pelvis heights.
  const std::vector<ContactRef> hcs = SortedContacts(*plan);
  PlanPelvisRotation(plan, hcs, -kInf, t_rest);
  std::vector<double> y(hcs.size());
  for (size_t k = 0; k < hcs.size(); ++k) {
    const ContactRef& r = hcs[k];
    Contact& c = plan->legs[r.leg].contacts[r.index];
    if (r.index == 0) {  // first contacts: posture of the steady gait
      PlaceContact(plan, r.leg, &c, g0, &y[k]);
      continue;
    }
    const SwingPlan& w = plan->legs[r.leg].swings[r.index - 1];
    if (!(r.leg == 0 && c.kind == ContactKind::kFinal)) {
      PlaceContact(plan, r.leg, &c, w.curves, &y[k]);
      continue;
    }
    // Final right landing beside the left foot: the pelvis height puts the heel on the floor with
    // the desired knee flexion, and the swing ends in that posture.
    c.heel_x = left.contacts.back().heel_x + beside_m;
    const GaitCurves& g = plan->curves[w.curves];
    Angles q;
    g.Eval(0.0, &q, nullptr);
    const Vec2 hip_xy(plan->hip.LegHipX(0, c.t_hc), 0.0);
    const double reach = plan->geom.Reach(q[kKnee]);
    double pitch = Forward(plan->geom, Vec2(0, 0), q).pitch;
    Vec2 ankle;
    double thigh = 0, knee = 0;
    for (int iter = 0; iter < 4; ++iter) {
      ankle = Vec2(c.heel_x, plan->geom.foot.heel_height_m()) - Rot(pitch, plan->geom.foot.heel_m);
      const double dx = ankle.x() - hip_xy.x();
      const double hip_y = ankle.y() + std::sqrt(std::max(0.0, reach * reach - dx * dx));
      KneeIk(plan->geom, Vec2(hip_xy.x(), hip_y), ankle, &thigh, &knee);
      pitch = std::max(thigh - knee + q[kAnkle], kMinLandingPitch_rad);
      y[k] = hip_y;
    }
    c.pitch_hc = pitch;
    SwingPlan& fw = plan->legs[0].swings.back();
    fw.end = {thigh, knee, pitch - thigh + knee};
    fw.constrained_end = true;
  }
  // Standing height both legs reach from the final heel contact to rest.
  double lead_max = 0;
  for (int leg = 0; leg < 2; ++leg) {
    const double ankle = plan->legs[leg].contacts.back().heel_x - plan->geom.foot.heel_m.x();
    lead_max = std::max({lead_max, std::abs(plan->hip.LegHipX(leg, hc_f) - ankle),
                         std::abs(plan->hip.LegHipX(leg, t_rest) - ankle)});
  }
  const double y_stand = StandHeight(*plan, lead_max);
  PlanPelvisHeight(plan, hcs, y, 4 * kDeg);
  plan->hip.y.push_back(YPiece{hc_f, t_rest, y.back(), y_stand, 0.0});
  PlanLoadingDip(plan, g0, hcs[2].t);
  PlanSway(plan, -kInf, t_rest);
  PlanSwingEnds(plan);
}

// ---------------------------------------------------------------------------------------------
// Rendering markers.

constexpr int kNumSynthMarkers = 15;
const char* const kMarkerLabels[kNumSynthMarkers] = {"RGT",  "LGT",  "RKNE", "LKNE", "RANK",
                                                     "LANK", "RHEE", "LHEE", "RMT5", "LMT5",
                                                     "RTOE", "LTOE", "RSHO", "LSHO", "BACK"};

// Where each leg is at time t; a cursor per leg walks its contacts and swings forward in time.
struct LegCursor {
  size_t k = 0;  // contact index
  LegPose Pose(const Plan& plan, const LegPlan& leg, double t, const Vec2& hip, int* unreachable) {
    while (k + 1 < leg.contacts.size() && t >= leg.contacts[k + 1].t_hc) ++k;
    const Contact& c = leg.contacts[k];
    if (t <= c.t_to || k >= leg.swings.size()) return StancePose(plan, c, t, hip, unreachable, false);
    return SwingPose(plan, leg.swings[k], t, hip);
  }
};

Recording Render(const Plan& plan, const SynthSubject& subj, int* unreachable) {
  Recording rec;
  MarkerData md;
  md.labels.assign(kMarkerLabels, kMarkerLabels + kNumSynthMarkers);
  md.rate_hz = kSynthRate_hz;
  md.first_time_s = 0;
  md.num_frames = static_cast<int>(std::floor(plan.duration_s * kSynthRate_hz)) + 1;
  md.xyz_m.resize(static_cast<size_t>(md.num_frames) * kNumSynthMarkers);

  const double h = subj.height_m;
  const double hip_z = 0.5 * subj.body.hip_width_m;
  const double knee_z = 0.058 * h;
  const double foot_z = 0.5 * subj.style.step_width_m;
  const double ankle_z = foot_z + 0.02 * h;
  const double mt5_z = foot_z + 0.45 * subj.body.foot_width_m;
  const double toe_z = foot_z - 0.1 * subj.body.foot_width_m;
  const double sho_z = 0.5 * subj.body.shoulder_width_m;
  const Vec2 shoulder_local(0.0, subj.body.shoulder_height_m + 0.02 * h);  // acromion markers
  const Vec2 back_local(-0.06 * h, 0.18 * h);                               // T10 spinous process
  const Vec2 sho = Rot(-plan.trunk_lean_rad, shoulder_local);
  const Vec2 back = Rot(-plan.trunk_lean_rad, back_local);

  std::array<LegCursor, 2> cursors;
  for (int i = 0; i < md.num_frames; ++i) {
    const double t = i / kSynthRate_hz;
    Vec2 hip;
    std::array<Vec2, 2> leg_hip;
    plan.hip.Hips(t, &hip, &leg_hip);
    const double zp = plan.hip.Z(t);
    Eigen::Vector3d* row = &md.xyz_m[static_cast<size_t>(i) * kNumSynthMarkers];
    for (int leg = 0; leg < 2; ++leg) {
      const LegPose p = cursors[leg].Pose(plan, plan.legs[leg], t, leg_hip[leg], unreachable);
      const double side = leg == 0 ? 1.0 : -1.0;
      row[0 + leg] = {leg_hip[leg].x(), leg_hip[leg].y(), side * hip_z + zp};
      row[2 + leg] = {p.knee.x(), p.knee.y(), side * knee_z + 0.5 * zp};
      row[4 + leg] = {p.ankle.x(), p.ankle.y(), side * ankle_z};
      row[6 + leg] = {p.heel.x(), p.heel.y(), side * foot_z};
      row[8 + leg] = {p.mt5.x(), p.mt5.y(), side * mt5_z};
      row[10 + leg] = {p.toe.x(), p.toe.y(), side * toe_z};
      row[12 + leg] = {hip.x() + sho.x(), hip.y() + sho.y(), side * sho_z + zp};
    }
    row[14] = {hip.x() + back.x(), hip.y() + back.y(), zp};
  }

  const double t_last = (md.num_frames - 1) / kSynthRate_hz;
  for (int leg = 0; leg < 2; ++leg) {
    const Side side = leg == 0 ? Side::kRight : Side::kLeft;
    for (const Contact& c : plan.legs[leg].contacts) {
      if (c.t_hc >= 0 && c.t_hc <= t_last)
        rec.file_events.push_back({side, EventType::kHeelContact, c.t_hc, EventSource::kSynthesized});
      if (c.t_to >= 0 && c.t_to <= t_last)
        rec.file_events.push_back({side, EventType::kToeOff, c.t_to, EventSource::kSynthesized});
    }
  }
  std::sort(rec.file_events.begin(), rec.file_events.end(),
            [](const GaitEvent& a, const GaitEvent& b) { return a.time_s < b.time_s; });
  rec.markers = std::move(md);
  return rec;
}

std::string CadenceText(double cadence_spm) {
  char buf[32];
  if (std::abs(cadence_spm - std::round(cadence_spm)) < 1e-9)
    std::snprintf(buf, sizeof buf, "%d", static_cast<int>(std::round(cadence_spm)));
  else
    std::snprintf(buf, sizeof buf, "%.1f", cadence_spm);
  return buf;
}

const char* ConditionName(Condition c) {
  switch (c) {
    case Condition::kSteady: return "steady";
    case Condition::kInitiation: return "initiation";
    case Condition::kTermination: return "termination";
  }
  return "steady";
}

}  // namespace

double NormativeStepLength_m(double cadence_spm, double height_m) {
  return kWalkRatio_per_spm * height_m * cadence_spm;
}

double NormativeSpeed_m_s(double cadence_spm, double height_m) {
  return NormativeStepLength_m(cadence_spm, height_m) * cadence_spm / 60.0;
}

// Stance falls from about 63.5 % of the stride near 0.5 m/s to 59 % near 1.8 m/s: Hebenstreit F
// et al. (2015) Effect of walking speed on gait sub phase durations, Hum Mov Sci 43:118-124;
// Perry & Burnfield (2010) and Kirtley C, Clinical Gait Analysis (2006): about 60-62 % at free speed.
double NormativeStanceFraction(double speed_m_s) { return 0.655 - 0.036 * speed_m_s; }

SynthSubject MakeSynthSubject(std::string id, double height_m, double mass_kg, const SynthStyle& style) {
  SynthSubject s;
  s.id = std::move(id);
  s.height_m = height_m;
  s.mass_kg = mass_kg;
  s.body = MaleBodySegments(height_m, mass_kg);
  s.style = style;
  // Foot markers from the foot length (de Leva): lateral malleolus 23 % of the foot length in
  // front of the heel, marker centres 7 mm off the skin; heights as fractions of stature.
  const double lf = s.body.foot.length_m;
  const double ankle_from_heel = 0.23 * lf;
  FootMarkers& f = s.foot;
  f.ankle_height_m = s.body.ankle_height_m;
  f.heel_m = Vec2(-ankle_from_heel - 0.007, 0.018 * height_m - f.ankle_height_m);
  f.mt5_m = Vec2(0.70 * lf - ankle_from_heel, 0.013 * height_m - f.ankle_height_m);
  f.toe_m = Vec2(0.95 * lf - ankle_from_heel, 0.014 * height_m - f.ankle_height_m);
  return s;
}

std::vector<SynthSubject> BuiltinSubjects(uint64_t seed) {
  // Sano & Wada, section II-A: six males, 1.74 (0.05) m, 65.9 (9.2) kg. Draw standard scores
  // (mass correlated with stature), then standardise them so that the six reproduce the reported
  // mean and SD exactly.
  constexpr int kN = 6;
  constexpr double kMeanHeight_m = 1.74, kSdHeight_m = 0.05, kMeanMass_kg = 65.9, kSdMass_kg = 9.2;
  constexpr double kHeightMassCorrelation = 0.6;
  Rng rng(MixSeed(seed, HashString("subjects")));
  std::array<double, kN> zh{}, zm{};
  for (int i = 0; i < kN; ++i) {
    zh[i] = rng.Normal();
    zm[i] = kHeightMassCorrelation * zh[i] + std::sqrt(1 - kHeightMassCorrelation * kHeightMassCorrelation) * rng.Normal();
  }
  auto standardise = [](std::array<double, kN>& z) {
    double mean = 0, ss = 0;
    for (double v : z) mean += v;
    mean /= kN;
    for (double v : z) ss += (v - mean) * (v - mean);
    const double sd = std::sqrt(ss / (kN - 1));
    for (double& v : z) v = (v - mean) / sd;
  };
  standardise(zh);
  standardise(zm);
  std::vector<SynthSubject> subjects;
  for (int i = 0; i < kN; ++i) {
    SynthStyle st;
    st.step_length_scale = 1.0 + rng.Normal(0.04);
    st.stance_fraction_offset = rng.Normal(0.008);
    st.thigh_offset_deg = rng.Normal(2.0);
    st.knee_gain = 1.0 + rng.Normal(0.04);
    st.knee_shift = rng.Normal(0.006);
    st.ankle_offset_deg = rng.Normal(2.0);
    st.trunk_lean_deg = 4.0 + rng.Normal(2.0);
    st.step_width_m = 0.09 + rng.Normal(0.015);
    st.pelvis_sway_m = 0.02 + rng.Normal(0.004);
    subjects.push_back(MakeSynthSubject("S" + std::to_string(i + 1), kMeanHeight_m + kSdHeight_m * zh[i],
                                        kMeanMass_kg + kSdMass_kg * zm[i], st));
  }
  return subjects;
}

std::vector<SynthTrialSpec> BuiltinTrialSpecs() {
  std::vector<SynthTrialSpec> specs;
  for (int s = 0; s < 6; ++s) {
    for (int c = 70; c <= 130; c += 5)
      for (int t = 1; t <= 5; ++t) specs.push_back({s, Condition::kSteady, static_cast<double>(c), t});
    for (int t = 1; t <= 3; ++t) specs.push_back({s, Condition::kInitiation, 100.0, t});
    for (int t = 1; t <= 3; ++t) specs.push_back({s, Condition::kTermination, 100.0, t});
  }
  return specs;
}

std::string TrialId(const SynthSubject& subject, const SynthTrialSpec& spec) {
  std::string id = subject.id + "_" + ConditionName(spec.condition);
  if (spec.condition == Condition::kSteady) id += "_" + CadenceText(spec.cadence_spm);
  return id + "_t" + std::to_string(spec.trial);
}

Recording SynthesizeTrial(const SynthSubject& subject, const SynthTrialSpec& spec, uint64_t seed) {
  if (!(spec.cadence_spm >= kSynthMinCadence_spm && spec.cadence_spm <= kSynthMaxCadence_spm)) {
    std::ostringstream os;
    os << "SynthesizeTrial: cadence " << spec.cadence_spm << " steps/min is outside the allowed "
       << kSynthMinCadence_spm << ".." << kSynthMaxCadence_spm << " steps/min";
    throw InputError("cadence_spm", os.str());
  }
  if (spec.trial < 1) {
    throw InputError("trial", "SynthesizeTrial: trial number " + std::to_string(spec.trial) +
                                  " is not allowed; trials count from 1");
  }
  const SynthStyle& st = subject.style;
  uint64_t key = MixSeed(seed, HashString(subject.id));
  key = MixSeed(key, static_cast<uint64_t>(spec.condition));
  key = MixSeed(key, static_cast<uint64_t>(std::llround(spec.cadence_spm * 1000)));
  key = MixSeed(key, static_cast<uint64_t>(spec.trial));
  Rng rng(key);

  Plan plan;
  plan.geom.l_thigh = subject.body.thigh.length_m;
  plan.geom.l_shank = subject.body.shank.length_m;
  plan.geom.foot = subject.foot;
  plan.style.thigh_offset_rad = (st.thigh_offset_deg + rng.Normal(0.8)) * kDeg;
  plan.style.knee_gain = st.knee_gain * (1.0 + rng.Normal(0.015));
  plan.style.knee_shift = st.knee_shift + rng.Normal(0.003);
  plan.style.ankle_offset_rad = (st.ankle_offset_deg + rng.Normal(1.0)) * kDeg;
  plan.stance_offset = st.stance_fraction_offset + rng.Normal(0.004);
  plan.hip.sway_m = std::max(0.0, st.pelvis_sway_m);

  // Metronome-paced stride with a small timing error; step length from the walk ratio.
  TrialDraw d;
  d.stride_s = 120.0 / spec.cadence_spm * (1.0 + rng.Normal(0.008));
  const double step_m = NormativeStepLength_m(spec.cadence_spm, subject.height_m) * st.step_length_scale *
                        (1.0 + rng.Normal(0.015));
  d.speed_m_s = 2.0 * step_m / d.stride_s;
  d.phase = rng.Uniform();
  d.x0_m = rng.Uniform(1.0, 1.5);
  plan.hip.half_width_m = 0.5 * subject.body.hip_width_m;
  plan.style.thigh_gain = SolveThighGain(
      plan.geom, plan.style, d.speed_m_s,
      std::clamp(NormativeStanceFraction(d.speed_m_s) + plan.stance_offset, 0.54, 0.70), d.stride_s,
      plan.hip.half_width_m);
  plan.hip.dip_s = 0.16 * d.stride_s;
  plan.trunk_lean_rad = (st.trunk_lean_deg + 1.5 * (d.speed_m_s - 1.0) + rng.Normal(0.5)) * kDeg;

  int unreachable = 0;
  switch (spec.condition) {
    case Condition::kSteady: PlanSteady(&plan, d); break;
    case Condition::kInitiation: PlanInitiation(&plan, d, &rng); break;
    case Condition::kTermination: PlanTermination(&plan, d, &rng); break;
  }
  Recording rec = Render(plan, subject, &unreachable);
  rec.id = TrialId(subject, spec);
  rec.source_path = "builtin:" + rec.id;
  rec.subject_info["height_m"] = subject.height_m;
  rec.subject_info["mass_kg"] = subject.mass_kg;
  rec.tags["subject"] = subject.id;
  rec.tags["condition"] = ConditionName(spec.condition);
  rec.tags["cadence_spm"] = FormatNumber(spec.cadence_spm);
  rec.tags["trial"] = std::to_string(spec.trial);
  if (unreachable > 0)
    rec.warnings.push_back("synthesizer: " + std::to_string(unreachable) +
                           " leg poses out of reach were straightened");
  return rec;
}

std::vector<Recording> SynthesizeLibrary(uint64_t seed) {
  const std::vector<SynthSubject> subjects = BuiltinSubjects(seed);
  const std::vector<SynthTrialSpec> specs = BuiltinTrialSpecs();
  std::vector<Recording> out;
  out.reserve(specs.size());
  for (const SynthTrialSpec& spec : specs) out.push_back(SynthesizeTrial(subjects.at(spec.subject), spec, seed));
  return out;
}

}  // namespace kneesim
