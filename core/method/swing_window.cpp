#include "core/method/swing_window.h"

#include <cmath>

#include "core/error.h"

namespace kneesim {

double TrialCadence(const ProcessedTrial& t) {
  return std::isfinite(t.trial.nominal_cadence_spm) ? t.trial.nominal_cadence_spm : t.cadence_spm;
}

SwingWindow MakeSwingWindow(const ProcessedTrial& t, int swing_index) {
  if (swing_index < 0 || swing_index >= static_cast<int>(t.swings.size()))
    throw InputError("swing", "trial " + t.trial.id + " has no swing " + std::to_string(swing_index) + " (it has " +
                                  std::to_string(t.swings.size()) + ")");
  const Swing& sw = t.swings[swing_index];
  SwingWindow w;
  w.trial_id = t.trial.id;
  w.subject = t.trial.subject;
  w.condition = t.trial.condition;
  w.cadence_spm = TrialCadence(t);
  w.swing_index = swing_index;
  w.toe_off_s = sw.toe_off_s;
  w.heel_contact_s = sw.heel_contact_s;
  w.first_frame = sw.first_frame;
  w.last_frame = sw.last_frame;
  return w;
}

}  // namespace kneesim
