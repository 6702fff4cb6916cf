// geolift resection against a real PostGIS (issue 15), on the synthetic campus whose database is
// built from the exact geometry and whose test photos, taken away from the database cameras, have
// exact poses (tests/support/resection_scene.h).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/support/pg_test.h"
#include "tests/support/resection_scene.h"

namespace geolift {
namespace {

namespace fs = std::filesystem;
using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

constexpr int kTestPhotos = 4;

class Resection : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    db_ = new TestDatabase;
    testing::MakeResectionScene(*db_, *dir_ / "scene", kTestPhotos);
  }
  static void TearDownTestSuite() {
    delete db_;
    delete dir_;
  }
  static fs::path Scene() { return *dir_ / "scene"; }
  static TempDir* dir_;
  static TestDatabase* db_;
};
TempDir* Resection::dir_ = nullptr;
TestDatabase* Resection::db_ = nullptr;

TEST_F(Resection, TestPhotosArePosedNearTheirTruthAndStoredForRendering) {
  const CliResult r = RunGeolift(
      *db_, {"resection", (Scene() / "test_photos" / "images").string(), "--reconstruction",
             "photos", "--camera", (Scene() / "test_photos" / "ground_truth").string(), "--json"});
  const nlohmann::json report = Json(r);
  ASSERT_EQ(report["results"].size(), static_cast<size_t>(kTestPhotos));
  int close = 0;
  for (const auto& photo : report["results"]) {
    const std::string name = photo["photo"];
    if (photo["status"] != "posed") {
      ADD_FAILURE() << name << ": " << photo.dump();
      continue;
    }
    const testing::PoseError e = testing::ErrorAgainstTruth(photo, Scene());
    close += e.position_m < 0.5 && e.angle_deg < 5;
    EXPECT_LT(e.position_m, 2.0) << name;
    EXPECT_GE(photo["inliers"].get<int>(), 12) << name;
    EXPECT_FALSE(photo["candidates"].empty());
  }
  EXPECT_GE(close, kTestPhotos - 1) << "posed within 0.5 m and 5 degrees";
  EXPECT_EQ(db_->Count("SELECT 1 FROM geolift.posed_images WHERE source = 'resection'"),
            report["posed"].get<int64_t>());
  EXPECT_EQ(db_->Count("geolift.resections"), kTestPhotos);
  // Ready for render: the posed photo is a posed image like any other.
  RunOk(*db_, {"render", "--image", "test_0001.jpg", "--out", (*dir_ / "render").string(),
               "--outputs", "depth,labels"});
  EXPECT_TRUE(fs::exists(*dir_ / "render" / "test_0001.jpg" / "depth.npy") ||
              fs::exists(*dir_ / "render" / "depth.npy"));

  // A second run finds every photo done and changes nothing.
  const std::string before = db_->Fingerprint();
  const nlohmann::json again = Json(RunGeolift(
      *db_, {"resection", (Scene() / "test_photos" / "images").string(), "--reconstruction",
             "photos", "--camera", (Scene() / "test_photos" / "ground_truth").string(), "--json"}));
  EXPECT_EQ(again["skipped"], kTestPhotos);
  EXPECT_EQ(db_->Fingerprint(), before);
}

TEST_F(Resection, BadPhotosAndReconstructionsWithoutDescriptorsAreRefusedNamingThem) {
  const fs::path bad = *dir_ / "bad";
  fs::create_directories(bad);
  std::ofstream(bad / "notes.jpg") << "not a photo";
  std::ifstream in(Scene() / "test_photos" / "images" / "test_0001.jpg", std::ios::binary);
  const std::string jpeg((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream(bad / "cut.jpg", std::ios::binary) << jpeg.substr(0, jpeg.size() / 2);
  std::ofstream(bad / "plain.jpg", std::ios::binary) << jpeg;  // no EXIF, no camera given
  const std::string before = db_->Fingerprint();
  const CliResult r =
      RunGeolift(*db_, {"resection", (bad / "notes.jpg").string(), (bad / "cut.jpg").string(),
                        (bad / "plain.jpg").string(), "--reconstruction", "photos"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("notes.jpg: not an image"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("cut.jpg"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("no EXIF focal length and no camera given"), std::string::npos) << r.out;
  EXPECT_EQ(db_->Fingerprint(), before) << "nothing stored for unreadable photos";

  // The generator's plain SfM model has no database.db: no descriptors.
  RunOk(*db_, {"ingest", "sfm", (Scene() / "sfm").string(), "--name", "plain"});
  RunOk(*db_, {"align", "plain", "--gcp", (Scene() / "gcp.csv").string()});
  const std::string aligned = db_->Fingerprint();
  const CliResult none = RunGeolift(
      *db_, {"resection", (Scene() / "test_photos" / "images" / "test_0001.jpg").string(),
             "--reconstruction", "plain", "--camera",
             (Scene() / "test_photos" / "ground_truth").string()});
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_NE(none.err.find("reconstruction plain has no descriptors"), std::string::npos)
      << none.err;
  EXPECT_NE(none.err.find("geolift features plain --images DIR"), std::string::npos);
  EXPECT_EQ(db_->Fingerprint(), aligned);
  const CliResult unknown =
      RunGeolift(*db_, {"resection", (bad / "plain.jpg").string(), "--reconstruction", "nope"});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_NE(unknown.err.find("no reconstruction named nope"), std::string::npos) << unknown.err;
}

}  // namespace
}  // namespace geolift
