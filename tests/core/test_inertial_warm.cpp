// The warm-started inertial motion (CalcInertialMotionNear: Brent near Table I's minima on a
// fixed-step J, the final motion at fixed half-frame steps) against the cold search
// (CalcInertialMotion, adaptive ODE) on every training swing of the built-in library, and the maps
// fitted from each (what a refit for a new equivalent pendulum length gives, issue 11).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>

#include "core/gait/library.h"
#include "core/method/analysis.h"
#include "core/method/inertial.h"
#include "core/parallel.h"

namespace kneesim {
namespace {

TEST(InertialWarm, MatchesTheColdSearchAndItsMaps) {
  const TrialLibrary lib = LoadTrials({}, {});
  std::vector<const ProcessedTrial*> trials;
  for (const auto& t : lib.trials) trials.push_back(&t);
  // Table I's minima per swing, as the Simulator keeps them.
  struct Key {
    const ProcessedTrial* t;
    int swing;
  };
  std::vector<Key> keys;
  std::vector<InertialMotion> seeds;
  std::map<std::pair<const ProcessedTrial*, int>, size_t> index;
  AnalysisOptions cold;
  CalcKneeMaps(trials, cold, [&](const ProcessedTrial& t, int swing, const SwingReference& ref) {
    InertialMotion im = CalcInertialMotion(ref, ProsthesisParams{});
    static std::mutex mu;
    std::lock_guard<std::mutex> lock(mu);
    index[{&t, swing}] = seeds.size();
    seeds.push_back(im);
    return im;
  });
  ASSERT_GT(seeds.size(), 200u);
  for (double length : {0.44, 0.55, 0.67}) {
    AnalysisOptions ao;
    ao.prosthesis = PendulumOfLength(length);
    double worst_tq = 0, worst_q3 = 0;
    int switched = 0, n = 0;
    std::mutex mu;
    const FittedMaps a = CalcKneeMaps(trials, ao);  // cold
    const FittedMaps b = CalcKneeMaps(trials, ao, [&](const ProcessedTrial& t, int swing, const SwingReference& ref) {
      const InertialMotion w = CalcInertialMotionNear(ref, ao.prosthesis, ao.inertial,
                                                      seeds[index.at({&t, swing})].local_minima);
      const InertialMotion c = CalcInertialMotion(ref, ao.prosthesis, ao.inertial);
      std::lock_guard<std::mutex> lock(mu);
      ++n;
      // A cold search may settle in another local minimum than the warm one (J nearly equal at
      // both): such swings are counted, not compared.
      if (std::abs(w.t_q_s - c.t_q_s) > 1e-3) {
        ++switched;
        return w;
      }
      worst_tq = std::max(worst_tq, std::abs(w.t_q_s - c.t_q_s));
      for (size_t k = 0; k < w.q3_rad.size(); ++k) worst_q3 = std::max(worst_q3, std::abs(w.q3_rad[k] - c.q3_rad[k]));
      return w;
    });
    double dbeta = (a.adaptive.beta - b.adaptive.beta).cwiseAbs().maxCoeff() / a.adaptive.beta.cwiseAbs().maxCoeff();
    std::printf(
        "L = %.2f m: %d swings, %d in another minimum; |dT_Q| <= %.2e s, |dq3| <= %.2e rad; "
        "max |d beta| / max |beta| %.2e; training RMS %.6f vs %.6f rad\n",
        length, n, switched, worst_tq, worst_q3, dbeta, a.adaptive_rms_rad, b.adaptive_rms_rad);
    // Measured at L = 0.44 / 0.55 / 0.67 m: 2 / 0 / 0 of 282 swings in another minimum; |dT_Q| <=
    // 6.5e-5 / 6.4e-5 / 4.5e-5 s (Brent's resolution, 2^-13 of the 0.1-0.2 s range, plus the cold
    // search's own ODE error: its T_Q is within 4e-5 s of a 1e-11 integration, the warm one's within
    // 3e-6 s); |dq3| <= 4.8e-4 rad (the motion moves with T_Q); training RMS equal within 1.2e-5 rad;
    // max |d beta| / max |beta| 8.1e-3 / 3.8e-3 / 2.9e-3 (the two swings in another minimum at
    // 0.44 m). Bounds about twice the measured values.
    EXPECT_LE(switched, 6);
    EXPECT_LE(worst_tq, 1.3e-4);
    EXPECT_LE(worst_q3, 1e-3);
    EXPECT_NEAR(a.adaptive_rms_rad, b.adaptive_rms_rad, 5e-5);
    EXPECT_LE(dbeta, 2e-2);
  }
}

}  // namespace
}  // namespace kneesim
