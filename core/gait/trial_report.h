// Text, JSON and CSV views of processed trials for the CLI and the server.
#pragma once

#include <nlohmann/json.hpp>

#include <string>

#include "core/gait/library.h"
#include "core/types.h"

namespace kneesim {

// One trial: id, subject, condition, cadence_spm, side, swings (toe_off_s, heel_contact_s,
// duration_s, peak_knee_flexion_deg), segment lengths and warnings.
nlohmann::json TrialJson(const ProcessedTrial& t);
// {"trials": [...], "errors": [{"source", "message"}]}.
nlohmann::json TrialsJson(const TrialLibrary& lib);
// Aligned text table of the trials with units in the header.
std::string TrialsTable(const TrialLibrary& lib);
// Columns t_s, q1_rad, q1_dot_rad_s, q1_ddot_rad_s2 (and q2, q3), heel_x_m, heel_y_m, toe_x_m,
// toe_y_m of the prosthetic foot (filtered), in_swing, and per foot toe-off / heel-contact flags
// at the frame nearest each event.
std::string StatesCsv(const ProcessedTrial& t);

}  // namespace kneesim
