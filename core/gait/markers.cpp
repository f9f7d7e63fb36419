#include "core/gait/markers.h"

#include <sstream>

#include "core/error.h"
#include "core/text_util.h"

namespace kneesim {
namespace {

using Labels = std::vector<std::string>;

MarkerMap MakeMap(const std::string& name, std::initializer_list<std::pair<PointRole, Labels>> roles) {
  MarkerMap m;
  m.name = name;
  for (const auto& [role, labels] : roles) m.labels[static_cast<int>(role)] = labels;
  return m;
}



// "HJCR(RASI,LASI,RPSI,LPSI)" / "HJCL(RASI,LASI,RPSI,LPSI)": Bell's hip centre of the right / left side.
bool IsHjc(const std::string& cand) {
  return (cand.rfind("HJCR(", 0) == 0 || cand.rfind("HJCL(", 0) == 0) && cand.back() == ')';
}

// Labels a candidate needs.
std::vector<std::string> CandidateLabels(const std::string& cand) {
  if (IsHjc(cand)) return SplitKeep(cand.substr(5, cand.size() - 6), ",");
  return SplitKeep(cand, "+");
}

// Bell, Pedersen & Brand (1990) hip joint centre, from the mid-ASIS point: 30 % of the inter-ASIS
// distance inferior, 19 % posterior and 36 % lateral. Arguments always right ASIS, left ASIS,
// right PSIS, left PSIS; right_side picks which hip.
Eigen::Vector3d BellHjc(const Eigen::Vector3d& rasi, const Eigen::Vector3d& lasi, const Eigen::Vector3d& rpsi,
                        const Eigen::Vector3d& lpsi, bool right_side) {
  const Eigen::Vector3d mid_asis = 0.5 * (rasi + lasi);
  const Eigen::Vector3d across = rasi - lasi;  // towards the right
  const double width = across.norm();
  const Eigen::Vector3d right = across / width;
  Eigen::Vector3d back = 0.5 * (rpsi + lpsi) - mid_asis;
  back = (back - back.dot(right) * right).normalized();
  const Eigen::Vector3d down = right.cross(back);  // forward x up = right, so right x back = down
  const Eigen::Vector3d lateral = right_side ? right : Eigen::Vector3d(-right);
  return mid_asis + width * (0.36 * lateral + 0.19 * back + 0.30 * down);
}

}  // namespace

bool MarkerMap::empty() const {
  for (const auto& l : labels)
    if (!l.empty()) return false;
  return true;
}

const std::vector<MarkerMap>& MarkerPresets() {
  static const std::vector<MarkerMap> kPresets = [] {
    using R = PointRole;
    std::vector<MarkerMap> p;
    // The marker set of the Schreiber & Moissenet (2019) recordings in ../shared/gait.
    p.push_back(MakeMap("schreiber-moissenet",
                        {{R::kRightHip, {"R_FTC"}},
                         {R::kLeftHip, {"L_FTC"}},
                         {R::kRightKnee, {"R_FLE"}},
                         {R::kLeftKnee, {"L_FLE"}},
                         {R::kRightAnkle, {"R_FAL"}},
                         {R::kLeftAnkle, {"L_FAL"}},
                         {R::kRightHeel, {"R_FCC"}},
                         {R::kLeftHeel, {"L_FCC"}},
                         {R::kRightToe, {"R_FM2", "R_FM1+R_FM5", "R_FM1", "R_FM5"}},
                         {R::kLeftToe, {"L_FM2", "L_FM1+L_FM5", "L_FM1", "L_FM5"}},
                         {R::kTrunk, {"CV7", "TV10"}}}));
    // Vicon Plug-in Gait lower body; the hip is Bell's estimate from the pelvis markers.
    p.push_back(MakeMap("plug-in-gait",
                        {{R::kRightHip, {"RHJC", "RGT", "RTRO", "HJCR(RASI,LASI,RPSI,LPSI)"}},
                         {R::kLeftHip, {"LHJC", "LGT", "LTRO", "HJCL(RASI,LASI,RPSI,LPSI)"}},
                         {R::kRightKnee, {"RKNE"}},
                         {R::kLeftKnee, {"LKNE"}},
                         {R::kRightAnkle, {"RANK"}},
                         {R::kLeftAnkle, {"LANK"}},
                         {R::kRightHeel, {"RHEE"}},
                         {R::kLeftHeel, {"LHEE"}},
                         {R::kRightToe, {"RTOE"}},
                         {R::kLeftToe, {"LTOE"}},
                         {R::kTrunk, {"C7", "T10", "CLAV", "STRN", "RSHO+LSHO"}}}));
    // The paper's 15 markers (Sano & Wada II-A): greater trochanter, knees, ankles, heels,
    // fifth metatarsals, toes, shoulders and back. The built-in synthesizer emits these.
    p.push_back(MakeMap("sano-wada",
                        {{R::kRightHip, {"RGT"}},
                         {R::kLeftHip, {"LGT"}},
                         {R::kRightKnee, {"RKNE"}},
                         {R::kLeftKnee, {"LKNE"}},
                         {R::kRightAnkle, {"RANK"}},
                         {R::kLeftAnkle, {"LANK"}},
                         {R::kRightHeel, {"RHEE"}},
                         {R::kLeftHeel, {"LHEE"}},
                         {R::kRightToe, {"RTOE", "RMT5"}},
                         {R::kLeftToe, {"LTOE", "LMT5"}},
                         {R::kTrunk, {"RSHO+LSHO", "BACK"}}}));
    return p;
  }();
  return kPresets;
}

const MarkerMap& MarkerPreset(const std::string& name) {
  std::string names;
  for (const auto& m : MarkerPresets()) {
    if (m.name == name) return m;
    names += (names.empty() ? "" : ", ") + m.name;
  }
  throw InputError("marker_set", "unknown marker set '" + name + "' (allowed: " + names + ")");
}

bool IsRequiredRole(PointRole r) { return r != PointRole::kTrunk; }

namespace {

bool CandidatePresent(const MarkerData& md, const std::string& cand) {
  for (const auto& l : CandidateLabels(cand))
    if (md.Find(Trim(l)) < 0) return false;
  return true;
}

int CountResolved(const MarkerData& md, const MarkerMap& map) {
  int n = 0;
  for (int r = 0; r < kNumPointRoles; ++r)
    for (const auto& c : map.labels[r])
      if (CandidatePresent(md, c)) {
        ++n;
        break;
      }
  return n;
}

std::string HowToMap() {
  return "give a mapping with --markers \"right_hip=LABEL,left_hip=LABEL,right_knee=...,left_knee=...,"
         "right_ankle=...,left_ankle=...,right_heel=...,left_heel=...,right_toe=...,left_toe=...[,trunk=...]\" "
         "(LABEL+LABEL averages markers) or use a preset: schreiber-moissenet, plug-in-gait, sano-wada";
}

std::string JoinLabels(const std::vector<std::string>& labels) {
  std::string s;
  for (const auto& l : labels) s += (s.empty() ? "" : " ") + l;
  return s;
}

}  // namespace

const MarkerMap& DetectMarkerMap(const std::vector<std::string>& labels) {
  MarkerData md;
  md.labels = labels;
  // Among the presets that resolve every required role, the one whose first-choice labels match
  // most roles (so a set is named after its own labels, not a fallback), then the most roles.
  const MarkerMap* best = nullptr;
  std::pair<int, int> best_score{-1, -1};
  for (const auto& m : MarkerPresets()) {
    int required = 0, first_choice = 0;
    for (int r = 0; r < kNumPointRoles; ++r) {
      const auto& cands = m.labels[r];
      if (!cands.empty() && CandidatePresent(md, cands.front())) ++first_choice;
      if (!IsRequiredRole(static_cast<PointRole>(r))) continue;
      for (const auto& c : cands)
        if (CandidatePresent(md, c)) {
          ++required;
          break;
        }
    }
    if (required != kNumPointRoles - 1) continue;
    const std::pair<int, int> score{first_choice, CountResolved(md, m)};
    if (score > best_score) {
      best = &m;
      best_score = score;
    }
  }
  if (best) return *best;
  throw InputError("markers", "marker set not recognised; labels found: " + JoinLabels(labels) + ". " + HowToMap());
}

MarkerMap ParseMarkerMap(const std::string& spec) {
  MarkerMap m;
  m.name = "custom";
  for (const auto& item : SplitKeep(spec, ",")) {
    if (Trim(item).empty()) continue;
    auto eq = item.find('=');
    if (eq == std::string::npos)
      throw InputError("markers", "expected role=LABEL in '" + item + "'; " + HowToMap());
    const std::string role = Trim(item.substr(0, eq));
    const std::string label = Trim(item.substr(eq + 1));
    int found = -1;
    for (int r = 0; r < kNumPointRoles; ++r)
      if (role == ToString(static_cast<PointRole>(r))) found = r;
    if (found < 0) throw InputError("markers", "unknown role '" + role + "'; " + HowToMap());
    if (label.empty()) throw InputError("markers", "empty label for role '" + role + "'");
    m.labels[found].push_back(label);
  }
  if (m.empty()) throw InputError("markers", "empty marker mapping; " + HowToMap());
  return m;
}

ResolvedPoints ResolveRoles(const MarkerData& md, const MarkerMap& map, const std::string& trial_id) {
  ResolvedPoints out;
  std::string missing;
  const int nf = md.num_frames;
  for (int r = 0; r < kNumPointRoles; ++r) {
    for (const auto& cand : map.labels[r]) {
      if (!CandidatePresent(md, cand)) continue;
      std::vector<int> idx;
      for (const auto& l : CandidateLabels(cand)) idx.push_back(md.Find(Trim(l)));
      auto& xyz = out.xyz_m[r];
      xyz.resize(nf);
      for (int f = 0; f < nf; ++f) {
        if (IsHjc(cand)) {
          xyz[f] = BellHjc(md.At(f, idx[0]), md.At(f, idx[1]), md.At(f, idx[2]), md.At(f, idx[3]),
                           cand[3] == 'R');
        } else {
          Eigen::Vector3d s = Eigen::Vector3d::Zero();
          for (int i : idx) s += md.At(f, i);
          xyz[f] = s / static_cast<double>(idx.size());
        }
      }
      out.source[r] = cand;
      out.has[r] = true;
      break;
    }
    if (!out.has[r] && IsRequiredRole(static_cast<PointRole>(r))) {
      std::string tried;
      for (const auto& c : map.labels[r]) tried += (tried.empty() ? "" : " or ") + c;
      missing += std::string(missing.empty() ? "" : "; ") + ToString(static_cast<PointRole>(r)) +
                 " (looked for " + (tried.empty() ? "nothing" : tried) + ")";
    }
  }
  if (!missing.empty())
    throw InputError("markers", trial_id + ": marker set '" + map.name + "' lacks " + missing +
                                    "; labels found: " + JoinLabels(md.labels) + ". " + HowToMap());
  return out;
}

}  // namespace kneesim
