// Joint-angle recordings (OpenSim MOT/STO coordinates) to virtual markers, so that they run
// through the same pipeline as marker data.
#pragma once

#include "core/types.h"

namespace kneesim {

// Builds sagittal virtual markers (the sano-wada labels) from the coordinates hip_flexion_r/l,
// knee_angle_r/l, ankle_angle_r/l and, when present, pelvis_tilt, pelvis_tx, pelvis_ty (OpenSim
// gait2392/Rajagopal names; knee flexion of either sign convention). Segment lengths scale with
// the subject's height (subject_info "height_m", else 1.74 m). Without pelvis translations the hip
// is placed so that the lower foot rests on the floor and does not slide. Throws InputError listing
// the missing coordinates.
Recording AnglesToMarkers(const Recording& rec);

}  // namespace kneesim
