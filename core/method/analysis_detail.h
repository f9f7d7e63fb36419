// What the analysis (analysis.cpp) and its report (analysis_report.cpp) share: the table cell
// format and the mean (SD) of a list. Internal to core/method.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "core/text_util.h"
#include "core/types.h"

namespace kneesim::analysis_detail {

// A table cell or a number in a note: "-" for unknown values (FormatCell), %.6g by default.
inline std::string Fmt(double v, const char* f = "%.6g") { return FormatCell(v, f); }

// Mean and sample SD of n values (SD 0 for one value; both NaN for none).
struct MeanSd {
  double mean = kNaN, sd = kNaN;
  int n = 0;
};
inline MeanSd CalcMeanSd(const std::vector<double>& v) {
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

}  // namespace kneesim::analysis_detail
