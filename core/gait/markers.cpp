#include "core/gait/markers.h"

#include <algorithm>
#include <cctype>
#include <map>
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

// "HJCR(RASI,LASI,RPSI,LPSI)" / "HJCL(...)": Bell's hip centre of the right / left side, from
// the two ASIS and the two PSIS or one sacrum marker.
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
// right PSIS, left PSIS (the sacrum twice for a sacrum marker); right_side picks which hip.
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

std::string UpperCase(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string PointList(const std::vector<int>& indexes) {
  std::string s;
  for (size_t i = 0; i < indexes.size(); ++i)
    s += (i == 0 ? "" : i + 1 == indexes.size() ? " and " : ", ") + std::to_string(indexes[i] + 1);
  return s;
}

}  // namespace

bool IsModelOutputLabel(const std::string& label_in) {
  std::string label = Trim(label_in);
  const size_t colon = label.rfind(':');
  if (colon != std::string::npos) label = label.substr(colon + 1);
  const std::string lower = ToLower(label);
  for (const char* suffix : {"angles", "angle", "force", "moment", "power", "centreofmass", "centerofmass",
                             "centreofmassfloor", "centerofmassfloor"})
    if (EndsWith(lower, suffix)) return true;
  // Segment axes of Plug-in Gait's bones: [L|R] + segment + O(rigin), A(nterior), L(ateral), P(roximal).
  if (label.size() < 4 || label.size() > 5) return false;
  const char axis = label.back();
  if (axis != 'O' && axis != 'A' && axis != 'L' && axis != 'P') return false;
  std::string seg = label.substr(0, label.size() - 1);
  if ((seg[0] == 'L' || seg[0] == 'R') && seg.size() > 2) seg = seg.substr(1);
  for (const char* s : {"PEL", "FE", "TI", "FO", "TO", "HED", "TRX", "CL", "HU", "RA", "HN"})
    if (seg == s) return true;
  return false;
}

LabelIndex::LabelIndex(const std::vector<std::string>& labels) : labels_(labels) {
  std::vector<std::string> subj(labels.size()), name(labels.size());
  std::map<std::string, int> count;
  for (size_t i = 0; i < labels.size(); ++i) {
    const std::string raw = Trim(labels[i]);
    const size_t colon = raw.rfind(':');
    if (colon != std::string::npos && colon > 0) {
      subj[i] = Trim(raw.substr(0, colon));
      name[i] = Trim(raw.substr(colon + 1));
    } else {
      name[i] = raw;
    }
    model_output_.push_back(IsModelOutputLabel(name[i]));
    if (subj[i].empty()) continue;
    if (count[subj[i]]++ == 0) subjects_.push_back(subj[i]);
  }
  // A segment axis point (..A, ..L, ..P) comes with its origin (..O): without one, a label such
  // as RCLA is a marker a lab named so.
  for (size_t i = 0; i < labels.size(); ++i) {
    const std::string& n = name[i];
    if (!model_output_[i] || n.size() < 4 || n.size() > 5 || (n.back() != 'A' && n.back() != 'L' && n.back() != 'P'))
      continue;
    const std::string origin = n.substr(0, n.size() - 1) + "O";
    bool has_origin = false;
    for (size_t k = 0; k < labels.size() && !has_origin; ++k) has_origin = subj[k] == subj[i] && name[k] == origin;
    if (!has_origin) model_output_[i] = 0;
  }
  for (const auto& s : subjects_)
    if (subject_.empty() || count[s] > count[subject_]) subject_ = s;
  auto add = [&](const std::string& s) {
    for (size_t i = 0; i < labels.size(); ++i)
      if (subj[i] == s && !model_output_[i] && !name[i].empty())
        entries_.push_back({name[i], UpperCase(name[i]), static_cast<int>(i)});
  };
  if (!subject_.empty()) add(subject_);  // the subject's labels first,
  add("");                               // then those without a prefix
}

int LabelIndex::Find(const std::string& name_in) const {
  const std::string name = Trim(name_in);
  for (const Entry& e : entries_)
    if (e.name == name) return e.index;
  const std::string upper = UpperCase(name);
  for (const Entry& e : entries_)
    if (e.upper == upper) return e.index;
  return -1;
}

std::vector<std::string> LabelIndex::ModelOutputs() const {
  std::vector<std::string> out;
  for (size_t i = 0; i < labels_.size(); ++i)
    if (model_output_[i]) out.push_back(labels_[i]);
  return out;
}

std::string LabelIndex::DuplicateOf(const std::string& name) const {
  const std::string upper = UpperCase(Trim(name));
  std::vector<int> idx;
  for (const Entry& e : entries_)
    if (e.upper == upper) idx.push_back(e.index);
  if (idx.size() < 2) return "";
  return Trim(labels_[idx[0]]) + " (points " + PointList(idx) + ")";
}

std::vector<std::string> LabelIndex::Duplicates() const {
  std::vector<std::string> out, seen;
  for (const Entry& e : entries_) {
    if (std::find(seen.begin(), seen.end(), e.upper) != seen.end()) continue;
    seen.push_back(e.upper);
    const std::string d = DuplicateOf(e.name);
    if (!d.empty()) out.push_back(d);
  }
  return out;
}

bool MarkerMap::empty() const {
  for (const auto& l : labels)
    if (!l.empty()) return false;
  return true;
}

const std::vector<MarkerMap>& MarkerPresets() {
  static const std::vector<MarkerMap> kPresets = [] {
    using R = PointRole;
    std::vector<MarkerMap> p;
    // The knee, ankle, heel and toe labels that Plug-in Gait and Helen Hayes share.
    const auto add_legs = [](MarkerMap& m) {
      const std::pair<R, const char*> legs[] = {
          {R::kRightKnee, "RKNE"}, {R::kLeftKnee, "LKNE"}, {R::kRightAnkle, "RANK"}, {R::kLeftAnkle, "LANK"},
          {R::kRightHeel, "RHEE"}, {R::kLeftHeel, "LHEE"}, {R::kRightToe, "RTOE"},   {R::kLeftToe, "LTOE"}};
      for (const auto& [role, label] : legs) m.labels[static_cast<int>(role)] = {label};
    };
    // The marker set of the Schreiber & Moissenet (2019) recordings in ../shared/gait.
    p.push_back(MakeMap("schreiber-moissenet", {{R::kRightHip, {"R_FTC"}},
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
    // Vicon Plug-in Gait lower body; the hip is Bell's estimate from the pelvis markers, the
    // posterior point the mid-PSIS or the sacrum marker.
    p.push_back(MakeMap("plug-in-gait",
                        {{R::kRightHip, {"RHJC", "RGT", "RTRO", "HJCR(RASI,LASI,RPSI,LPSI)", "HJCR(RASI,LASI,SACR)"}},
                         {R::kLeftHip, {"LHJC", "LGT", "LTRO", "HJCL(RASI,LASI,RPSI,LPSI)", "HJCL(RASI,LASI,SACR)"}},
                         {R::kTrunk, {"C7", "T10", "CLAV", "STRN", "RSHO+LSHO"}}}));
    add_legs(p.back());
    // Helen Hayes (Kadaba et al. 1990) as Motion Analysis names it: the same lower-body labels,
    // the pelvis from the ASIS and the sacrum marker V.Sacral (VSAC).
    p.push_back(MakeMap("helen-hayes", {{R::kRightHip, {"HJCR(RASI,LASI,VSAC)", "HJCR(RASI,LASI,SACR)", "RGT", "RTRO"}},
                                        {R::kLeftHip, {"HJCL(RASI,LASI,VSAC)", "HJCL(RASI,LASI,SACR)", "LGT", "LTRO"}},
                                        {R::kTrunk, {"C7", "RSHO+LSHO"}}}));
    add_legs(p.back());
    // The paper's 15 markers (Sano & Wada II-A): greater trochanter, knees, ankles, heels,
    // fifth metatarsals, toes, shoulders and back. The built-in synthesizer emits these.
    p.push_back(MakeMap("sano-wada", {{R::kRightHip, {"RGT"}},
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

bool CandidatePresent(const LabelIndex& idx, const std::string& cand) {
  for (const auto& l : CandidateLabels(cand))
    if (idx.Find(l) < 0) return false;
  return true;
}

int CountResolved(const LabelIndex& idx, const MarkerMap& map) {
  int n = 0;
  for (int r = 0; r < kNumPointRoles; ++r)
    for (const auto& c : map.labels[r])
      if (CandidatePresent(idx, c)) {
        ++n;
        break;
      }
  return n;
}

std::string PresetNames() {
  std::string s;
  for (const auto& m : MarkerPresets()) s += (s.empty() ? "" : ", ") + m.name;
  return s;
}

std::string HowToMap() {
  return "give a mapping with --markers \"right_hip=LABEL,left_hip=LABEL,right_knee=...,left_knee=...,"
         "right_ankle=...,left_ankle=...,right_heel=...,left_heel=...,right_toe=...,left_toe=...[,trunk=...]\" "
         "(LABEL+LABEL averages markers) or use a preset: " +
         PresetNames();
}

std::string JoinLabels(const std::vector<std::string>& labels) {
  std::string s;
  for (const auto& l : labels) s += (s.empty() ? "" : " ") + l;
  return s;
}

// "right_heel (looked for RHEE); left_heel (...)" for the required roles map cannot resolve.
std::string MissingRoles(const LabelIndex& idx, const MarkerMap& map) {
  std::string missing;
  for (int r = 0; r < kNumPointRoles; ++r) {
    if (!IsRequiredRole(static_cast<PointRole>(r))) continue;
    bool found = false;
    for (const auto& c : map.labels[r]) found = found || CandidatePresent(idx, c);
    if (found) continue;
    std::string tried;
    for (const auto& c : map.labels[r]) tried += (tried.empty() ? "" : " or ") + c;
    missing += std::string(missing.empty() ? "" : "; ") + ToString(static_cast<PointRole>(r)) + " (looked for " +
               (tried.empty() ? "nothing" : tried) + ")";
  }
  return missing;
}

// The preset DetectMarkerMap picks, or null; *nearest is the preset resolving the most required
// roles when none resolves them all.
const MarkerMap* PickPreset(const LabelIndex& idx, const MarkerMap** nearest) {
  // Among the presets that resolve every required role, the one whose first-choice labels match
  // most roles (so a set is named after its own labels, not a fallback), then the most roles.
  const MarkerMap* best = nullptr;
  std::pair<int, int> best_score{-1, -1};
  int nearest_required = -1;
  for (const auto& m : MarkerPresets()) {
    int required = 0, first_choice = 0;
    for (int r = 0; r < kNumPointRoles; ++r) {
      const auto& cands = m.labels[r];
      if (!cands.empty() && CandidatePresent(idx, cands.front())) ++first_choice;
      if (!IsRequiredRole(static_cast<PointRole>(r))) continue;
      for (const auto& c : cands)
        if (CandidatePresent(idx, c)) {
          ++required;
          break;
        }
    }
    if (required > nearest_required) {
      nearest_required = required;
      *nearest = &m;
    }
    if (required != kNumPointRoles - 1) continue;
    const std::pair<int, int> score{first_choice, CountResolved(idx, m)};
    if (score > best_score) {
      best = &m;
      best_score = score;
    }
  }
  return best;
}

std::string WhyNone(const LabelIndex& idx, const MarkerMap& nearest) {
  int required = 0;
  for (int r = 0; r < kNumPointRoles; ++r) {
    if (!IsRequiredRole(static_cast<PointRole>(r))) continue;
    for (const auto& c : nearest.labels[r])
      if (CandidatePresent(idx, c)) {
        ++required;
        break;
      }
  }
  if (required == 0) return "no preset finds any of its labels; presets: " + PresetNames();
  return "the nearest preset, " + nearest.name + ", lacks " + MissingRoles(idx, nearest);
}

}  // namespace

const MarkerMap& DetectMarkerMap(const std::vector<std::string>& labels) {
  const LabelIndex idx(labels);
  const MarkerMap* nearest = nullptr;
  if (const MarkerMap* best = PickPreset(idx, &nearest)) return *best;
  throw InputError("markers", "marker set not recognised (" + WhyNone(idx, *nearest) +
                                  "); labels found: " + JoinLabels(labels) + ". " + HowToMap());
}

MarkerSetReport DescribeMarkerSet(const std::vector<std::string>& labels) {
  const LabelIndex idx(labels);
  MarkerSetReport r;
  const MarkerMap* nearest = nullptr;
  if (const MarkerMap* best = PickPreset(idx, &nearest)) r.preset = best->name;
  else if (nearest) r.why_none = WhyNone(idx, *nearest);
  r.subject = idx.subject();
  r.subjects = idx.subjects();
  r.model_outputs = idx.ModelOutputs();
  r.duplicates = idx.Duplicates();
  return r;
}

MarkerMap ParseMarkerMap(const std::string& spec) {
  MarkerMap m;
  m.name = "custom";
  for (const auto& item : SplitKeep(spec, ",")) {
    if (Trim(item).empty()) continue;
    auto eq = item.find('=');
    if (eq == std::string::npos) throw InputError("markers", "expected role=LABEL in '" + item + "'; " + HowToMap());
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
  const LabelIndex index(md.labels);
  ResolvedPoints out;
  out.subject = index.subject();
  if (index.subjects().size() > 1) {
    std::string names;
    for (const auto& s : index.subjects()) names += (names.empty() ? "" : ", ") + s;
    out.warnings.push_back("labels of " + std::to_string(index.subjects().size()) + " subjects (" + names + "); " +
                           index.subject() + "'s are used");
  }
  std::vector<std::string> duplicates_used;
  std::string missing;
  const int nf = md.num_frames;
  for (int r = 0; r < kNumPointRoles; ++r) {
    // The first candidate whose labels are there and hold data in some frame; failing that, the
    // first whose labels are there (the pipeline then names it as missing in every frame).
    const std::string* chosen = nullptr;
    for (const auto& cand : map.labels[r]) {
      if (!CandidatePresent(index, cand)) continue;
      if (!chosen) chosen = &cand;
      bool any = false;
      for (int f = 0; f < nf && !any; ++f) {
        bool all = true;
        for (const auto& l : CandidateLabels(cand)) all = all && md.At(f, index.Find(l)).allFinite();
        any = all;
      }
      if (any) {
        chosen = &cand;
        break;
      }
    }
    for (const auto& cand : map.labels[r]) {
      if (&cand != chosen) continue;
      std::vector<int> idx;
      for (const auto& l : CandidateLabels(cand)) {
        idx.push_back(index.Find(l));
        const std::string d = index.DuplicateOf(l);
        if (!d.empty() && std::find(duplicates_used.begin(), duplicates_used.end(), d) == duplicates_used.end())
          duplicates_used.push_back(d);
      }
      auto& xyz = out.xyz_m[r];
      xyz.resize(nf);
      for (int f = 0; f < nf; ++f) {
        if (IsHjc(cand)) {
          const size_t back2 = idx.size() > 3 ? 3 : 2;  // PSIS pair, or the sacrum twice
          xyz[f] = BellHjc(md.At(f, idx[0]), md.At(f, idx[1]), md.At(f, idx[2]), md.At(f, idx[back2]), cand[3] == 'R');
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
      missing += std::string(missing.empty() ? "" : "; ") + ToString(static_cast<PointRole>(r)) + " (looked for " +
                 (tried.empty() ? "nothing" : tried) + ")";
    }
  }
  if (!missing.empty())
    throw InputError("markers", trial_id + ": marker set '" + map.name + "' lacks " + missing +
                                    "; labels found: " + JoinLabels(md.labels) + ". " + HowToMap());
  if (!duplicates_used.empty()) {
    std::string s;
    for (const auto& d : duplicates_used) s += (s.empty() ? "" : ", ") + d;
    out.warnings.push_back("duplicate labels " + s + "; the first of each is used");
  }
  return out;
}

}  // namespace kneesim
