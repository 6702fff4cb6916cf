// Resection where only the map can tell the twins apart (issue 15, "strictly more with the map on
// the repeated-facade scenes"): geolift-synth --repeated-facades 4 --row-across puts every test
// camera in a passage between the buildings across the street from a row of identical buildings,
// where the spots one or more facade periods along (which make the same photo) are inside those
// buildings and out of the photo's view (tests/synth: SynthRepeatedFacadesTest.
// RowAcrossPutsEveryTwinSpotInsideABuildingOutOfView). With the map, every photo is posed right;
// without it, the twin spots are as good as the true one, and some photos are posed at one.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/support/pg_test.h"
#include "tests/support/resection_scene.h"

namespace geolift {
namespace {

namespace fs = std::filesystem;
using testing::Json;
using testing::RunGeolift;
using testing::TempDir;
using testing::TestDatabase;

constexpr int kTestPhotos = 8;

class ResectionTwins : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    db_ = new TestDatabase;
    testing::MakeResectionScene(
        *db_, *dir_ / "scene",
        {"--seed", "1", "--repeated-facades", "4", "--row-across", "--cameras", "18",
         "--test-photos", std::to_string(kTestPhotos), "--supersample", "1"});
  }
  static void TearDownTestSuite() {
    delete db_;
    delete dir_;
  }
  static fs::path Scene() { return *dir_ / "scene"; }

  struct Score {
    int near = 0;   // within 0.25 m and 2 degrees of the exact pose
    int close = 0;  // within 0.5 m and 5 degrees
    std::string misses;
  };
  // Resections every test photo again with these flags and scores them on their exact poses.
  static Score Resection(const std::vector<std::string>& flags) {
    std::vector<std::string> args = {"resection",
                                     (Scene() / "test_photos" / "images").string(),
                                     "--reconstruction",
                                     "photos",
                                     "--retry",
                                     "--camera",
                                     (Scene() / "test_photos" / "ground_truth").string(),
                                     "--json"};
    args.insert(args.end(), flags.begin(), flags.end());
    const nlohmann::json report = Json(RunGeolift(*db_, args));
    EXPECT_EQ(report["results"].size(), static_cast<size_t>(kTestPhotos));
    Score score;
    for (const auto& photo : report["results"]) {
      const std::string name = photo["photo"];
      if (photo["status"] != "posed") {
        score.misses += name + " not posed; ";
        continue;
      }
      const testing::PoseError e = testing::ErrorAgainstTruth(photo, Scene());
      score.near += e.position_m < 0.25 && e.angle_deg < 2;
      score.close += e.position_m < 0.5 && e.angle_deg < 5;
      if (!(e.position_m < 0.25 && e.angle_deg < 2))
        score.misses += fmt::format("{} {:.2f} m {:.2f} deg; ", name, e.position_m, e.angle_deg);
    }
    return score;
  }
  static TempDir* dir_;
  static TestDatabase* db_;
};
TempDir* ResectionTwins::dir_ = nullptr;
TestDatabase* ResectionTwins::db_ = nullptr;

// The twin spots are inside the buildings across: with the map every photo is posed at its true
// spot (within 0.5 m and 5 degrees; the pose of a photo whose own twin's facade the database
// barely knows comes from a twin's pose moved by the row's period, as accurate as that pose), and
// without it the twins' poses win on inliers.
TEST_F(ResectionTwins, TheMapPosesEveryPhotoWhereWithoutItTheTwinsWin) {
  const Score map = Resection({});
  const Score blind = Resection({"--no-gis"});
  const Score unshifted = Resection({"--no-twin-shifts"});
  std::printf(
      "0.25 m / 2 deg and 0.5 m / 5 deg of %d: map %d, %d; no map %d, %d; map without twin "
      "shifts %d, %d\n",
      kTestPhotos, map.near, map.close, blind.near, blind.close, unshifted.near, unshifted.close);
  EXPECT_EQ(map.close, kTestPhotos) << map.misses;
  EXPECT_GE(map.near, kTestPhotos - 1) << map.misses;
  EXPECT_LT(blind.close, map.close) << "no map: " << blind.misses;
  EXPECT_LT(blind.near, map.near) << "no map: " << blind.misses;
  EXPECT_LT(unshifted.close, map.close) << "without twin shifts: " << unshifted.misses;
}

}  // namespace
}  // namespace geolift
