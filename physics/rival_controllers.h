// Controllers from the literature that the paper argues against or that real powered knees ship
// with, each fitted once on a trial library (FitRivalControllers) and run through the same
// KneeTarget interface (controllers.h) as the paper's:
//
//  impedance  finite-state impedance control of the swing (Sup, Bohara & Goldfarb, IJRR 27(2) 2008;
//             IEEE/ASME Trans. Mechatron. 14(6) 2009; the Open-Source Leg's swing flexion and
//             swing extension states): tau = -k_s (q3 - theta_s) - b_s q3_dot in state s, the
//             state chosen from the knee's angle and velocity (swing flexion while the knee flexes,
//             q3_dot < 0, and is less flexed than switch_flexion_rad; swing extension otherwise).
//             No trajectory: the Eq. (21) servo is replaced by the impedance law. Fitted by least
//             squares on the torque the recorded (able-bodied) knee needs, J (q3_ddot - q3_ddot at
//             zero torque) of the model's Eq. (19), over the library's steady swings, each state
//             on its samples (state chosen by the recorded knee's velocity): linear in
//             (k, k theta, b); the swing extension's equilibrium fixed at full extension as
//             on the Open-Source Leg.
//  clme       complementary limb motion estimation (Vallery, Burgkart, Hartmann, Mitternacht, Riener
//             & Buss, IEEE TNSRE 19(1) 2011): the knee from the sound side's states by a linear map
//             fitted on able-bodied data. Here [q3d, q3d_dot] = M theta12 with M by least squares
//             on the library's recorded knee (not the inertial motion) over every steady swing of
//             the training cadences; Vallery's sound-side hip and knee become the stance leg q1
//             and the thigh q2 the method senses.
//  phase      a phase-variable controller (Quintero, Villarreal & Gregg, IEEE TCST 26(5) 2018;
//             Villarreal & Gregg 2014): the phase phi = atan2(-z theta_dot, theta - gamma) of the
//             prosthetic thigh's absolute angle theta = q1 + q2 in its phase portrait, shifted by
//             gamma and scaled by z (both from the library's thigh motion over whole trials, where
//             Quintero et al. take them from the subject's previous strides), and the knee as a
//             function of the phase learned from the library: the recorded knee averaged in
//             kPhaseBins bins of phi over the steady swings, empty bins filled by interpolation.
//             q3d_dot = dq3d/dphi times the phase rate, the backward difference of the phase over
//             20 ms (from the tick), saturated at 15 rad/s.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/gait/library.h"
#include "core/method/synergy.h"
#include "physics/swing_inputs.h"

namespace kneesim {

struct ImpedanceParams {
  double k_flex_Nm_per_rad = kNaN;   // stiffness in swing flexion
  double b_flex_Nms_per_rad = kNaN;  // damping in swing flexion
  double theta_flex_rad = kNaN;      // equilibrium knee angle q3 in swing flexion (2 pi straight)
  double k_ext_Nm_per_rad = kNaN;    // stiffness in swing extension
  double b_ext_Nms_per_rad = kNaN;   // damping in swing extension
  double theta_ext_rad = kNaN;       // equilibrium in swing extension
  double switch_flexion_rad = kNaN;  // flexion 2 pi - q3 beyond which the knee is in swing extension
  // Each unset (NaN) field of `set` taken from *this.
  ImpedanceParams Over(const ImpedanceParams& set) const;
  void Validate() const;  // throws InputError naming "impedance.<field>"
};
// What the parameters may be (Validate and the parameter table read these).
inline constexpr Range kImpedanceStiffnessRange_Nm_per_rad{0.0, 2000.0};
inline constexpr Range kImpedanceDampingRange_Nms_per_rad{0.0, 200.0};
inline constexpr Range kImpedanceAngleRange_rad{4.0, 6.6};
inline constexpr Range kImpedanceSwitchRange_rad{0.0, 2.0};

inline constexpr int kPhaseBins = 120;
struct PhaseMap {
  double gamma_rad = kNaN;                  // shift of the thigh angle
  double z_s = kNaN;                        // scale of its rate (s): (max - min of theta) / (max - min of theta_dot)
  std::array<double, kPhaseBins> q3_rad{};  // knee at the bin centres phi = -pi + (i + 0.5) 2 pi / kPhaseBins
  double Phase(double theta_rad, double theta_dot_rad_s) const;  // phi in (-pi, pi]
  // The knee at phase phi and its slope dq3/dphi (linear between bin centres, periodic).
  void Knee(double phi, double& q3_rad, double& dq3_dphi) const;
};

struct RivalFits {
  ImpedanceParams impedance;  // fitted (every field set)
  MapMatrix clme = MapMatrix::Zero();
  PhaseMap phase;
  int num_swings = 0;  // steady swings fitted on
  std::string source;  // what they were fitted on
  // The fit of the impedance law: RMS of the torque residual per state (N m) and its samples.
  double impedance_rms_flex_Nm = kNaN, impedance_rms_ext_Nm = kNaN;
  double clme_rms_rad = kNaN;   // RMS of q3 of the map against the recorded knee over the fit
  double phase_rms_rad = kNaN;  // RMS of the phase map's knee against the recorded knee
};

// Fits the three on the library's steady swings at the cadence classes train_cadences_spm (empty:
// every steady swing), each swing prepared with opt (the subject's prosthesis; no inertial motion
// needed). Throws InputError code "unusable" naming "controller" when the library has too few.
RivalFits FitRivalControllers(const TrialLibrary& lib, const std::vector<double>& train_cadences_spm,
                              const PrepareOptions& opt = {});
// The same on a list of trials (the Simulator's training set: the library's or the uploads),
// source naming them in RivalFits::source.
RivalFits FitRivalControllers(const std::vector<const ProcessedTrial*>& trials, const std::string& source,
                              const std::vector<double>& train_cadences_spm, const PrepareOptions& opt = {});

}  // namespace kneesim
