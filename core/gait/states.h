// Joint states of the swing model from sagittal points, swing windows, segment lengths, cadence.
#pragma once

#include <vector>

#include "core/types.h"

namespace kneesim {

// q1 = angle of stance ankle -> stance hip from +x, wrapped to (-pi/2, 3pi/2];
// q2 = thigh (prosthetic hip -> knee) relative to link 1, wrapped to (0, 2pi];
// q3 = shank (knee -> ankle) relative to the thigh, wrapped to (pi, 3pi] (2pi = straight knee),
// each kept continuous over time; derivatives by central differences. The stance leg is the side
// opposite the trial's prosthetic side.
JointStates ComputeJointStates(const SagittalTrial& filtered);

// Swings of the prosthetic side: each toe-off followed by the next heel contact of that foot,
// both inside usable frames.
std::vector<Swing> FindSwings(const SagittalTrial& trial, const JointStates& states);

// Medians over the swings (or the whole trial without swings) of the segment lengths.
SegmentLengths MeasureSegmentLengths(const SagittalTrial& filtered, const std::vector<Swing>& swings);

// Steps per minute from heel contacts (alternate feet), else toe-offs; NaN with too few events.
double CadenceFromEvents(const std::vector<GaitEvent>& events);

// Wraps an angle into (lo, lo + 2 pi].
double WrapAngle(double a, double lo);

}  // namespace kneesim
