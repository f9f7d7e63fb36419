// Importers: every source format to a Recording (lab frame, metres, seconds).
#pragma once

#include <string>
#include <vector>

#include "core/types.h"

namespace kneesim {

// OpenSim TRC markers; reads the sibling "<stem>_grf.mot" force plates when present.
Recording ReadTrc(const std::string& path);
// OpenSim MOT/STO: joint angle columns (to AngleData, degrees to rad when inDegrees=yes) and/or
// ground_force_* columns (to ForcePlateData).
Recording ReadMot(const std::string& path);
// C3D binary (header, parameters, points, analog channels, FORCE_PLATFORM, EVENT).
Recording ReadC3d(const std::string& path);
// The documented kneesim CSV marker format (see README, "CSV format").
Recording ReadCsv(const std::string& path);
// Any of the above by file extension (.trc, .mot, .sto, .c3d, .csv); throws InputError otherwise.
Recording ReadRecording(const std::string& path);
// Files and directories (searched recursively) to the list of loadable trial files, sorted.
// Skips "_grf.mot" siblings of TRC files, and a C3D whose TRC twin is also listed (TRC is kept).
std::vector<std::string> ExpandDataPaths(const std::vector<std::string>& paths);

}  // namespace kneesim
