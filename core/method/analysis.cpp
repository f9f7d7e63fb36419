#include "core/method/analysis.h"
#include "core/text_util.h"
#include "core/json_util.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <set>
#include <sstream>

#include "core/error.h"
#include "core/parallel.h"

namespace kneesim {
namespace {

// A number for text; "-" when unknown.
// A table cell: "-" for unknown values (FormatCell), %.6g by default.
std::string Fmt(double v, const char* f = "%.6g") { return FormatCell(v, f); }


template <class M>
nlohmann::json MatrixJson(const M& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) row.push_back(JsonNumber(m(i, j)));
    rows.push_back(row);
  }
  return rows;
}

nlohmann::json VectorJson(const SynergyVector& v) {
  nlohmann::json a = nlohmann::json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(JsonNumber(v[i]));
  return a;
}

struct MeanSd {
  double mean = kNaN, sd = kNaN;
  int n = 0;
};
MeanSd Stats(const std::vector<double>& v) {
  MeanSd s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  double ss = 0;
  for (double x : v) ss += (x - s.mean) * (x - s.mean);
  s.sd = v.size() > 1 ? std::sqrt(ss / (v.size() - 1)) : 0.0;
  return s;
}


bool InSet(double c, const std::vector<double>& set) {
  for (double x : set)
    if (std::abs(x - c) < 1e-6) return true;
  return false;
}

// Aligned text table: the first row is the header; columns after the first are right-aligned.
class Table {
 public:
  void Row(std::vector<std::string> cells) { rows_.push_back(std::move(cells)); }
  std::string Str() const {
    std::vector<size_t> w;
    for (const auto& r : rows_)
      for (size_t i = 0; i < r.size(); ++i) {
        if (w.size() <= i) w.push_back(0);
        w[i] = std::max(w[i], Width(r[i]));
      }
    std::string out;
    for (const auto& r : rows_) {
      std::string line;
      for (size_t i = 0; i < r.size(); ++i) {
        const std::string pad(w[i] - Width(r[i]), ' ');
        line += (i ? "  " : "") + (i ? pad + r[i] : r[i] + pad);
      }
      while (!line.empty() && line.back() == ' ') line.pop_back();
      out += line + "\n";
    }
    return out;
  }

 private:
  static size_t Width(const std::string& s) {  // UTF-8 code points
    size_t n = 0;
    for (unsigned char c : s) n += (c & 0xC0) != 0x80;
    return n;
  }
  std::vector<std::vector<std::string>> rows_;
};

// The message of an InputError without its "field: " prefix.
std::string Bare(const InputError& e) {
  const std::string w = e.what();
  return e.field().empty() ? w : w.substr(std::min(w.size(), e.field().size() + 2));
}

std::string MeanSdStr(const MeanSd& s, const char* f = "%.4f") {
  if (s.n == 0) return "-";
  return Fmt(s.mean, f) + " (" + Fmt(s.sd, f) + ")";
}

}  // namespace

double TrialCadence(const ProcessedTrial& t) {
  return std::isfinite(t.trial.nominal_cadence_spm) ? t.trial.nominal_cadence_spm : t.cadence_spm;
}

double TrialCadenceClass(const ProcessedTrial& t) {
  if (std::isfinite(t.trial.nominal_cadence_spm)) return t.trial.nominal_cadence_spm;
  if (std::isfinite(t.cadence_spm)) return 5.0 * std::round(t.cadence_spm / 5.0);
  return kNaN;
}

std::vector<double> DefaultTrainCadences(const std::set<double>& steady_classes) {
  bool paper = true;
  for (double c : kPaperTrainCadencesSpm) paper = paper && steady_classes.count(c) > 0;
  if (paper) return kPaperTrainCadencesSpm;
  std::vector<double> fast;
  for (double c : steady_classes)
    if (c >= kMinTrainCadenceSpm) fast.push_back(c);
  if (!fast.empty()) return fast;
  return {steady_classes.begin(), steady_classes.end()};
}

std::vector<double> DefaultTrainCadences(const TrialLibrary& lib) {
  std::set<double> classes;
  for (const ProcessedTrial& t : lib.trials) {
    const double c = TrialCadenceClass(t);
    if (t.trial.condition == Condition::kSteady && !t.swings.empty() && std::isfinite(c)) classes.insert(c);
  }
  return DefaultTrainCadences(classes);
}

void AnalysisOptions::Validate() const {
  try {
    prosthesis.Validate();
  } catch (const InputError& e) {
    throw InputError("prosthesis_" + e.field(), Bare(e));
  }
  inertial.Validate();
  for (double c : train_cadences_spm.value_or(std::vector<double>{}))
    if (!(std::isfinite(c) && c >= 30 && c <= 200))
      throw InputError("train_cadences_spm", Fmt(c) + " steps/min is out of range; allowed [30, 200] steps/min");
  if (synergy_rank < 1 || synergy_rank > 6)
    throw InputError("synergy_rank", std::to_string(synergy_rank) + " is out of range; allowed 1..6");
}

AnalysisResult CalcAnalysis(const TrialLibrary& lib, const AnalysisOptions& opt, const ProgressFn& progress) {
  opt.Validate();
  AnalysisResult r;
  r.options = opt;
  if (r.options.data_source.empty()) r.options.data_source = lib.source.empty() ? "unnamed trials" : lib.source;
  r.num_trials = static_cast<int>(lib.trials.size());

  // 1. Inertial motion of every swing: the trials on as many threads as the machine has (each
  // trial's swings are independent), merged in the library's order so the result does not depend on
  // the thread count.
  const size_t nt = lib.trials.size();
  std::vector<std::vector<SwingAnalysis>> per_trial(nt);
  std::vector<std::vector<SkippedSwing>> skipped_per_trial(nt);
  auto analyse_trial = [&](size_t k) {
    const ProcessedTrial& t = lib.trials[k];
    for (int i = 0; i < static_cast<int>(t.swings.size()); ++i) {
      try {
        const SwingReference ref = MakeSwingReference(t, i);
        SwingAnalysis a;
        a.subject = t.trial.subject.empty() ? "unknown" : t.trial.subject;
        a.condition = t.trial.condition;
        a.cadence_spm = TrialCadence(t);
        a.cadence_class_spm = TrialCadenceClass(t);
        a.motion = CalcInertialMotion(ref, opt.prosthesis, opt.inertial);
        a.samples = MakeSwingSamples(ref, a.motion);
        a.samples.subject = a.subject;
        a.samples.condition = a.condition;
        a.samples.cadence_spm = a.cadence_spm;
        a.samples.cadence_class_spm = a.cadence_class_spm;
        per_trial[k].push_back(std::move(a));
      } catch (const InputError& e) {
        skipped_per_trial[k].push_back({t.trial.id, i, e.what()});
      }
    }
    if (t.swings.empty()) skipped_per_trial[k].push_back({t.trial.id, -1, "the trial has no prosthetic-side swing"});
  };
  std::mutex progress_mu;
  int done = 0;
  ParallelFor(nt, WorkerCount(0, nt, 8), [&](size_t k) {
    analyse_trial(k);
    std::lock_guard<std::mutex> lock(progress_mu);
    ++done;
    if (progress) progress(done, r.num_trials);
  });
  for (size_t k = 0; k < nt; ++k) {
    for (auto& a : per_trial[k]) r.swings.push_back(std::move(a));
    for (auto& sk : skipped_per_trial[k]) r.skipped.push_back(std::move(sk));
  }
  if (r.swings.empty())
    throw InputError("data", "no swing of the " + std::to_string(r.num_trials) + " trial(s) can be analysed" +
                                 (r.skipped.empty() ? std::string() : " (first problem: " + r.skipped.front().reason + ")"));

  // Steady swings with a cadence, by (subject, cadence class) and by trial.
  std::vector<const SwingAnalysis*> steady;
  for (const auto& s : r.swings)
    if (s.condition == Condition::kSteady) {
      if (std::isfinite(s.cadence_class_spm))
        steady.push_back(&s);
      else
        r.notes.push_back("swing " + std::to_string(s.motion.swing_index) + " of " + s.motion.trial_id +
                          ": no cadence (no nominal cadence and too few events), left out of the cadence analyses");
    }
  if (steady.empty()) r.notes.push_back("no steady-walking swing with a cadence: Tables II-IV and Fig. 8 are skipped");
  std::map<std::pair<std::string, double>, std::vector<const SwingSamples*>> groups;
  std::map<std::string, std::vector<const SwingSamples*>> by_trial;
  std::set<double> classes;
  for (const SwingAnalysis* s : steady) {
    groups[{s->subject, s->cadence_class_spm}].push_back(&s->samples);
    by_trial[s->motion.trial_id].push_back(&s->samples);
    classes.insert(s->cadence_class_spm);
  }

  // Fig. 3: phase errors by cadence class.
  for (double c : classes) {
    std::vector<double> ini, mid, ter, cost, nmin;
    for (const SwingAnalysis* s : steady)
      if (s->cadence_class_spm == c) {
        ini.push_back(s->motion.phase_error.initial_rad);
        mid.push_back(s->motion.phase_error.mid_rad);
        ter.push_back(s->motion.phase_error.terminal_rad);
        cost.push_back(s->motion.cost_rad2s);
        nmin.push_back(static_cast<double>(s->motion.local_minima.size()));
      }
    PhaseErrorRow row;
    row.cadence_spm = c;
    row.n = static_cast<int>(ini.size());
    const MeanSd a = Stats(ini), b = Stats(mid), d = Stats(ter);
    row.mean = {a.mean, b.mean, d.mean};
    row.sd = {a.sd, b.sd, d.sd};
    row.mean_cost_rad2s = Stats(cost).mean;
    row.mean_local_minima = Stats(nmin).mean;
    r.phase_errors.push_back(row);
  }

  // 2. Synergy and fixed maps per subject and cadence class (Table II, Eqs. (12), (14)).
  const ContributionFormula alt = opt.contribution == ContributionFormula::kSingularValues
                                      ? ContributionFormula::kSquaredSingularValues
                                      : ContributionFormula::kSingularValues;
  for (const auto& [key, sw] : groups) {
    SubjectCadenceResult g;
    g.subject = key.first;
    g.cadence_spm = key.second;
    g.num_swings = static_cast<int>(sw.size());
    try {
      g.synergy = CalcSynergy(StackSynergyData(sw));
      g.num_samples = g.synergy.num_samples;
      g.contribution_pct = g.synergy.ContributionPct(opt.contribution);
      g.contribution_pct_alt = g.synergy.ContributionPct(alt);
      g.fixed_map = CalcFixedMap(sw);
      g.fixed_map_rms_rad = CalcMapRms(g.fixed_map, sw);
      g.synergy_map_rms_rad = CalcMapRms(CalcSynergyMap(g.synergy, opt.synergy_rank), sw);
      r.by_subject_cadence.push_back(std::move(g));
    } catch (const InputError& e) {
      r.notes.push_back("subject " + key.first + " at " + Fmt(key.second) + " steps/min: " + e.what());
    }
  }

  // 3. Table III: per-trial A against cadence, per subject and pooled.
  {
    struct TrialA {
      std::string subject;
      double cadence;
      MapMatrix a;
    };
    std::vector<TrialA> ta;
    for (const auto& [id, sw] : by_trial) {
      try {
        ta.push_back({sw.front()->subject, sw.front()->cadence_spm, CalcFixedMap(sw)});
      } catch (const InputError& e) {
        r.notes.push_back("Table III: trial " + id + ": " + e.what());
      }
    }
    std::set<std::string> subjects;
    for (const auto& t : ta) subjects.insert(t.subject);
    std::vector<std::string> keys(subjects.begin(), subjects.end());
    if (subjects.size() > 1) keys.push_back("all");
    for (const std::string& s : keys) {
      std::vector<double> x;
      std::vector<std::array<double, 10>> y;
      for (const auto& t : ta)
        if (s == "all" || t.subject == s) {
          x.push_back(t.cadence);
          std::array<double, 10> e;
          for (int k = 0; k < 10; ++k) e[k] = t.a(k / 5, k % 5);
          y.push_back(e);
        }
      AVsCadence row;
      row.subject = s;
      row.num_trials = static_cast<int>(x.size());
      if (x.size() < 3) {
        r.notes.push_back("Table III, subject " + s + ": " + std::to_string(x.size()) +
                          " steady trial(s); a regression of a_ij on cadence with a p-value needs at least 3");
        continue;
      }
      try {
        for (int k = 0; k < 10; ++k) {
          std::vector<double> yk(x.size());
          for (size_t i = 0; i < x.size(); ++i) yk[i] = y[i][k];
          row.fit[k] = CalcLinearFit(x, yk, "a" + std::to_string(k / 5 + 1) + std::to_string(k % 5 + 1));
        }
        r.a_vs_cadence.push_back(row);
      } catch (const InputError& e) {
        r.notes.push_back("Table III, subject " + s + " (" + std::to_string(x.size()) + " trials): " + e.what());
      }
    }
  }

  // 4. Fig. 8: cadence from the state at toe-off, Eq. (15), on every steady swing.
  if (!steady.empty()) {
    std::vector<Theta12> th;
    std::vector<double> cad;
    for (const SwingAnalysis* s : steady)
      if (std::isfinite(s->cadence_spm)) {
        th.push_back(s->samples.theta12_toe_off);
        cad.push_back(s->cadence_spm);
      }
    try {
      r.cadence_estimator = CalcCadenceEstimator(th, cad);
      for (double c : classes) {
        std::vector<double> est;
        for (const SwingAnalysis* s : steady)
          if (s->cadence_class_spm == c) est.push_back(r.cadence_estimator->Estimate(s->samples.theta12_toe_off));
        const MeanSd m = Stats(est);
        r.cadence_estimates.push_back({c, m.n, m.mean, m.sd});
      }
    } catch (const InputError& e) {
      r.notes.push_back(std::string("Fig. 8: ") + e.what());
    }
  }

  // 5. Table IV: the adaptive map, Eq. (16), fitted on the training cadences.
  const std::vector<double> train_req = opt.train_cadences_spm ? *opt.train_cadences_spm : DefaultTrainCadences(classes);
  if (!opt.train_cadences_spm && !steady.empty() && train_req != kPaperTrainCadencesSpm)
    r.notes.push_back("training cadences: the data has no steady swing at one or more of the paper's classes (85, 100, "
                      "115, 130 steps/min), so Eq. (16) is fitted on every class of the data at or above " +
                      Fmt(kMinTrainCadenceSpm, "%.0f") + " steps/min instead; --train-cadences chooses them");
  std::vector<const SwingSamples*> train, all_steady;
  std::set<std::string> train_ids;
  for (const SwingAnalysis* s : steady) {
    all_steady.push_back(&s->samples);
    if (train_req.empty() || InSet(s->cadence_class_spm, train_req)) {
      train.push_back(&s->samples);
      train_ids.insert(s->motion.trial_id);
    }
  }
  for (double c : classes)
    if (train_req.empty() || InSet(c, train_req)) r.train_cadences_spm.push_back(c);
  for (double c : train_req)
    if (!classes.count(c) && !steady.empty())
      r.notes.push_back("training cadence " + Fmt(c) + " steps/min: no steady swing at this cadence class in the data");
  r.training_trial_ids.assign(train_ids.begin(), train_ids.end());
  r.num_training_swings = static_cast<int>(train.size());
  if (!steady.empty()) {
    try {
      r.adaptive_map = CalcAdaptiveMap(train);
      if (r.adaptive_map->rank < 25)
        r.notes.push_back("Table IV: the " + std::to_string(train.size()) + " training swings determine only " +
                          std::to_string(r.adaptive_map->rank) +
                          " of the 25 directions of each row of beta (their states at toe-off are nearly dependent); "
                          "the minimum-norm solution is used, expect poor extrapolation");
      std::vector<double> tr;
      for (const SwingSamples* s : train) tr.push_back(CalcAdaptiveRms(*r.adaptive_map, *s));
      r.adaptive_training_rms_rad = Stats(tr).mean;
      for (double c : classes) {
        std::vector<double> v;
        for (const SwingSamples* s : all_steady)
          if (s->cadence_class_spm == c) v.push_back(CalcAdaptiveRms(*r.adaptive_map, *s));
        const MeanSd m = Stats(v);
        r.adaptive_rms.push_back({c, InSet(c, r.train_cadences_spm), m.n, m.mean, m.sd});
      }
    } catch (const InputError& e) {
      r.notes.push_back(std::string("Table IV: ") + e.what());
    }
    if (r.adaptive_map) {
      try {
        const std::vector<double> cv = CalcLeaveOneSubjectOutRms(train, all_steady);
        for (double c : classes) {
          std::vector<double> v;
          for (size_t i = 0; i < all_steady.size(); ++i)
            if (all_steady[i]->cadence_class_spm == c) v.push_back(cv[i]);
          const MeanSd m = Stats(v);
          r.adaptive_cv_rms.push_back({c, InSet(c, r.train_cadences_spm), m.n, m.mean, m.sd});
        }
      } catch (const InputError& e) {
        r.notes.push_back("Table IV, cross-validation: " + Bare(e));
      }
    }
  }

  // 6. Initiation (first swing) and termination (last swing) trials.
  std::vector<const SwingSamples*> init, term;
  std::map<std::string, const SwingSamples*> last_of_term;
  for (const auto& s : r.swings) {
    if (s.condition == Condition::kInitiation && s.motion.swing_index == 0) {
      init.push_back(&s.samples);
      r.initiation_trial_ids.push_back(s.motion.trial_id);
    }
    if (s.condition == Condition::kTermination) last_of_term[s.motion.trial_id] = &s.samples;  // swings in order
  }
  for (const auto& [id, s] : last_of_term) term.push_back(s);
  r.num_initiation_swings = static_cast<int>(init.size());
  r.num_termination_swings = static_cast<int>(term.size());
  if (!init.empty()) {
    try {
      r.initiation_map = CalcFixedMap(init);
      r.initiation_map_rms_rad = CalcMapRms(*r.initiation_map, init);
      r.initiation_contribution_pct = CalcSynergy(StackSynergyData(init)).ContributionPct(opt.contribution);
    } catch (const InputError& e) {
      r.notes.push_back(std::string("initiation map: ") + e.what());
    }
  }
  if (r.adaptive_map) {
    auto mean_rms = [&](const std::vector<const SwingSamples*>& v) {
      std::vector<double> x;
      for (const SwingSamples* s : v) x.push_back(CalcAdaptiveRms(*r.adaptive_map, *s));
      return Stats(x).mean;
    };
    r.adaptive_on_initiation_rms_rad = mean_rms(init);
    r.adaptive_on_termination_rms_rad = mean_rms(term);
  }
  return r;
}

// ---------------------------------------------------------------------------------------------

nlohmann::json AnalysisJson(const AnalysisResult& r) {
  using nlohmann::json;
  json j;
  const AnalysisOptions& o = r.options;
  j["options"] = {{"prosthesis",
                   {{"mass_kg", o.prosthesis.mass_kg},
                    {"length_m", o.prosthesis.length_m},
                    {"com_from_knee_m", o.prosthesis.com_from_knee_m},
                    {"inertia_kgm2", o.prosthesis.inertia_kgm2}}},
                  {"ode_abs_tol", o.inertial.abs_tol},
                  {"ode_rel_tol", o.inertial.rel_tol},
                  {"t_q_grid_points", o.inertial.grid_points},
                  {"t_q_search", o.inertial.search_whole_swing ? "whole_swing" : "t1_t2"},
                  {"train_cadences_spm", o.train_cadences_spm ? nlohmann::json(*o.train_cadences_spm) : nlohmann::json("auto")},
                  {"contribution_formula", ToString(o.contribution)},
                  {"synergy_rank", o.synergy_rank},
                  {"data_source", o.data_source}};
  j["num_trials"] = r.num_trials;

  json im = json::array();
  for (const auto& s : r.swings) {
    const InertialMotion& m = s.motion;
    json minima = json::array();
    for (const auto& c : m.local_minima) minima.push_back({{"t_q_s", c.t_q_s}, {"cost_rad2s", c.cost_rad2s}});
    im.push_back({{"trial", m.trial_id},
                  {"swing", m.swing_index},
                  {"subject", s.subject},
                  {"condition", ToString(s.condition)},
                  {"cadence_spm", JsonNumber(s.cadence_spm)},
                  {"toe_off_s", m.toe_off_s},
                  {"heel_contact_s", m.heel_contact_s},
                  {"t1_s", m.t1_s},
                  {"t2_s", m.t2_s},
                  {"t_q_s", m.t_q_s},
                  {"cost_rad2s", m.cost_rad2s},
                  {"local_minima", minima},
                  {"phase_error_rad",
                   {{"initial", JsonNumber(m.phase_error.initial_rad)},
                    {"mid", JsonNumber(m.phase_error.mid_rad)},
                    {"terminal", JsonNumber(m.phase_error.terminal_rad)}}}});
  }
  j["inertial_motion"] = im;

  json syn = json::array(), fm = json::array();
  for (const auto& g : r.by_subject_cadence) {
    syn.push_back({{"subject", g.subject},
                   {"cadence_spm", g.cadence_spm},
                   {"num_swings", g.num_swings},
                   {"num_samples", g.num_samples},
                   {"contribution_pct", VectorJson(g.contribution_pct)},
                   {"contribution_formula", ToString(o.contribution)},
                   {"contribution_pct_alt", VectorJson(g.contribution_pct_alt)},
                   {"singular_values", VectorJson(g.synergy.singular_values)},
                   {"modes_for_99_pct", g.synergy.ModesFor(99.0, o.contribution)},
                   {"x0", VectorJson(g.synergy.mean_x0)},
                   {"modes_u", MatrixJson(g.synergy.modes_u)}});
    fm.push_back({{"subject", g.subject},
                  {"cadence_spm", g.cadence_spm},
                  {"num_swings", g.num_swings},
                  {"A", MatrixJson(g.fixed_map)},
                  {"rms_rad", JsonNumber(g.fixed_map_rms_rad)},
                  {"synergy_map_rms_rad", JsonNumber(g.synergy_map_rms_rad)}});
  }
  j["synergy"] = syn;
  j["fixed_map"] = fm;

  json av = json::array();
  for (const auto& a : r.a_vs_cadence) {
    Eigen::Matrix<double, 2, 5> r2, p, slope;
    for (int k = 0; k < 10; ++k) {
      r2(k / 5, k % 5) = a.fit[k].r2;
      p(k / 5, k % 5) = a.fit[k].p_value;
      slope(k / 5, k % 5) = a.fit[k].slope;
    }
    av.push_back({{"subject", a.subject},
                  {"num_trials", a.num_trials},
                  {"r2", MatrixJson(r2)},
                  {"p_value", MatrixJson(p)},
                  {"slope_per_spm", MatrixJson(slope)}});
  }
  j["a_vs_cadence_r2"] = av;

  if (r.cadence_estimator) {
    const CadenceEstimator& e = *r.cadence_estimator;
    json rows = json::array();
    for (const auto& c : r.cadence_estimates)
      rows.push_back({{"cadence_spm", c.cadence_spm},
                      {"n", c.n},
                      {"mean_estimate_spm", JsonNumber(c.mean_estimate_spm)},
                      {"sd_estimate_spm", JsonNumber(c.sd_estimate_spm)}});
    j["cadence_estimator"] = {{"c", std::vector<double>(e.c.data(), e.c.data() + 5)},
                              {"r2", JsonNumber(e.r2)},
                              {"rms_spm", JsonNumber(e.rms_spm)},
                              {"n", e.n},
                              {"by_cadence", rows}};
  } else {
    j["cadence_estimator"] = nullptr;
  }

  auto rms_rows = [](const std::vector<RmsRow>& v) {
    json a = json::array();
    for (const auto& x : v)
      a.push_back({{"cadence_spm", x.cadence_spm},
                   {"in_training", x.in_training},
                   {"n", x.n},
                   {"mean_rad", JsonNumber(x.mean_rad)},
                   {"sd_rad", JsonNumber(x.sd_rad)}});
    return a;
  };
  if (r.adaptive_map) {
    j["adaptive_map"] = {{"train_cadences_spm", r.train_cadences_spm},
                         {"num_training_swings", r.num_training_swings},
                         {"rank", r.adaptive_map->rank},
                         {"beta", MatrixJson(r.adaptive_map->beta)},
                         {"training_rms_rad", JsonNumber(r.adaptive_training_rms_rad)},
                         {"rms_rad_by_cadence", rms_rows(r.adaptive_rms)},
                         {"cv_rms_rad_by_cadence", rms_rows(r.adaptive_cv_rms)}};
  } else {
    j["adaptive_map"] = nullptr;
  }

  j["initiation"] = {{"num_swings", r.num_initiation_swings},
                     {"A", r.initiation_map ? MatrixJson(*r.initiation_map) : json(nullptr)},
                     {"fixed_map_rms_rad", JsonNumber(r.initiation_map_rms_rad)},
                     {"contribution_pct", r.initiation_contribution_pct ? VectorJson(*r.initiation_contribution_pct) : json(nullptr)},
                     {"adaptive_map_rms_rad", JsonNumber(r.adaptive_on_initiation_rms_rad)},
                     {"num_termination_swings", r.num_termination_swings},
                     {"adaptive_map_on_termination_rms_rad", JsonNumber(r.adaptive_on_termination_rms_rad)}};
  json sk = json::array();
  for (const auto& s : r.skipped) sk.push_back({{"trial", s.trial_id}, {"swing", s.swing_index}, {"reason", s.reason}});
  j["skipped_swings"] = sk;
  j["notes"] = r.notes;
  return j;
}

std::string AnalysisTables(const AnalysisResult& r) {
  std::ostringstream out;
  const AnalysisOptions& o = r.options;
  out << "Analysis of " << r.num_trials << " trials: " << r.swings.size() << " swings analysed, " << r.skipped.size()
      << " skipped. Prosthesis m3 " << Fmt(o.prosthesis.mass_kg) << " kg, l3 " << Fmt(o.prosthesis.length_m)
      << " m, lg3 " << Fmt(o.prosthesis.com_from_knee_m) << " m, I3 " << Fmt(o.prosthesis.inertia_kgm2) << " kg m^2.\n\n";

  out << "Fig. 3  Inertial motion vs measured knee, Eq. (6): mean |q3_ref - q3_IM| per phase [rad], mean (SD) over steady swings\n";
  {
    Table t;
    t.Row({"cadence[spm]", "swings", "initial[rad]", "mid[rad]", "terminal[rad]", "J(T_Q)[rad^2 s]", "minima"});
    for (const auto& p : r.phase_errors)
      t.Row({Fmt(p.cadence_spm, "%.0f"), std::to_string(p.n), MeanSdStr({p.mean.initial_rad, p.sd.initial_rad, p.n}),
             MeanSdStr({p.mean.mid_rad, p.sd.mid_rad, p.n}), MeanSdStr({p.mean.terminal_rad, p.sd.terminal_rad, p.n}),
             Fmt(p.mean_cost_rad2s, "%.3g"), Fmt(p.mean_local_minima, "%.1f")});
    out << t.Str() << "\n";
  }

  auto synergy_table = [&](ContributionFormula f, bool alt) {
    Table t;
    t.Row({"cadence[spm]", "subjects", "mode1[%]", "mode2[%]", "mode3[%]", "mode4[%]", "mode5[%]", "mode6[%]",
           "modes1-4[%]", "modes>=99%"});
    std::map<double, std::vector<const SubjectCadenceResult*>> by_c;
    for (const auto& g : r.by_subject_cadence) by_c[g.cadence_spm].push_back(&g);
    for (const auto& [c, gs] : by_c) {
      SynergyVector m = SynergyVector::Zero();
      double modes = 0;
      for (const auto* g : gs) {
        m += alt ? g->contribution_pct_alt : g->contribution_pct;
        modes += g->synergy.ModesFor(99.0, f);
      }
      m /= static_cast<double>(gs.size());
      std::vector<std::string> row = {Fmt(c, "%.0f"), std::to_string(gs.size())};
      for (int i = 0; i < 6; ++i) row.push_back(Fmt(m[i], m[i] < 0.1 ? "%.4f" : "%.2f"));
      row.push_back(Fmt(m.head<4>().sum(), "%.3f"));
      row.push_back(Fmt(modes / gs.size(), "%.1f"));
      t.Row(row);
    }
    return t.Str();
  };
  const ContributionFormula alt = o.contribution == ContributionFormula::kSingularValues
                                      ? ContributionFormula::kSquaredSingularValues
                                      : ContributionFormula::kSingularValues;
  auto formula_name = [](ContributionFormula f) {
    return f == ContributionFormula::kSingularValues ? "s_i / sum s" : "s_i^2 / sum s^2";
  };
  out << "Table II  Contribution ratio of each synergy mode [%] (" << formula_name(o.contribution)
      << "), mean over subjects; modes>=99%: modes needed for 99 %\n"
      << synergy_table(o.contribution, false) << "\n";
  out << "Table II with the other formula (" << formula_name(alt) << ")\n" << synergy_table(alt, true) << "\n";

  out << "Fixed map, Eq. (14) per subject and cadence: RMS of q3 against the inertial motion [rad], mean (SD) over subjects;\n"
         "Eq. (12) with the first "
      << o.synergy_rank << " synergy modes for comparison\n";
  {
    Table t;
    t.Row({"cadence[spm]", "subjects", "Eq.(14) RMS[rad]", "Eq.(12) RMS[rad]"});
    std::map<double, std::vector<double>> a, b;
    for (const auto& g : r.by_subject_cadence) {
      a[g.cadence_spm].push_back(g.fixed_map_rms_rad);
      b[g.cadence_spm].push_back(g.synergy_map_rms_rad);
    }
    for (const auto& [c, v] : a)
      t.Row({Fmt(c, "%.0f"), std::to_string(v.size()), MeanSdStr(Stats(v)), MeanSdStr(Stats(b[c]))});
    out << t.Str() << "\n";
  }

  out << "Table III  R^2 of each a_ij (A of Eq. (14) per trial) against cadence; ** p < 0.01, * p < 0.05, "
         "\xE2\x80\xA0 p < 0.1\n";
  if (r.a_vs_cadence.empty()) {
    out << "(not computed: see the notes)\n\n";
  } else {
    Table t;
    t.Row({"subject", "trials", "row", "a_i1", "a_i2", "a_i3", "a_i4", "a_i5"});
    for (const auto& a : r.a_vs_cadence)
      for (int i = 0; i < 2; ++i) {
        std::vector<std::string> row = {i == 0 ? a.subject : "", i == 0 ? std::to_string(a.num_trials) : "",
                                        i == 0 ? "a1j" : "a2j"};
        for (int k = 0; k < 5; ++k) {
          const LinearFit& f = a.fit[5 * i + k];
          row.push_back(Fmt(f.r2, f.r2 < 0.01 ? "%.4f" : "%.2f") + SignificanceMark(f.p_value));
        }
        t.Row(row);
      }
    out << t.Str() << "\n";
  }

  out << "Fig. 8  Cadence estimated from the state at toe-off, Eq. (15)\n";
  if (!r.cadence_estimator) {
    out << "(not computed: see the notes)\n\n";
  } else {
    const CadenceEstimator& e = *r.cadence_estimator;
    out << "c = [" << Fmt(e.c[0], "%.4g") << ", " << Fmt(e.c[1], "%.4g") << ", " << Fmt(e.c[2], "%.4g") << ", "
        << Fmt(e.c[3], "%.4g") << ", " << Fmt(e.c[4], "%.4g") << "] (q1, q1_dot, q2, q2_dot, 1), R^2 = " << Fmt(e.r2, "%.3f")
        << ", RMS = " << Fmt(e.rms_spm, "%.2f") << " steps/min over " << e.n << " swings\n";
    Table t;
    t.Row({"cadence[spm]", "swings", "estimate[spm] mean (SD)"});
    for (const auto& c : r.cadence_estimates)
      t.Row({Fmt(c.cadence_spm, "%.0f"), std::to_string(c.n), MeanSdStr({c.mean_estimate_spm, c.sd_estimate_spm, c.n}, "%.1f")});
    out << t.Str() << "\n";
  }

  out << "Table IV  RMS error between Eq. (16) and the inertial motion [rad], mean (SD) over swings; trained on ";
  for (size_t i = 0; i < r.train_cadences_spm.size(); ++i) out << (i ? ", " : "") << Fmt(r.train_cadences_spm[i], "%.0f");
  out << " steps/min (" << r.num_training_swings << " swings); CV: leave-one-subject-out\n";
  if (!r.adaptive_map) {
    out << "(not computed: see the notes)\n\n";
  } else {
    Table t;
    t.Row({"cadence[spm]", "trained", "swings", "RMS[rad]", "CV RMS[rad]"});
    for (size_t i = 0; i < r.adaptive_rms.size(); ++i) {
      const RmsRow& a = r.adaptive_rms[i];
      const RmsRow* b = i < r.adaptive_cv_rms.size() ? &r.adaptive_cv_rms[i] : nullptr;
      t.Row({Fmt(a.cadence_spm, "%.0f"), a.in_training ? "yes" : "no", std::to_string(a.n), MeanSdStr({a.mean_rad, a.sd_rad, a.n}),
             b ? MeanSdStr({b->mean_rad, b->sd_rad, b->n}) : "-"});
    }
    out << t.Str() << "\n";
  }

  out << "Initiation and termination (paper IV-C): RMS of q3 against the inertial motion [rad]\n";
  {
    Table t;
    t.Row({"swings", "map", "RMS[rad]"});
    t.Row({std::to_string(r.num_initiation_swings) + " initiation (first swing)", "Eq. (14) fitted on them",
           Fmt(r.initiation_map_rms_rad, "%.4f")});
    t.Row({std::to_string(r.num_initiation_swings) + " initiation (first swing)", "Eq. (16)",
           Fmt(r.adaptive_on_initiation_rms_rad, "%.4f")});
    t.Row({std::to_string(r.num_termination_swings) + " termination (last swing)", "Eq. (16)",
           Fmt(r.adaptive_on_termination_rms_rad, "%.4f")});
    out << t.Str();
    if (r.initiation_contribution_pct) {
      const SynergyVector& c = *r.initiation_contribution_pct;
      out << "initiation synergy (" << formula_name(o.contribution) << "): modes 1-4 " << Fmt(c.head<4>().sum(), "%.3f")
          << " %, mode 1 " << Fmt(c[0], "%.2f") << " %\n";
    }
    out << "\n";
  }

  if (!r.skipped.empty()) {
    out << "Skipped swings: " << r.skipped.size() << "\n";
    const size_t shown = std::min<size_t>(r.skipped.size(), 10);
    for (size_t i = 0; i < shown; ++i) out << "  " << r.skipped[i].reason << "\n";
    if (shown < r.skipped.size()) out << "  ... (all of them in the JSON output)\n";
    out << "\n";
  }
  if (!r.notes.empty()) {
    out << "Notes\n";
    for (const auto& n : r.notes) out << "  " << n << "\n";
  }
  return out.str();
}

FittedMaps MakeFittedMaps(const AnalysisResult& r) {
  if (!r.adaptive_map) {
    std::string why = "no steady-walking swings";
    for (const auto& n : r.notes)
      if (n.rfind("Table IV: ", 0) == 0) why = n.substr(10);
    throw InputError("save_map", "no adaptive map was fitted: " + why);
  }
  FittedMaps m;
  m.prosthesis = r.options.prosthesis;
  m.train_cadences_spm = r.train_cadences_spm;
  m.data_source = r.options.data_source;  // CalcAnalysis filled it from the library when unset
  m.trial_ids = r.training_trial_ids;
  m.trial_ids.insert(m.trial_ids.end(), r.initiation_trial_ids.begin(), r.initiation_trial_ids.end());
  m.num_training_swings = r.num_training_swings;
  m.adaptive = *r.adaptive_map;
  m.adaptive_rms_rad = r.adaptive_training_rms_rad;
  m.initiation = r.initiation_map;
  m.num_initiation_swings = r.num_initiation_swings;
  m.cadence = r.cadence_estimator;
  return m;
}

}  // namespace kneesim
