// Seeded random numbers of the synthesizer (internal to core/synth).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>

#include "core/types.h"

namespace kneesim::synth_detail {

// Seeded random numbers. The standard distributions are implementation-defined; these draws come
// from mt19937_64's standardised output only, so a seed gives the same trials on every platform.

inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
inline uint64_t MixSeed(uint64_t seed, uint64_t value) { return SplitMix64(seed ^ SplitMix64(value)); }
inline uint64_t HashString(const std::string& s) {  // FNV-1a
  uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ull;
  return h;
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  double Normal() {  // standard normal (Box-Muller)
    const double u1 = 1.0 - Uniform();
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  double Normal(double sd, double clip_sd = 2.5) { return sd * std::clamp(Normal(), -clip_sd, clip_sd); }

 private:
  std::mt19937_64 engine_;
};

}  // namespace kneesim::synth_detail
