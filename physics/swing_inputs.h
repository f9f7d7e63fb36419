// What one closed-loop swing needs, prepared once per swing from a processed trial: the subject's
// body, the prosthesis geometry that agrees with the person, the stance-leg chain the Simbody model
// prescribes, the intact-limb states the controllers sense, the recorded heel and toe, and the
// inertial motion of the knee (paper II-C) for the error summaries.
//
// Geometry (core/README.md, "Model conventions"; x forward, y up, floor y = 0, angles from +x):
//  - The controllers sense the pipeline's joint states: q1 = stance ankle -> hip, q2 = thigh
//    relative to link 1, q3 = knee (2 pi straight). The fitted maps of Eqs. (14), (16) take them.
//  - The model's link 1 does not pivot on the ankle marker. During the prosthetic swing the stance
//    foot rolls from heel to forefoot, so link 1 is a leg whose foot is a rocker of radius R
//    (roll-over shape): its centre C sits R above the floor and rolls without slipping, C_x = x0 -
//    R (q1 - pi/2), and the hip is l1 from C along q1. R = 0 is a pin fixed on the floor. x0, R
//    and l1 are fitted to the height of the prosthetic-side hip marker (the thigh's proximal end,
//    which on the swing side drops below the stance hip) over the swing; the model's q1 is the
//    angle that puts the hip at its recorded forward position, and its q2 keeps the recorded thigh
//    angle q1 + q2. A pin under the ankle marker with the mean ankle-hip length (StanceModel::kAnkle)
//    misplaces the hip by centimetres: the ankle is neither the pivot nor on the floor, and the
//    stance knee bends. tests/physics/test_geometry_real.cpp holds the result to real walking.
//  - Link 3's mass properties do not change the model's hip or thigh: those are prescribed.
//  - Link 3 (prosthetic shank and foot): length l3 from the knee axis to the sole along the shank
//    axis; a rigid foot block under it (no ankle), heel end behind the axis, toe end in front.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/gait/anthropometry.h"
#include "core/method/inertial.h"
#include "core/method/swing_window.h"
#include "core/method/synergy.h"
#include "core/types.h"

namespace kneesim {

// ---- Subject ---------------------------------------------------------------------------------

struct SubjectBody {
  double height_m = kNaN;         // stature
  double mass_kg = kNaN;          // body mass
  bool height_estimated = false;  // the trial had no height: estimated from its leg (de Leva thigh + shank)
  bool mass_estimated = false;    // the trial had no mass: body mass index 22.5 kg/m^2
  BodySegments segments;          // de Leva segments of this stature and mass
};

// ---- Prosthesis -------------------------------------------------------------------------------

// Table I's numbers (kTableI...) are in core/method/inertial.h, next to ProsthesisParams.

// What the foot may be (FootGeometry::Validate and the parameter table read these).
inline constexpr Range kFootLengthRange_m{0.05, 0.5};
inline constexpr Range kFootHeightRange_m{0.01, 0.25};
inline constexpr Range kFootWidthRange_m{0.02, 0.3};
inline constexpr Range kFootDorsiflexionRange_rad{-0.5, 0.5};
inline constexpr Range kFootBallFractionRange{0.5, 0.95};
inline constexpr Range kFootToeSpringRange_m{0.0, 0.5 * kFootHeightRange_m.max};  // and at most half the foot height

// The prosthetic foot: rigid, fixed to link 3, in link 3's frame (x from the knee along the shank
// axis towards the sole, y forward). Its side outline is a convex polygon: a flat sole from the heel
// end to the ball (the metatarsal heads), then the forefoot rising to the toe end by the toe spring,
// as the sole of a shoe or of a prosthetic foot does. A flat sole out to the toe end (toe_spring_m 0)
// is the old rigid block.
struct FootGeometry {
  double length_m = 0.258;            // heel end to toe end along the sole; allowed [0.05, 0.5]
  double height_m = 0.068;            // sole to the top of the foot at the shank axis (the ankle); allowed [0.01, 0.25]
  double width_m = 0.096;             // medio-lateral; allowed [0.02, 0.3]
  double heel_behind_axis_m = 0.059;  // heel end behind the shank axis; allowed [0, length_m]
  double dorsiflexion_rad = 0.0;      // alignment: sole turned toe-up about its point under the shank axis
                                      // (0: sole perpendicular to the axis, as in standing); allowed [-0.5, 0.5]
  double ball_fraction = 0.725;       // the ball from the heel end, as a fraction of length_m; allowed [0.5, 0.95]
  double toe_spring_m = 0.015;        // toe end above the plane of the flat sole; allowed [0, height_m / 2]
  void Validate() const;              // throws InputError naming the field
};

// A point of the foot given in the foot's own frame (x along the shank axis, y forward, origin at
// the knee, before the dorsiflexion turn) in link 3's frame.
Eigen::Vector2d FootToLink3(double l3_m, const FootGeometry& foot, double x_m, double y_m);

// The foot's side outline in link 3's frame, convex, in order: heel (sole), ball (sole), toe end
// (raised by the toe spring), toe top, ankle top (over the shank axis), heel top. Bullet's hull, the
// clearances and the drawings all use it.
enum FootVertex { kFootHeel = 0, kFootBall, kFootToe, kFootToeTop, kFootAnkleTop, kFootHeelTop, kFootVertices };
std::array<Eigen::Vector2d, kFootVertices> FootOutline(double l3_m, const FootGeometry& foot);

// A point mass added on the shank axis: an ankle weight, a heavier foot, a battery.
struct AddedMass {
  double mass_kg = 0;      // allowed kAddedMassRange_kg
  double from_knee_m = 0;  // along the shank axis from the knee axis; allowed [0, l3]
};
inline constexpr Range kAddedMassRange_kg{0.0, 10.0};
inline constexpr size_t kMaxAddedMasses = 8;

// What a change of m3 alone keeps. kSameShape: the centre of mass and the radius of gyration, so
// I3 scales with m3 and the equivalent pendulum length L = (I3 + m3 lg3^2) / (m3 lg3), hence the
// torque-free knee and the fitted maps, do not change (only the tracking torques do);
// kSameInertia: I3 about the centre of mass (L shrinks as m3 grows).
enum class MassRule { kSameShape, kSameInertia };
const char* ToString(MassRule r);              // "same_shape", "same_inertia"
MassRule ParseMassRule(const std::string& s);  // throws InputError naming "mass_rule"

// The prosthesis as the user sets it: a NaN field takes the subject's default (ResolveProsthesis).
struct ProsthesisSettings {
  double mass_kg = kNaN;          // m3
  double length_m = kNaN;         // l3, knee axis to sole
  double com_from_knee_m = kNaN;  // lg3
  double inertia_kgm2 = kNaN;     // I3 about the centre of mass
  double foot_length_m = kNaN;
  double foot_height_m = kNaN;
  double foot_width_m = kNaN;
  double heel_behind_axis_m = kNaN;
  double foot_dorsiflexion_rad = kNaN;
  double foot_toe_spring_m = kNaN;            // default: 5.8 % of the foot length (15 mm for a 0.258 m foot)
  MassRule mass_rule = MassRule::kSameShape;  // how I3 follows a set m3 when I3 is not set
  std::vector<AddedMass> added_masses;        // composed with link 3 after the rest is resolved
};

struct ResolvedProsthesis {
  ProsthesisParams link3;  // m3, l3, lg3, I3 as simulated (with the added masses)
  ProsthesisParams base;   // link 3 before the added masses
  std::vector<AddedMass> added_masses;
  FootGeometry foot;
  std::string length_source;  // "set", "prosthetic side" (knee-ankle + ankle height of the swinging leg as
                              // recorded), "intact side" (the same of the stance leg), "stature"
  void Validate() const;      // link3.Validate(), foot.Validate(), foot fits under the shank, masses on the shank
};

// Link 3 from the settings for a shank of length l3: the set values, the others Table I's
// proportions (lg3 = 0.848 l3, I3 = 0.0238 (l3 / 0.501 m)^2 kg m^2, times m3 / 1 kg under the
// same-shape rule), m3 = 1 kg when unset; then the added masses composed with it.
ProsthesisParams ResolveLink3(const ProsthesisSettings& s, double length_m);
// Point masses composed with link 3 by the parallel-axis theorem: m3 + sum m_i, the centre of
// mass of them all, I3 about it (each point mass has no inertia of its own).
ProsthesisParams WithAddedMasses(const ProsthesisParams& link3, const std::vector<AddedMass>& masses);

// Defaults for this subject: l3 = the prosthetic side's knee axis to sole as recorded when the
// trial measures it (the leg the model replaces: on an amputee's recording the prosthesis itself),
// else the intact side's (a prosthetist sets the length to the intact side), else Table I's 0.501 m
// scaled with stature (physics/README.md: the other leg's length put 5.7 cm of marker
// asymmetry into the model on another lab's recording);
// lg3 and I3 keep Table I's proportions (lg3 = 0.848 l3, I3 = 0.0238 (l3 / 0.501)^2 kg m^2), m3 =
// 1 kg; the foot from de Leva: length of the foot, height of the ankle, width across the
// metatarsal heads, the shank axis (malleolus) 23 % of the foot length in front of the heel.
// prosthetic_knee_to_sole_m, intact_knee_to_sole_m: NaN when not measured.
ResolvedProsthesis ResolveProsthesis(const ProsthesisSettings& s, const SubjectBody& body,
                                     double prosthetic_knee_to_sole_m, double intact_knee_to_sole_m);

// ---- Stance chain -----------------------------------------------------------------------------

enum class StanceModel {
  kRollover,    // link 1 on a rolling rocker (roll-over shape), x0, R, l1 fitted to the hip height (default)
  kFixedPivot,  // link 1 on a pin fixed on the floor (R = 0), x0 and l1 fitted to the hip height
  kAnkle,       // the naive chain: pin on the floor under the stance ankle marker, l1 = the trial's
                // median ankle-hip length, q1 and q2 as the pipeline measures them
};
const char* ToString(StanceModel m);
StanceModel ParseStanceModel(const std::string& s);  // throws InputError naming "stance"

// Geometry of links 1 and 2 for one swing.
struct StanceChain {
  StanceModel model = StanceModel::kRollover;
  double pivot_x0_m = kNaN;      // x of the rocker centre (and of the floor contact) when q1 = pi/2
  double rocker_radius_m = 0.0;  // R; 0: a pin on the floor
  double l1_m = kNaN;            // rocker centre to hip
  double l2_m = kNaN;            // hip to knee (the trial's median thigh length)
  double hip_fit_rms_m = kNaN;   // RMS of the model's hip height against the recorded hip over the swing
  Eigen::Vector2d Centre(double q1) const { return {pivot_x0_m - rocker_radius_m * (q1 - kPi / 2), rocker_radius_m}; }
  Eigen::Vector2d Contact(double q1) const { return {pivot_x0_m - rocker_radius_m * (q1 - kPi / 2), 0.0}; }
};

// Points of the model at one instant, for drawing and clearances (m).
struct ChainPoints {
  Eigen::Vector2d contact, centre, hip, knee, ankle, heel, ball, toe, trunk_top;  // heel, ball, toe: on the sole
  double phi3_rad = kNaN;  // absolute angle of link 3 (shank axis, knee -> sole)
};
// Forward kinematics of the model (model q1, q2; knee q3).
ChainPoints CalcChainPoints(const StanceChain& c, const ProsthesisParams& link3, const FootGeometry& foot,
                            double trunk_length_m, double q1, double q2, double q3);
// A point given in link 3's frame (x along the shank axis from the knee, y forward), in the world.
Eigen::Vector2d Link3Point(const Eigen::Vector2d& knee, double phi3_rad, double x_m, double y_m);

// ---- One swing --------------------------------------------------------------------------------

struct PrepareOptions {
  StanceModel stance = StanceModel::kRollover;
  ProsthesisSettings prosthesis;  // for the inertial motion (the run's prosthesis) and defaults
  bool inertial_motion = true;    // compute the inertial motion (needed for rms_error_vs_inertial_rad)
  InertialOptions inertial;       // its ODE settings
};

// The recorded knee of the intact (stance) side over its swing before this prosthetic toe-off,
// for the echo controller.
struct IntactKneeSwing {
  double toe_off_s = kNaN, heel_contact_s = kNaN;  // of the intact side
  QuinticHermite q3;                               // intact knee angle (2 pi straight) over the trial
};

// The swing's window (SwingWindow: trial, subject, condition, cadence, swing index, toe-off, heel
// contact, frames, mid-swing t1 -> t2 of the recorded knee; 25-75 % of the swing when the recorded
// knee has no flexion peak) and everything a run of it reads.
struct SwingInputs : SwingWindow {
  std::vector<double> out_t_s;  // output times: toe-off, every frame inside the swing (100 Hz), heel contact

  SubjectBody body;
  double prosthetic_knee_to_sole_m = kNaN;  // the swinging leg's knee-ankle length + ankle height (NaN: not measured)
  double intact_knee_to_sole_m = kNaN;      // the stance leg's knee-ankle length + ankle height (NaN: not measured)
  ResolvedProsthesis prosthesis;            // resolved from PrepareOptions::prosthesis

  // Sensed intact joints and recorded knee (pipeline states), for the controllers and references.
  QuinticHermite q1, q2, q3_ref;
  // q1, q2 as sensed from up to 0.45 s before toe-off (the trial's start at the earliest) to the
  // span's end: the sensing model's latency and filter history (physics/sensing.h).
  QuinticHermite sense_q1, sense_q2;
  // The model: stance chain and the q1, q2 it prescribes (with exact derivatives).
  StanceChain chain;
  QuinticHermite model_q1, model_q2;

  // Recorded prosthetic-side heel and toe markers at out_t_s (empty without markers), and the heel
  // marker's height above the sole along the shank axis, measured on the trial's flat-foot frames
  // (swing_inputs.cpp, HeelMarkerAboveSole; the model's heel marker sits there on link 3), in m.
  std::vector<double> recorded_heel_y_m, recorded_toe_y_m;
  // Their forward positions at out_t_s, in the trial's x, which is the model's: the rocker chain
  // puts the hip at its recorded forward position (the naive ankle pin misplaces it by centimetres,
  // see above). Empty without markers.
  std::vector<double> recorded_heel_x_m, recorded_toe_x_m;
  double heel_marker_flat_height_m = kNaN;

  std::optional<IntactKneeSwing> intact_knee;  // the intact side's previous swing (echo)
  std::optional<InertialMotion> inertial;      // of the recorded swing with prosthesis.link3
  std::string inertial_error;                  // why there is none
  std::vector<std::string> notes;

  IntactState Sensed(double t_s) const;     // q1, q2 (pipeline) and derivatives
  Theta12 SensedTheta12(double t_s) const;  // [q1, q1_dot, q2, q2_dot, 1]
  IntactState Model(double t_s) const;      // model q1, q2 and derivatives
};

// Prepares swing swing_index of the trial. Throws InputError (field "swing" or the parameter) when
// the swing cannot be simulated: unknown index, too few frames, states not finite, no hip marker.
SwingInputs PrepareSwing(const ProcessedTrial& t, int swing_index, const PrepareOptions& opt = {});

// The subject of a trial (estimated stature and mass when the trial has none).
SubjectBody MakeSubjectBody(const ProcessedTrial& t);

// Fits the stance chain of one swing to the prosthetic-side hip marker (frames first..last).
StanceChain FitStanceChain(const ProcessedTrial& t, int first_frame, int last_frame, StanceModel model);

}  // namespace kneesim
