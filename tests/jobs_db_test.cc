// Issue 17: work units in the database (migration 0015) and `geolift worker`. On the query scene
// (tests/support/query_scene.h) with six posed cameras: two worker processes on one context job
// write exactly the files of a one-process `geolift context`; a worker killed (SIGKILL) in the
// middle of a unit loses it when its lease expires and the other worker redoes it, each unit
// completed once (job_unit_attempts), no partial folder left; a unit made to fail is shown by
// `jobs status` with its error and done after `jobs retry`. The queue's own promises (SKIP LOCKED,
// leases, completion only under the current claim) are tested on the library.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include "core/camera_file.h"
#include "core/error.h"
#include "jobs/queue.h"
#include "query/context_output.h"
#include "sql/posed_images.h"
#include "tests/support/child_process.h"
#include "tests/support/jobs_scene.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift::testing {
namespace {

int64_t SubmitContextJob(const TestDatabase& db, const fs::path& out,
                         const std::vector<std::string>& extra = {}) {
  std::vector<std::string> args = {"jobs",  "submit",     "context", "--all",
                                   "--out", out.string(), "--json"};
  args.insert(args.end(), extra.begin(), extra.end());
  const nlohmann::json j = Json(RunGeolift(db, args));
  EXPECT_EQ(j["units"], kJobsSceneCameras + 1);  // the six and the query scene's own
  return j["job"].get<int64_t>();
}

void ExpectExits(ChildProcess& worker, int code) {
  EXPECT_EQ(worker.Wait(300), code) << worker.Output() << worker.Log();
}

// Every unit done, and completed by exactly one attempt.
void ExpectEachUnitDoneOnce(const TestDatabase& db, int64_t job) {
  const std::string j = std::to_string(job);
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE job_id = " + j + " AND state = 'done'"),
            kJobsSceneCameras + 1);
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE job_id = " + j + " AND state <> 'done'"), 0);
  EXPECT_EQ(db.Count("SELECT unit_id FROM job_unit_attempts a JOIN job_units u ON u.id = "
                     "a.unit_id WHERE u.job_id = " +
                     j + " AND outcome = 'done' GROUP BY unit_id HAVING count(*) = 1"),
            kJobsSceneCameras + 1);
}

// The entries of `out` that units stage in (none is left once a job is done).
std::vector<std::string> StagingFolders(const fs::path& out) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(out))
    if (e.path().filename().string().rfind(".geolift-work", 0) == 0)
      names.push_back(e.path().filename().string());
  return names;
}

TEST(JobsDb, TwoWorkersWriteTheFilesOfOneProcessContext) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  const int64_t job = SubmitContextJob(db, dir / "shared", {"--contact-sheet"});
  {
    auto a = StartWorker(db, job);
    auto b = StartWorker(db, job);
    ExpectExits(*a, 0);
    ExpectExits(*b, 0);
  }
  ExpectEachUnitDoneOnce(db, job);
  const std::string seen_by_workers = VisibilityRows(db);
  EXPECT_NE(seen_by_workers, "");
  RunOk(db, {"context", "--all", "--out", (dir / "single").string(), "--contact-sheet"});
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));
  EXPECT_EQ(VisibilityRows(db), seen_by_workers);  // the same rows as geolift context stores
  EXPECT_THAT(StagingFolders(dir / "shared"), ::testing::IsEmpty());

  const nlohmann::json status =
      Json(RunGeolift(db, {"jobs", "status", std::to_string(job), "--json"}));
  EXPECT_EQ(status["done"], kJobsSceneCameras + 1);
  EXPECT_EQ(status["queued"], 0);
  EXPECT_EQ(status["kind"], "context");
}

TEST(JobsDb, AKilledWorkersUnitIsRedoneAfterItsLeaseAndCompletedOnce) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  const int64_t job = SubmitContextJob(db, dir / "shared");
  auto victim = StartWorker(db, job, {"--lease-s", "3"});
  const int64_t unit = StopInTheMiddleOfAUnit(db, *victim);
  ASSERT_GT(unit, 0);
  victim->Signal(SIGKILL);
  EXPECT_EQ(victim->Wait(30), -SIGKILL);
  const std::string u = std::to_string(unit);
  EXPECT_EQ(db.Scalar("SELECT state FROM job_units WHERE id = " + u), "running");

  auto other = StartWorker(db, job, {"--lease-s", "3"});
  const pid_t other_pid = other->pid();
  ExpectExits(*other, 0);
  ExpectEachUnitDoneOnce(db, job);
  // The killed worker's claim was lost; the other's second attempt completed the unit.
  EXPECT_EQ(
      db.Scalar("SELECT string_agg(attempt || ' ' || coalesce(outcome, 'open') || ' ' || "
                "(worker LIKE '%:" +
                std::to_string(other_pid) +
                "')::text, ', ' ORDER BY attempt) FROM job_unit_attempts WHERE unit_id = " + u),
      "1 lost false, 2 done true");
  EXPECT_EQ(db.Scalar("SELECT attempts FROM job_units WHERE id = " + u), "2");
  RunOk(db, {"context", "--all", "--out", (dir / "single").string()});
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));
  EXPECT_THAT(StagingFolders(dir / "shared"), ::testing::IsEmpty());  // the lost attempt's too
}

TEST(JobsDb, StatusShowsAFailedUnitWithItsErrorAndRetryRequeuesIt) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  // Something of the user's where one image's folder goes: the unit refuses to replace it.
  fs::create_directories(dir / "shared" / "cam_2");
  std::ofstream(dir / "shared" / "cam_2" / "notes.txt") << "mine\n";
  const int64_t job = SubmitContextJob(db, dir / "shared");
  const std::string id = std::to_string(job);
  {
    auto w = StartWorker(db, job);
    ExpectExits(*w, 1);
  }
  const nlohmann::json status = Json(RunGeolift(db, {"jobs", "status", id, "--json"}));
  EXPECT_EQ(status["failed"], 1);
  EXPECT_EQ(status["done"], kJobsSceneCameras);
  ASSERT_EQ(status["failed_units"].size(), 1u);
  EXPECT_EQ(status["failed_units"][0]["key"], "cam_2");
  EXPECT_THAT(status["failed_units"][0]["error"].get<std::string>(),
              ::testing::HasSubstr("holds files that are not geolift's context"));
  const CliResult text = RunGeolift(db, {"jobs", "status", id});
  EXPECT_THAT(text.out, ::testing::HasSubstr("1 failed"));
  EXPECT_THAT(text.out, ::testing::HasSubstr("failed cam_2"));
  EXPECT_FALSE(fs::exists(dir / "shared" / "cam_2" / "context.json"));  // nothing half-made

  fs::remove(dir / "shared" / "cam_2" / "notes.txt");
  const CliResult retried = RunGeolift(db, {"jobs", "retry", id});
  EXPECT_EQ(retried.exit_code, 0) << retried.err;
  EXPECT_THAT(retried.out, ::testing::HasSubstr("1 failed unit(s) queued again"));
  EXPECT_EQ(db.Scalar("SELECT state FROM job_units WHERE key = 'cam_2'"), "queued");
  {
    auto w = StartWorker(db, job);
    ExpectExits(*w, 0);
  }
  EXPECT_EQ(db.Scalar("SELECT string_agg(outcome, ' ' ORDER BY attempt) FROM job_unit_attempts a "
                      "JOIN job_units u ON u.id = a.unit_id WHERE u.key = 'cam_2'"),
            "failed done");
  RunOk(db, {"context", "--all", "--out", (dir / "single").string()});
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));

  const CliResult unknown = RunGeolift(db, {"jobs", "retry", "999"});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_THAT(unknown.err, ::testing::HasSubstr("there is no job 999"));
}

TEST(JobsDb, IndexJobStoresWhatGeoliftIndexStores) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  const nlohmann::json j = Json(RunGeolift(db, {"jobs", "submit", "index", "--all", "--json"}));
  {
    auto w = StartWorker(db, j["job"].get<int64_t>());
    ExpectExits(*w, 0);
  }
  const std::string by_worker = VisibilityRows(db);
  EXPECT_NE(by_worker, "");
  RunOk(db, {"index", "--all"});
  EXPECT_EQ(VisibilityRows(db), by_worker);
}

// The shared output folder's race (found by the jobs bench): each unit staged its files in a
// folder under OUT/.geolift-work, and a unit's cleanup removed .geolift-work when it was empty,
// also between another worker's making of .geolift-work and of its unit's folder in it. Now every
// attempt stages in a folder of its own directly in OUT. Hundreds of units of a few milliseconds
// on three workers: every image's folder is there and equals the one-process context's.
TEST(JobsDb, ThreeWorkersOnManyTinyUnitsLeaveEveryImagesFiles) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  constexpr int kTiny = 300;
  AddCameras(db, "tiny", kTiny, 16, 12, 0.25);
  const std::vector<std::string> outputs = {"--outputs", "depth,labels"};
  std::vector<std::string> submit = {
      "jobs", "submit", "context", "--all", "--out", (dir / "shared").string(), "--json"};
  submit.insert(submit.end(), outputs.begin(), outputs.end());
  const int64_t job = Json(RunGeolift(db, submit))["job"].get<int64_t>();
  {
    auto a = StartWorker(db, job, {"--jobs", "1"});
    auto b = StartWorker(db, job, {"--jobs", "1"});
    auto c = StartWorker(db, job, {"--jobs", "1"});
    ExpectExits(*a, 0);
    ExpectExits(*b, 0);
    ExpectExits(*c, 0);
  }
  const std::string j = std::to_string(job);
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE job_id = " + j + " AND state = 'done'"),
            kTiny + kJobsSceneCameras + 1);
  EXPECT_EQ(db.Count("SELECT 1 FROM job_unit_attempts WHERE outcome <> 'done'"), 0);
  int complete = 0;
  for (int i = 0; i < kTiny; ++i)
    complete += query::ContextComplete(dir / "shared" / fmt::format("tiny_{:03d}", i));
  EXPECT_EQ(complete, kTiny);
  EXPECT_THAT(StagingFolders(dir / "shared"), ::testing::IsEmpty());
  std::vector<std::string> single = {"context", "--all", "--out", (dir / "single").string()};
  single.insert(single.end(), outputs.begin(), outputs.end());
  RunOk(db, single);
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));
}

// The unit `worker` holds once it holds one (0 after `timeout_s`).
int64_t WaitUntilHolding(const TestDatabase& db, const ChildProcess& worker, int timeout_s) {
  sql::Connection conn = db.Connect();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    const sql::Result r = conn.Exec(HeldBy(worker));
    if (r.Rows() == 1) return r.Int(0, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return 0;
}

// SIGTERM (Slurm's time limit, scancel): a worker without grace hands its unit back at once, and
// the next worker takes it with no wait for the lease (120 s here); a worker with grace finishes
// its unit and claims no other. The job's files equal the one-process context's.
TEST(JobsDb, SigtermHandsTheUnitBackAtOnceOrFinishesItWithinTheGrace) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  // Two images of 2400 x 1800 pixels (with pictures and a contact sheet, seconds a unit on one
  // thread), so that the signal comes in the middle of a unit.
  AddCameras(db, "big", 2, 2400, 1800, 10);
  const std::vector<std::string> what = {"--images",  "big_000", "big_001",
                                         "--outputs", "png",     "--contact-sheet"};
  std::vector<std::string> submit = {
      "jobs", "submit", "context", "--out", (dir / "shared").string(), "--json"};
  submit.insert(submit.end(), what.begin(), what.end());
  const int64_t job = Json(RunGeolift(db, submit))["job"].get<int64_t>();
  const std::string j = std::to_string(job);
  const std::string attempts =
      "SELECT string_agg(u.key || ' ' || a.attempt || ' ' || coalesce(a.outcome, 'open') || "
      "coalesce(' ' || a.error, ''), ', ' ORDER BY u.id, a.attempt) FROM job_unit_attempts a JOIN "
      "job_units u ON u.id = a.unit_id WHERE u.job_id = " +
      j;
  auto hasty = StartWorker(db, job, {"--jobs", "1", "--lease-s", "120", "--grace-s", "0"});
  const int64_t unit = WaitUntilHolding(db, *hasty, 120);
  ASSERT_GT(unit, 0) << hasty->Log();
  hasty->Signal(SIGTERM);
  EXPECT_EQ(hasty->Wait(60), 0) << hasty->Log();
  EXPECT_THAT(hasty->Output(),
              ::testing::HasSubstr("stopped by Terminated, 1 unit(s) handed back"));
  const std::string u = std::to_string(unit);
  EXPECT_EQ(db.Scalar("SELECT state || ' ' || attempts || ' ' || lost_leases FROM job_units "
                      "WHERE id = " +
                      u),
            "queued 1 0");
  EXPECT_EQ(db.Scalar(attempts),
            "big_000 1 released its worker was asked to stop before the unit was done");

  auto patient = StartWorker(db, job, {"--jobs", "1", "--lease-s", "120", "--grace-s", "300"});
  // The unit handed back is claimed at once (the oldest queued), not after its lease.
  EXPECT_EQ(WaitUntilHolding(db, *patient, 30), unit) << patient->Log();
  patient->Signal(SIGTERM);
  EXPECT_EQ(patient->Wait(300), 0) << patient->Log();
  EXPECT_THAT(patient->Output(),
              ::testing::HasSubstr("1 unit(s) done (0 already complete), 0 failed, 0 lost"));
  EXPECT_EQ(db.Scalar(attempts),
            "big_000 1 released its worker was asked to stop before the unit was done, "
            "big_000 2 done");
  EXPECT_EQ(db.Scalar("SELECT state FROM job_units WHERE key = 'big_001' AND job_id = " + j),
            "queued");

  auto last = StartWorker(db, job);
  ExpectExits(*last, 0);
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE job_id = " + j + " AND state = 'done'"), 2);
  EXPECT_THAT(StagingFolders(dir / "shared"), ::testing::IsEmpty());
  std::vector<std::string> single = {"context", "--out", (dir / "single").string()};
  single.insert(single.end(), what.begin(), what.end());
  RunOk(db, single);
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));
}

// seg_features in a context job: each unit carries its image's detections from --detections (the
// workers do not read the file); the files equal those of geolift context --outputs seg_features.
TEST(JobsDb, SegFeaturesOfAContextJobEqualThoseOfOneProcessContext) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  const fs::path dets = dir / "dets.json";
  const std::string dets_json = R"({"images": [{"image": "cam_1", "detections": [
      {"box": [100, 120, 300, 400], "score": 0.8, "component": 1},
      {"box": [10.5, 20.25, 60, 90], "score": 0.3}]}]})";
  std::ofstream(dets) << dets_json;
  const std::vector<std::string> what = {
      "--images",     "cam_1",      "cam_2", "--outputs", "labels,seg_features",
      "--detections", dets.string()};
  std::vector<std::string> submit = {
      "jobs", "submit", "context", "--out", (dir / "shared").string(), "--json"};
  submit.insert(submit.end(), what.begin(), what.end());
  const nlohmann::json submitted = Json(RunGeolift(db, submit));
  EXPECT_EQ(submitted["units"], 2);
  fs::remove(dets);  // the units carry what they need
  {
    auto a = StartWorker(db, submitted["job"].get<int64_t>());
    auto b = StartWorker(db, submitted["job"].get<int64_t>());
    ExpectExits(*a, 0);
    ExpectExits(*b, 0);
  }
  const nlohmann::json legend_1 =
      nlohmann::json::parse(std::ifstream(dir / "shared" / "cam_1" / "seg_features.json"));
  const nlohmann::json legend_2 =
      nlohmann::json::parse(std::ifstream(dir / "shared" / "cam_2" / "seg_features.json"));
  EXPECT_EQ(legend_1.dump().find("\"detections_listed\":true") != std::string::npos, true)
      << legend_1.dump();
  EXPECT_EQ(legend_2.dump().find("\"detections_listed\":false") != std::string::npos, true)
      << legend_2.dump();
  std::ofstream(dets) << dets_json;  // again, for the one-process run
  std::vector<std::string> single = {"context", "--out", (dir / "single").string()};
  single.insert(single.end(), what.begin(), what.end());
  RunOk(db, single);
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));

  const CliResult no_seg = RunGeolift(
      db, {"jobs", "submit", "context", "--all", "--out", "x", "--detections", dets.string()});
  EXPECT_EQ(no_seg.exit_code, 2);
  EXPECT_THAT(no_seg.err, ::testing::HasSubstr("add it to --outputs"));
}

// The queue on the library: two claims take different units (SKIP LOCKED); a claim whose lease
// expired loses its unit to the next claim and can then neither renew nor complete it.
TEST(JobsDb, AnExpiredClaimCanNeitherRenewNorComplete) {
  TestDatabase db;
  sql::Connection a = db.Connect();
  sql::Connection b = db.Connect();
  const int64_t job = jobs::SubmitJob(a, "index", {{"range_m", 0}}, {{"one"}, {"two"}});
  jobs::ClaimOptions claim_a;
  claim_a.job_id = job;
  claim_a.lease_s = 1;
  claim_a.worker = "a";
  jobs::ClaimOptions claim_b = claim_a;
  claim_b.worker = "b";
  const auto one = jobs::ClaimUnit(a, claim_a);
  const auto two = jobs::ClaimUnit(b, claim_b);
  ASSERT_TRUE(one && two);
  EXPECT_EQ(one->key, "one");
  EXPECT_EQ(two->key, "two");
  EXPECT_FALSE(jobs::ClaimUnit(b, claim_b));  // both held, leases running
  ASSERT_TRUE(jobs::SecondsToNextExpiry(b, job));
  EXPECT_LE(*jobs::SecondsToNextExpiry(b, job), 1.0);
  EXPECT_TRUE(jobs::RenewLease(b, *two, 60));
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  const auto again = jobs::ClaimUnit(b, claim_b);  // one's lease expired; two's was renewed
  ASSERT_TRUE(again);
  EXPECT_EQ(again->key, "one");
  EXPECT_EQ(again->attempt, 2);
  EXPECT_FALSE(jobs::RenewLease(a, *one, 60));
  EXPECT_FALSE(jobs::CompleteUnit(a, *one, 1.0));
  EXPECT_FALSE(jobs::FailUnit(a, *one, "too late"));
  EXPECT_TRUE(jobs::CompleteUnit(b, *again, 1.0));
  EXPECT_TRUE(jobs::CompleteUnit(b, *two, 1.0));
  EXPECT_EQ(db.Scalar("SELECT string_agg(u.key || a.attempt || a.worker || a.outcome, ' ' ORDER BY "
                      "u.id, a.attempt) FROM job_unit_attempts a JOIN job_units u ON u.id = "
                      "a.unit_id"),
            "one1alost one2bdone two1bdone");
  EXPECT_FALSE(jobs::SecondsToNextExpiry(b, job));  // nothing running: a worker may stop
  // The database refuses a second completion of a unit whatever the code does.
  EXPECT_THROW(a.Query("INSERT INTO job_unit_attempts (unit_id, attempt, worker, outcome) VALUES "
                       "($1, 3, 'x', 'done')",
                       one->unit_id),
               Error);
}

TEST(JobsDb, BadJobsAreRefusedWithTheReason) {
  TestDatabase db;
  TempDir dir;
  MakeJobsScene(db, dir.path());
  const CliResult no_out = RunGeolift(db, {"jobs", "submit", "context", "--all"});
  EXPECT_EQ(no_out.exit_code, 2);
  EXPECT_THAT(no_out.err, ::testing::HasSubstr("--out"));
  const CliResult no_image =
      RunGeolift(db, {"jobs", "submit", "context", "--images", "nope", "--out", "x"});
  EXPECT_EQ(no_image.exit_code, 1);
  EXPECT_THAT(no_image.err, ::testing::HasSubstr("nope"));
  const CliResult lease = RunGeolift(db, {"worker", "--lease-s", "0.1"});
  EXPECT_EQ(lease.exit_code, 2);
  EXPECT_THAT(lease.err, ::testing::HasSubstr("--lease-s"));
  const CliResult no_job = RunGeolift(db, {"worker", "--job", "42"});
  EXPECT_EQ(no_job.exit_code, 1);
  EXPECT_THAT(no_job.err, ::testing::HasSubstr("there is no job 42"));
  EXPECT_EQ(db.Count("jobs"), 0);
}

}  // namespace
}  // namespace geolift::testing
