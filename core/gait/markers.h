// Marker roles: which marker label gives which model point, with presets for known marker sets.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "core/types.h"

namespace kneesim {

// For each role, the candidate labels in order of preference; the mean of several labels given
// with '+' (e.g. "R_FM1+R_FM5") is used as one point.
struct MarkerMap {
  std::string name;  // preset name, or "custom"
  std::array<std::vector<std::string>, kNumPointRoles> labels;
  bool empty() const;
};

// Presets: "schreiber-moissenet" (the set in ../shared/gait), "plug-in-gait" (Vicon),
// "sano-wada" (the paper's 15 markers; what the built-in synthesizer emits).
const std::vector<MarkerMap>& MarkerPresets();
const MarkerMap& MarkerPreset(const std::string& name);  // throws InputError naming "marker_set"

// Picks the preset that resolves every required role from these labels, or throws InputError
// listing the labels found and how to give a mapping.
const MarkerMap& DetectMarkerMap(const std::vector<std::string>& labels);

// Parses a mapping "role=LABEL[+LABEL...],..." (roles as ToString(PointRole), e.g. right_hip).
MarkerMap ParseMarkerMap(const std::string& spec);

}  // namespace kneesim

namespace kneesim {

// 3-D trajectory (lab frame, m) of every role, NaN where the markers are missing.
struct ResolvedPoints {
  std::array<std::vector<Eigen::Vector3d>, kNumPointRoles> xyz_m;
  std::array<std::string, kNumPointRoles> source;  // which candidate gave the role ("" if none)
  bool has[kNumPointRoles] = {};
};

// Resolves each role from the first candidate whose labels are all present. A candidate is a
// label, labels joined by '+' (their mean), or "HJCR(RASI,LASI,RPSI,LPSI)" / "HJCL(RASI,LASI,RPSI,LPSI)":
// the right / left hip joint centre by Bell et al. (1990) from the four pelvis markers.
// Throws InputError naming the missing roles and the labels found when a required role is absent.
ResolvedPoints ResolveRoles(const MarkerData& markers, const MarkerMap& map, const std::string& trial_id);

// Roles every trial needs (hip, knee, ankle, heel and toe of both sides).
bool IsRequiredRole(PointRole r);

}  // namespace kneesim
