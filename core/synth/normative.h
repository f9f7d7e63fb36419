// Normative gait (internal to core/synth): the sagittal joint curves over the gait cycle and how
// they change with walking speed, as Fourier series; the pelvis' excursion and rotation. Sources
// are cited in normative.cpp beside the numbers; NormativeStepLength_m, NormativeSpeed_m_s and
// NormativeStanceFraction are public (synth.h).
#pragma once

#include <array>
#include <cmath>

#include "core/synth/detail.h"

namespace kneesim::synth_detail {

constexpr int kHarmonics = 10;    // Fourier harmonics per joint curve
constexpr int kFitSamples = 128;  // samples of the key-point interpolant for the Fourier fit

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

// Curves for walking at this speed with this stance fraction (toe-off phase).
GaitCurves BuildCurves(double speed_m_s, double stance_fraction, const CurveStyle& style);

// Vertical excursion of the pelvis, trough at heel contact to crest at mid-stance (m).
double PelvisExcursion_m(double speed_m_s);
// Pelvic rotation towards the leading leg at heel contact (rad).
double PelvicRotation_rad(double speed_m_s);

}  // namespace kneesim::synth_detail
