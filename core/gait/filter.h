// Signal processing: zero-lag Butterworth low-pass, finite differences, gap filling.
#pragma once

#include <vector>

namespace kneesim {

// Zero-lag 4th-order Butterworth low-pass: a 2nd-order section run forward and backward, its
// cut-off raised by 1/0.802 so that the double pass has its -3 dB point at cutoff_hz (Winter,
// Biomechanics and Motor Control of Human Movement, 4th ed., 2009, sec. 3.4.4). Ends are padded
// by odd reflection. Requires 0 < cutoff_hz < 0.5 rate_hz and finite input.
std::vector<double> LowPassZeroLag(const std::vector<double>& x, double rate_hz, double cutoff_hz);

// First derivative by central differences (second-order one-sided at the ends), uniform step dt_s.
std::vector<double> Derivative(const std::vector<double>& x, double dt_s);

// Fills NaN runs by linear interpolation between the finite neighbours (constant at the ends).
// Returns the number of filled samples; all-NaN input is left unchanged.
int FillGapsLinear(std::vector<double>& x);

}  // namespace kneesim
