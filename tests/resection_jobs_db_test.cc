// Issue 17: resection jobs, on the resection scene (tests/support/resection_scene.h). Two worker
// processes on a job of the test photos store exactly the posed images and resections rows that a
// one-process `geolift resection` of the same photos stores; a photo the map refuses is a done
// unit with its refusal stored, and a photo that cannot be read fails its unit with the reason.
#include <gmock/gmock.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/support/jobs_scene.h"
#include "tests/support/pg_test.h"
#include "tests/support/resection_scene.h"

namespace fs = std::filesystem;

namespace geolift::testing {
namespace {

constexpr int kTestPhotos = 4;

// What the resections stored, by photo, without row ids and timings: the resection row, its
// report and the posed image it made (camera and pose).
std::string ResectionRows(const TestDatabase& db) {
  return db.Scalar(
      "SELECT string_agg(concat_ws(' ', r.photo, r.photo_path, r.status, r.inliers, "
      "r.mean_error_px, r.cluster, r.keypoints, r.reason, (r.report - 'seconds')::text, p.name, "
      "p.source, p.model, p.width, p.height, p.params::text, p.qw, p.qx, p.qy, p.qz, p.tx, p.ty, "
      "p.tz, ST_AsEWKT(p.center)), '; ' ORDER BY r.photo) "
      "FROM resections r LEFT JOIN posed_images p ON p.id = r.posed_image_id");
}

int64_t Submit(const TestDatabase& db, const std::vector<std::string>& args, size_t units) {
  std::vector<std::string> all = {"jobs", "submit", "resection"};
  all.insert(all.end(), args.begin(), args.end());
  all.push_back("--json");
  const nlohmann::json j = Json(RunGeolift(db, all));
  EXPECT_EQ(j["units"], units);
  return j["job"].get<int64_t>();
}

TEST(ResectionJobsDb, TwoWorkersStoreWhatOneProcessResectionStores) {
  TestDatabase db;
  TempDir dir;
  const fs::path scene = dir / "scene";
  MakeResectionScene(db, scene, kTestPhotos);
  const std::string photos = (scene / "test_photos" / "images").string();
  const std::string cameras = (scene / "test_photos" / "ground_truth").string();
  const std::vector<std::string> options = {"--reconstruction", "photos", "--camera", cameras};

  std::vector<std::string> args = {photos};
  args.insert(args.end(), options.begin(), options.end());
  const int64_t job = Submit(db, args, kTestPhotos);
  {
    auto a = StartWorker(db, job);
    auto b = StartWorker(db, job);
    EXPECT_EQ(a->Wait(600), 0) << a->Log();
    EXPECT_EQ(b->Wait(600), 0) << b->Log();
  }
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE state = 'done'"), kTestPhotos);
  EXPECT_EQ(db.Count("SELECT 1 FROM job_unit_attempts WHERE outcome = 'done'"), kTestPhotos);
  EXPECT_GE(db.Count("SELECT 1 FROM posed_images WHERE source = 'resection'"), kTestPhotos - 1);
  const std::string by_workers = ResectionRows(db);
  EXPECT_EQ(db.Count("resections"), kTestPhotos);

  // The one-process command, redoing the same photos, stores the same rows.
  std::vector<std::string> command = {"resection", photos};
  command.insert(command.end(), options.begin(), options.end());
  command.push_back("--retry");
  RunOk(db, command);
  EXPECT_EQ(ResectionRows(db), by_workers);

  // A job of photos done before skips them (as the command does without --retry).
  const int64_t again = Submit(db, args, kTestPhotos);
  {
    auto w = StartWorker(db, again, {"--json"});
    EXPECT_EQ(w->Wait(600), 0) << w->Log();
    EXPECT_EQ(Json({0, w->Output(), ""})["skipped"], kTestPhotos);
  }
  EXPECT_EQ(ResectionRows(db), by_workers);
}

TEST(ResectionJobsDb, ARefusedPhotoIsADoneUnitAndAnUnreadableOneFailsWithTheReason) {
  TestDatabase db;
  TempDir dir;
  const fs::path scene = dir / "scene";
  MakeResectionScene(db, scene, 1);
  fs::create_directories(dir / "bad");
  std::ofstream(dir / "bad" / "notes.jpg") << "not a photo";
  // No pose can have this many inliers: the photo is refused, and says why.
  const int64_t job =
      Submit(db,
             {(scene / "test_photos" / "images" / "test_0001.jpg").string(),
              (dir / "bad" / "notes.jpg").string(), "--reconstruction", "photos", "--camera",
              (scene / "test_photos" / "ground_truth").string(), "--min-inliers", "100000"},
             2);
  {
    auto w = StartWorker(db, job);
    EXPECT_EQ(w->Wait(600), 1) << w->Log();  // a unit failed
    EXPECT_THAT(w->Log(), ::testing::HasSubstr("test_0001.jpg: done: refused: "));
  }
  const nlohmann::json status =
      Json(RunGeolift(db, {"jobs", "status", std::to_string(job), "--json"}));
  EXPECT_EQ(status["done"], 1);
  EXPECT_EQ(status["failed"], 1);
  ASSERT_EQ(status["failed_units"].size(), 1u);
  EXPECT_EQ(status["failed_units"][0]["key"], "notes.jpg");
  EXPECT_THAT(status["failed_units"][0]["error"].get<std::string>(),
              ::testing::HasSubstr("notes.jpg: not an image"));
  EXPECT_EQ(db.Scalar("SELECT status || ' ' || (reason <> '')::text FROM resections"),
            "refused true");
  EXPECT_EQ(db.Count("SELECT 1 FROM posed_images WHERE source = 'resection'"), 0);

  // Refused before the job is made, once: a reconstruction that is not there.
  const CliResult none =
      RunGeolift(db, {"jobs", "submit", "resection", (dir / "bad" / "notes.jpg").string(),
                      "--reconstruction", "nope"});
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_THAT(none.err, ::testing::HasSubstr("no reconstruction named nope"));
  EXPECT_EQ(db.Count("jobs"), 1);
  // Slurm: the array's script, nothing made.
  const CliResult dry =
      RunGeolift(db, {"slurm", "submit", "resection", (dir / "bad").string(), "--reconstruction",
                      "photos", "--workers", "3", "--dry-run"});
  ASSERT_EQ(dry.exit_code, 0) << dry.err;
  EXPECT_THAT(dry.out, ::testing::HasSubstr("#SBATCH --array=0-2\n"));
  EXPECT_THAT(dry.out,
              ::testing::HasSubstr("/geolift' worker --job JOB_ID --lease-s 60 --grace-s 20\n"));
  EXPECT_EQ(db.Count("jobs"), 1);
}

}  // namespace
}  // namespace geolift::testing
