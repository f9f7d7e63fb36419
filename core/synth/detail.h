// What the synthesizer's files share (internal to core/synth): units, the plane's vectors and the
// three joints of a leg.
#pragma once

#include <Eigen/Core>

#include <array>
#include <limits>

#include "core/types.h"

namespace kneesim::synth_detail {

constexpr double kDeg = kPi / 180.0;
constexpr double kInf = std::numeric_limits<double>::infinity();
using Vec2 = Eigen::Vector2d;

enum Joint { kThigh = 0, kKnee = 1, kAnkle = 2 };
using Angles = std::array<double, 3>;  // thigh, knee, ankle in rad

inline double Smooth3(double u) { return u * u * (3.0 - 2.0 * u); }  // 0..1, zero slope at both ends

}  // namespace kneesim::synth_detail
