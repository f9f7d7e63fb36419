// The map fitted on the uploaded trials (parameter training_set = uploads): refused with the
// number of swings it needs while the uploads cannot support Eq. (16), fitted on them once they
// can, and driving the run instead of the library's map. Uploads of real recordings from
// ../shared/gait (read from there).
#include "web_fixture.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace kneesim::testing {
namespace {

using nlohmann::json;

const char* const kJson = "application/json";

httplib::Result Upload(httplib::Client& c, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  httplib::MultipartFormDataItems items = {
      {"file", ss.str(), std::filesystem::path(path).filename().string(), "application/octet-stream"}};
  return c.Post("/api/datasets", items);
}

TEST(WebTrainingSetReal, TheMapFittedOnTheUploadsDrivesTheRunOnceTheyHaveEnoughSwings) {
  const std::string dir = std::string(KNEESIM_GAIT_DIR) + "/schreiber-moissenet-2019/";
  if (!std::filesystem::exists(dir)) GTEST_SKIP() << "real gait recordings not found at " << KNEESIM_GAIT_DIR;
  TestServer s;
  auto c = s.Client();
  auto sim = [&](const json& b) { return c->Post("/api/simulate", b.dump(), kJson); };

  // Without uploads: refused, naming the field and what is needed.
  auto r = sim({{"training_set", "uploads"}});
  EXPECT_API_ERROR(r, 422, "unusable", "training_set");
  EXPECT_NE(Json(r)["error"]["message"].get<std::string>().find("at least 5 steady swings"), std::string::npos)
      << r->body;

  // One trial: too few swings; the message says how many there are and how many are needed.
  auto u = Upload(*c, dir + "2014001/2014001_C4_05.c3d");
  ASSERT_TRUE(u);
  ASSERT_EQ(u->status, 201) << u->body;
  const int first_swings = static_cast<int>(Json(u)["trial"]["swings"].size());
  ASSERT_LT(first_swings, 5);  // measured: a walk across the capture volume holds 1-2 swings of a side
  r = sim({{"trial", "2014001_C4_05"}, {"training_set", "uploads"}});
  EXPECT_API_ERROR(r, 422, "unusable", "training_set");
  const std::string msg = Json(r)["error"]["message"];
  EXPECT_NE(msg.find(std::to_string(first_swings) + " steady swing"), std::string::npos) << msg;
  EXPECT_NE(msg.find("at least 5"), std::string::npos) << msg;
  // The library's map still drives it.
  auto lib = sim({{"trial", "2014001_C4_05"}});
  ASSERT_EQ(lib->status, 200) << lib->body;

  // Comfortable and fast walks of several participants: two cadence classes, enough swings.
  // The C4 and C5 walks of the first three participant folders (sorted), whatever they are named.
  std::vector<std::string> files;
  std::vector<std::filesystem::path> folders;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.is_directory()) folders.push_back(e.path());
  std::sort(folders.begin(), folders.end());
  for (size_t k = 0; k < folders.size() && k < 3; ++k)
    for (const auto& e : std::filesystem::directory_iterator(folders[k])) {
      const std::string name = e.path().filename().string();
      if (e.path().extension() == ".c3d" &&
          (name.find("_C4_") != std::string::npos || name.find("_C5_") != std::string::npos) &&
          name != "2014001_C4_05.c3d")
        files.push_back(e.path().string());
    }
  std::sort(files.begin(), files.end());
  int swings = first_swings;
  for (const std::string& f : files) {
    auto up = Upload(*c, f);
    ASSERT_TRUE(up);
    ASSERT_EQ(up->status, 201) << f << ": " << up->body;
    swings += static_cast<int>(Json(up)["trial"]["swings"].size());
  }
  if (swings < 5) GTEST_SKIP() << "the recordings found hold " << swings << " swings";
  auto own = sim({{"trial", "2014001_C4_05"}, {"training_set", "uploads"}});
  ASSERT_TRUE(own);
  ASSERT_EQ(own->status, 200) << own->body;
  const json jo = Json(own), jl = Json(lib);
  EXPECT_EQ(jo["request"]["training_set"], "uploads");
  EXPECT_EQ(jl["request"]["training_set"], "library");
  EXPECT_NE(jo["controller_source"].get<std::string>().find("fitted on uploaded trials"), std::string::npos)
      << jo["controller_source"];
  EXPECT_EQ(jl["controller_source"].get<std::string>().find("uploaded"), std::string::npos) << jl["controller_source"];
  // A different map: the desired knee differs from the library map's (measured: up to 0.55 rad
  // with 9 uploaded swings of 3 participants against the test library; 0.01 rad is far above
  // round-off and far below what a different fit gives).
  const json& qo = jo["series"]["q3d_rad"];
  const json& ql = jl["series"]["q3d_rad"];
  ASSERT_EQ(qo.size(), ql.size());
  double max_diff = 0;
  for (size_t i = 0; i < qo.size(); ++i)
    if (qo[i].is_number() && ql[i].is_number())
      max_diff = std::max(max_diff, std::abs(qo[i].get<double>() - ql[i].get<double>()));
  EXPECT_GT(max_diff, 0.01) << "rad";
  // The uploads' fit is cached like the library's: the same request again fits nothing.
  const uint64_t fits = Json(c->Get("/api/health"))["fits"]["computed"];
  ASSERT_EQ(sim({{"trial", "2014001_C4_05"}, {"training_set", "uploads"}})->status, 200);
  EXPECT_EQ(Json(c->Get("/api/health"))["fits"]["computed"], fits);
  // The rival controllers are fitted on the same set as the maps (they took the library's before).
  for (const char* controller : {"impedance", "clme", "phase"}) {
    auto ro = sim({{"trial", "2014001_C4_05"}, {"controller", controller}, {"training_set", "uploads"}});
    auto rl = sim({{"trial", "2014001_C4_05"}, {"controller", controller}});
    ASSERT_TRUE(ro && rl);
    ASSERT_EQ(ro->status, 200) << controller << ": " << ro->body;
    ASSERT_EQ(rl->status, 200) << controller << ": " << rl->body;
    const std::string so = Json(ro)["controller_source"], sl = Json(rl)["controller_source"];
    EXPECT_NE(so.find("of uploaded trials"), std::string::npos) << controller << ": " << so;
    EXPECT_EQ(sl.find("uploaded"), std::string::npos) << controller << ": " << sl;
  }
  // Not a training set.
  EXPECT_API_ERROR(sim({{"training_set", "mine"}}), 400, "out_of_range", "training_set");
}

}  // namespace
}  // namespace kneesim::testing
