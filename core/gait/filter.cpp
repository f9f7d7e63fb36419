#include "core/gait/filter.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/error.h"
#include "core/types.h"

namespace kneesim {
namespace {

struct Biquad {
  double b0, b1, b2, a1, a2;
};

// Second-order Butterworth low-pass by the bilinear transform with pre-warping.
Biquad DesignButter2(double rate_hz, double cutoff_hz) {
  const double wc = std::tan(kPi * cutoff_hz / rate_hz);
  const double k1 = std::sqrt(2.0) * wc, k2 = wc * wc;
  const double a0 = 1.0 + k1 + k2;
  Biquad q;
  q.b0 = k2 / a0;
  q.b1 = 2.0 * k2 / a0;
  q.b2 = k2 / a0;
  q.a1 = 2.0 * (k2 - 1.0) / a0;
  q.a2 = (1.0 - k1 + k2) / a0;
  return q;
}

// Runs the section over y in place, starting from the steady state of y[0].
void Run(const Biquad& q, std::vector<double>& y) {
  if (y.empty()) return;
  // Direct form II transposed, initial state for a constant input equal to y[0].
  const double x0 = y[0];
  double z1 = x0 - q.b0 * x0;
  double z2 = q.b2 * x0 - q.a2 * x0;
  for (double& v : y) {
    const double x = v;
    const double out = q.b0 * x + z1;
    z1 = q.b1 * x - q.a1 * out + z2;
    z2 = q.b2 * x - q.a2 * out;
    v = out;
  }
}

}  // namespace

std::vector<double> LowPassZeroLag(const std::vector<double>& x, double rate_hz, double cutoff_hz) {
  // The corrected cut-off of each pass must stay below the Nyquist frequency.
  const double max_cutoff_hz = 0.5 * rate_hz * 0.802;
  if (!(rate_hz > 0) || !(cutoff_hz > 0) || !(cutoff_hz < max_cutoff_hz))
    throw InputError("cutoff_hz", "must be in (0, " + std::to_string(max_cutoff_hz) + ") Hz for a rate of " +
                                      std::to_string(rate_hz) + " Hz, got " + std::to_string(cutoff_hz));
  const int n = static_cast<int>(x.size());
  if (n < 2) return x;
  const Biquad q = DesignButter2(rate_hz, cutoff_hz / 0.802);
  // Odd reflection about each end, about three time constants of the filter long.
  const int pad = std::min(n - 1, std::max(6, static_cast<int>(std::ceil(3.0 * rate_hz / cutoff_hz))));
  std::vector<double> y(n + 2 * pad);
  for (int i = 0; i < pad; ++i) y[i] = 2.0 * x[0] - x[pad - i];
  std::copy(x.begin(), x.end(), y.begin() + pad);
  for (int i = 0; i < pad; ++i) y[pad + n + i] = 2.0 * x[n - 1] - x[n - 2 - i];
  Run(q, y);
  std::reverse(y.begin(), y.end());
  Run(q, y);
  std::reverse(y.begin(), y.end());
  return std::vector<double>(y.begin() + pad, y.begin() + pad + n);
}

std::vector<double> Derivative(const std::vector<double>& x, double dt_s) {
  const int n = static_cast<int>(x.size());
  std::vector<double> d(n, 0.0);
  if (n < 2) return d;
  if (n == 2) {
    d[0] = d[1] = (x[1] - x[0]) / dt_s;
    return d;
  }
  for (int i = 1; i < n - 1; ++i) d[i] = (x[i + 1] - x[i - 1]) / (2.0 * dt_s);
  d[0] = (-3.0 * x[0] + 4.0 * x[1] - x[2]) / (2.0 * dt_s);
  d[n - 1] = (3.0 * x[n - 1] - 4.0 * x[n - 2] + x[n - 3]) / (2.0 * dt_s);
  return d;
}

int FillGapsLinear(std::vector<double>& x) {
  const int n = static_cast<int>(x.size());
  int first = -1;
  for (int i = 0; i < n; ++i)
    if (std::isfinite(x[i])) {
      first = i;
      break;
    }
  if (first < 0) return 0;
  int filled = 0;
  for (int i = 0; i < first; ++i, ++filled) x[i] = x[first];
  int last = first;
  for (int i = first + 1; i < n; ++i) {
    if (!std::isfinite(x[i])) continue;
    for (int j = last + 1; j < i; ++j, ++filled) x[j] = x[last] + (x[i] - x[last]) * (j - last) / double(i - last);
    last = i;
  }
  for (int i = last + 1; i < n; ++i, ++filled) x[i] = x[last];
  return filled;
}

}  // namespace kneesim
