// Issue 17 on Slurm: `geolift slurm submit context` writes an sbatch job array whose tasks run
// `geolift worker` against the same database. The real test starts a one-node Slurm cluster
// (tests/support/start_slurm.sh: Debian's slurm-wlm with munge, slurmctld and slurmd on this
// machine), submits a context job over 2 array tasks against the test PostGIS, kills one task's
// worker in the middle of a unit, and checks that the other redid it and that the files equal a
// one-process `geolift context`; and cancels a task in the middle of a unit, which its worker hands
// back at once. They are skipped, saying why, only where slurmctld cannot start.
#include <gmock/gmock.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <optional>
#include <thread>

#include "core/process.h"
#include "tests/support/jobs_scene.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift::testing {
namespace {

TEST(SlurmDb, DryRunPrintsTheArrayScriptAndMakesNoJob) {
  TestDatabase db;
  TempDir dir;
  const CliResult r =
      RunGeolift(db, {"slurm", "submit", "context", "--all", "--out", (dir / "ctx").string(),
                      "--workers", "4", "--partition", "cpu", "--time", "1:00:00", "--dry-run"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, ::testing::HasSubstr("#SBATCH --array=0-3\n"));
  EXPECT_THAT(r.out, ::testing::HasSubstr("#SBATCH --partition=cpu\n"));
  EXPECT_THAT(r.out, ::testing::HasSubstr("#SBATCH --time=1:00:00\n"));
  EXPECT_THAT(r.out, ::testing::HasSubstr("#SBATCH --output=" + (dir / "ctx").string() +
                                          "/.geolift-slurm/job-JOB_ID-task-%a.log\n"));
  EXPECT_THAT(r.out,
              ::testing::HasSubstr("/geolift' worker --job JOB_ID --lease-s 60 --grace-s 20\n"));
  EXPECT_THAT(r.out, ::testing::Not(::testing::HasSubstr(db.url())));  // no URL, no password
  EXPECT_EQ(db.Count("jobs"), 0);
  // A script bash reads.
  const fs::path script = dir / "job.sbatch";
  std::ofstream(script) << r.out;
  EXPECT_EQ(RunProcess({"/bin/bash", "-n", script.string()}).exit_code, 0);

  const CliResult bad = RunGeolift(db, {"slurm", "submit", "context", "--all", "--out", "x",
                                        "--partition", "a\n#SBATCH --x", "--dry-run"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.err, ::testing::HasSubstr("--partition"));
  const CliResult none = RunGeolift(
      db, {"slurm", "submit", "context", "--all", "--out", "x", "--workers", "0", "--dry-run"});
  EXPECT_EQ(none.exit_code, 2);
  EXPECT_THAT(none.err, ::testing::HasSubstr("--workers"));
}

fs::path SlurmStateDir() { return BinaryDir() / "test-slurm"; }

// The slurm.conf of the running test cluster, or "" with `why` when it cannot start here.
std::string StartSlurm(std::string& why) {
  RunOptions run;
  run.timeout_s = 120;
  run.split_stderr = true;
  const RunResult r = RunProcess(
      {(SourceDir() / "tests/support/start_slurm.sh").string(), SlurmStateDir().string()}, run);
  if (r.exit_code != 0) {
    why = r.error_output + r.output;
    return "";
  }
  std::string conf = r.output;
  while (!conf.empty() && conf.back() == '\n') conf.pop_back();
  return conf.substr(conf.rfind('\n') + 1);
}

// Stops the test cluster's daemons when the test ends.
struct SlurmStopper {
  ~SlurmStopper() {
    RunProcess({(SourceDir() / "tests/support/start_slurm.sh").string(), "--stop",
                SlurmStateDir().string()});
  }
};

// Waits until Slurm no longer lists the job (both tasks ended).
bool WaitForSlurmJob(const std::string& slurm_conf, const std::string& job, int timeout_s) {
  RunOptions run;
  run.env = {"SLURM_CONF=" + slurm_conf};
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    const RunResult r = RunProcess({"/usr/bin/squeue", "-h", "-j", job, "-o", "%i"}, run);
    if (r.exit_code == 0 && r.output.find_first_not_of(" \n") == std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return false;
}

struct StoppedTask {
  pid_t pid = 0;
  int64_t unit = 0;
  std::string task;  // "_0" or "_1"
};

// The first array task's worker seen holding a running unit, stopped (SIGSTOP) while it holds it.
StoppedTask StopATaskInAUnit(const TestDatabase& db, const std::string& slurm_job) {
  sql::Connection conn = db.Connect();
  const std::string held =
      "SELECT id, split_part(split_part(worker, ' ', 1), ':', 2)::int, right(worker, 2) "
      "FROM job_units WHERE state = 'running' AND worker LIKE '% slurm " +
      slurm_job +
      "\\_%' "
      "ORDER BY id LIMIT 1";
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(180);
  while (std::chrono::steady_clock::now() < deadline) {
    const sql::Result r = conn.Exec(held);
    if (r.Rows() == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      continue;
    }
    const pid_t pid = static_cast<pid_t>(r.Int(0, 1));
    kill(pid, SIGSTOP);
    const sql::Result still = conn.Exec(held);
    if (still.Rows() == 1 && still.Int(0, 1) == pid)
      return {pid, still.Int(0, 0), std::string(still.Text(0, 2))};
    kill(pid, SIGCONT);
  }
  return {};
}

// The real tests: the test cluster running (or the test skipped, saying why), a database with the
// jobs scene and a folder; the cluster is stopped when the test ends.
class SlurmDbCluster : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    slurm_conf = StartSlurm(why);
    if (slurm_conf.empty()) GTEST_SKIP() << "slurmctld/slurmd cannot start here: " << why;
    stopper.emplace();
    MakeJobsScene(db, dir.path());
  }

  std::string slurm_conf;
  std::optional<SlurmStopper> stopper;  // before db and dir: stops the cluster after them
  TestDatabase db;
  TempDir dir;
};

TEST_F(SlurmDbCluster,
       AContextJobOverTwoArrayTasksEqualsOneProcessAndAKilledTasksUnitIsRedoneByTheOther) {
  const nlohmann::json submitted =
      Json(RunGeolift(db,
                      {"slurm", "submit", "context", "--all", "--out", (dir / "shared").string(),
                       "--workers", "2", "--lease-s", "3", "--json"},
                      {"SLURM_CONF=" + slurm_conf}));
  const std::string slurm_job = submitted["slurm_job"].get<std::string>();
  const std::string job = std::to_string(submitted["job"].get<int64_t>());
  ASSERT_FALSE(slurm_job.empty());

  const StoppedTask stopped = StopATaskInAUnit(db, slurm_job);
  ASSERT_GT(stopped.pid, 0)
      << "no task ever held a unit; task 0's log:\n"
      << RunProcess(
             {"/bin/cat", (dir / ("shared/.geolift-slurm/job-" + job + "-task-0.log")).string()})
             .output;
  kill(stopped.pid, SIGKILL);
  ASSERT_TRUE(WaitForSlurmJob(slurm_conf, slurm_job, 300));

  const std::string u = std::to_string(stopped.unit);
  const std::string other = stopped.task == "_0" ? "_1" : "_0";
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE job_id = " + job + " AND state = 'done'"),
            kJobsSceneCameras + 1);
  // The killed task's claim was lost with it; the other task completed the unit.
  EXPECT_EQ(db.Scalar("SELECT string_agg(outcome || ' ' || right(worker, 2), ', ' ORDER BY "
                      "attempt) FROM job_unit_attempts WHERE unit_id = " +
                      u),
            "lost " + stopped.task + ", done " + other);
  EXPECT_EQ(db.Count("SELECT unit_id FROM job_unit_attempts WHERE outcome = 'done' "
                     "GROUP BY unit_id HAVING count(*) > 1"),
            0);
  RunOk(db, {"context", "--all", "--out", (dir / "single").string()});
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));
  EXPECT_TRUE(fs::exists(dir / ("shared/.geolift-slurm/job-" + job + ".sbatch")));
}

// scancel (as the time limit) sends SIGTERM, then SIGKILL after KillWait (5 s on the test
// cluster): a task's worker with --grace-s 0 hands its unit back at once, so a worker elsewhere
// takes it without waiting for the lease (120 s here), and the files equal a one-process context.
TEST_F(SlurmDbCluster, ScancelMakesATasksWorkerHandItsUnitBackAtOnce) {
  AddCameras(db, "big", 2, 2400, 1800, 10);  // units of seconds: scancel comes in the middle
  const std::vector<std::string> what = {"--images",  "big_000", "big_001",
                                         "--outputs", "png",     "--contact-sheet"};
  std::vector<std::string> submit = {
      "slurm",     "submit", "context",   "--out", (dir / "shared").string(),
      "--workers", "1",      "--lease-s", "120",   "--grace-s",
      "0",         "--json"};
  submit.insert(submit.end(), what.begin(), what.end());
  const nlohmann::json submitted = Json(RunGeolift(db, submit, {"SLURM_CONF=" + slurm_conf}));
  const std::string slurm_job = submitted["slurm_job"].get<std::string>();
  const std::string job = std::to_string(submitted["job"].get<int64_t>());

  sql::Connection conn = db.Connect();
  int64_t unit = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(180);
  while (unit == 0 && std::chrono::steady_clock::now() < deadline) {
    const sql::Result r =
        conn.Exec("SELECT id FROM job_units WHERE state = 'running' AND job_id = " + job);
    if (r.Rows() == 1) unit = r.Int(0, 0);
  }
  ASSERT_GT(unit, 0) << "the task never held a unit";
  RunOptions run;
  run.env = {"SLURM_CONF=" + slurm_conf};
  ASSERT_EQ(RunProcess({"/usr/bin/scancel", slurm_job}, run).exit_code, 0);
  ASSERT_TRUE(WaitForSlurmJob(slurm_conf, slurm_job, 120));
  const std::string u = std::to_string(unit);
  EXPECT_EQ(db.Scalar("SELECT state FROM job_units WHERE id = " + u), "queued");
  EXPECT_EQ(db.Scalar("SELECT outcome || ' ' || error FROM job_unit_attempts WHERE unit_id = " + u),
            "released its worker was asked to stop before the unit was done");
  const RunResult log = RunProcess(
      {"/bin/cat", (dir / ("shared/.geolift-slurm/job-" + job + "-task-0.log")).string()});
  EXPECT_THAT(log.output, ::testing::HasSubstr("stopped by Terminated, 1 unit(s) handed back"));

  const auto start = std::chrono::steady_clock::now();
  auto other = StartWorker(db, std::stoll(job), {"--lease-s", "120"});
  EXPECT_EQ(other->Wait(300), 0) << other->Log();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(100))
      << "the handed-back unit waited for its lease";
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE state = 'done' AND job_id = " + job), 2);
  std::vector<std::string> single = {"context", "--out", (dir / "single").string()};
  single.insert(single.end(), what.begin(), what.end());
  RunOk(db, single);
  EXPECT_EQ(ContextFolderContents(dir / "shared"), ContextFolderContents(dir / "single"));
}

}  // namespace
}  // namespace geolift::testing
