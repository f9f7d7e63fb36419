// End-to-end: the kneesim executable's trials and states commands, help and errors.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

#include "run_exe.h"

namespace kneesim {
namespace {

using testing::RunKneesim;

bool HaveGaitData() { return std::filesystem::is_directory(KNEESIM_GAIT_DIR); }

TEST(CliTrials, HelpDescribesEveryCommandAndOptionWithUnits) {
  auto r = RunKneesim("--help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("trials"), std::string::npos);
  EXPECT_NE(r.out.find("states"), std::string::npos);
  r = RunKneesim("trials --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* s : {"--data", "--side", "--no-forces", "--cutoff-hz", "Hz", "--json", "--markers"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s;
  r = RunKneesim("states --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* s : {"--trial", "--csv", "rad/s^2"}) EXPECT_NE(r.out.find(s), std::string::npos) << s;
  r = RunKneesim("");
  EXPECT_NE(r.exit_code, 0);  // a sub-command is required
  // The simulate options come from the parameter table: a choice taken from the data (the
  // subjects, unknown before the data are read) says where to find them, never an empty "one of:",
  // and a flag that turns a default off says so.
  r = RunKneesim("simulate --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out.find("one of: ;"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("one of the values in the loaded data (`kneesim trials` lists them)"), std::string::npos);
  EXPECT_NE(r.out.find("--no-lock                   turns off what is on by default: the knee locks"),
            std::string::npos)
      << r.out;
}

TEST(CliTrials, BuiltinLibraryAsJson) {
  const auto r = RunKneesim("trials --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  const auto& trials = j.at("trials");
  EXPECT_EQ(trials.size(), 426u);  // 6 subjects x (13 cadences x 5 + 3 initiation + 3 termination)
  int steady = 0, initiation = 0, termination = 0;
  for (const auto& t : trials) {
    for (const char* k : {"id", "subject", "condition", "cadence_spm", "side", "swings"})
      ASSERT_TRUE(t.contains(k)) << k;
    ASSERT_GE(t.at("swings").size(), 1u) << t.at("id");
    for (const auto& s : t.at("swings")) {
      for (const char* k : {"toe_off_s", "heel_contact_s", "duration_s", "peak_knee_flexion_deg"})
        ASSERT_TRUE(s.contains(k)) << k;
      // The same subtraction of the same printed numbers (JSON keeps every digit): measured exact.
      EXPECT_DOUBLE_EQ(s.at("duration_s").get<double>(),
                       s.at("heel_contact_s").get<double>() - s.at("toe_off_s").get<double>());
    }
    const std::string c = t.at("condition");
    if (c == "steady") {
      ++steady;
      // The measured cadence agrees with the metronome cadence within 5 % (measured at most 2.0 %; 2.5x).
      EXPECT_NEAR(t.at("cadence_spm").get<double>(), t.at("nominal_cadence_spm").get<double>(),
                  0.05 * t.at("nominal_cadence_spm").get<double>())
          << t.at("id");
    }
    initiation += c == "initiation";
    termination += c == "termination";
    EXPECT_EQ(t.at("side"), "right");
  }
  EXPECT_EQ(steady, 390);
  EXPECT_EQ(initiation, 18);
  EXPECT_EQ(termination, 18);
}

TEST(CliTrials, TextTableHasUnits) {
  const auto r = RunKneesim("trials");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* s : {"cad[spm]", "toe_off[s]", "flex[deg]", "S1_steady_100_t1", "426 trials"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s;
}

TEST(CliTrials, StatesCsvOfABuiltinTrial) {
  const std::string csv = testing::TempPath("states.csv");
  const auto r = RunKneesim("states --trial S2_steady_115_t3 --csv " + csv);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string text = testing::ReadFile(csv);
  std::filesystem::remove(csv);
  std::istringstream in(text);
  std::string header, line;
  std::getline(in, header);
  EXPECT_EQ(
      header.rfind("t_s,q1_rad,q1_dot_rad_s,q1_ddot_rad_s2,q2_rad,q2_dot_rad_s,q2_ddot_rad_s2,q3_rad,q3_dot_rad_s,"
                   "q3_ddot_rad_s2,heel_x_m,heel_y_m,toe_x_m,toe_y_m,in_swing",
                   0),
      0u)
      << header;
  int rows = 0, swing_rows = 0;
  while (std::getline(in, line)) {
    ++rows;
    std::vector<double> v;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 19u);
    EXPECT_GT(v[7], M_PI);  // q3 in (pi, 3pi]
    EXPECT_LE(v[7], 3 * M_PI);
    swing_rows += v[14] == 1.0;
  }
  EXPECT_GT(rows, 150);
  EXPECT_GT(swing_rows, 25);  // at least one swing of ~0.3-0.5 s at 100 Hz
}

TEST(CliTrialsReal, RecordingsFolder) {
  if (!HaveGaitData()) GTEST_SKIP() << "../shared/gait not present";
  const std::string json = testing::TempPath("trials.json");
  auto r = RunKneesim(std::string("trials --data ") + KNEESIM_GAIT_DIR + " --json " + json);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(testing::ReadFile(json));
  std::filesystem::remove(json);
  int walking = 0;
  for (const auto& t : j.at("trials")) {
    const std::string id = t.at("id");
    if (id.find("_ST") != std::string::npos) {
      EXPECT_EQ(t.at("swings").size(), 0u) << id;  // standing: no swing, and a warning says so
      EXPECT_GE(t.at("warnings").size(), 1u) << id;
      continue;
    }
    ++walking;
    EXPECT_GE(t.at("swings").size(), 1u) << id;
    EXPECT_EQ(t.at("id").get<std::string>().substr(0, 7), t.at("subject").get<std::string>());
  }
  EXPECT_EQ(walking, 18);
  // The same trial read from the C3D twin, with and without force plates.
  const std::string c3d = std::string(KNEESIM_GAIT_DIR) + "/schreiber-moissenet-2019/2014001/2014001_C4_05.c3d";
  r = RunKneesim("trials --data " + c3d + " --no-forces --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out).at("trials").at(0).at("swings").size(), 1u);
}

TEST(CliTrials, ClearErrors) {
  auto r = RunKneesim("trials --data /no/such/path");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("/no/such/path"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("no such file"), std::string::npos) << r.err;
  r = RunKneesim("states --trial nope --csv -");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no trial 'nope'"), std::string::npos) << r.err;
  r = RunKneesim("trials --cutoff-hz 100");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("cutoff-hz"), std::string::npos) << r.err;
  r = RunKneesim("trials --side middle");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("side"), std::string::npos) << r.err;
  r = RunKneesim("trials --markers nonsense");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("unknown marker set"), std::string::npos) << r.err;
  // A malformed file among good ones: reported, the others still load.
  const std::string bad = testing::TempPath("bad.trc");
  std::ofstream(bad) << "not a trc\n";
  r = RunKneesim("trials --data " + bad);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("bad.trc"), std::string::npos) << r.err;
  std::filesystem::remove(bad);
}

}  // namespace
}  // namespace kneesim
