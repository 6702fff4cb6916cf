#include "jobs/worker.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <map>
#include <mutex>
#include <new>
#include <thread>

#include "core/error.h"
#include "core/log.h"

namespace geolift::jobs {

void WorkerOptions::Check() const {
  ClaimOptions claim;
  claim.job_id = job_id;
  claim.lease_s = lease_s;
  claim.worker = worker.empty() ? "worker" : worker;
  claim.Check();
  if (max_units < 0) FailUsage("--max-units must be 0 (no limit) or more, not {}", max_units);
}

std::string DefaultWorkerName() {
  char host[256] = {};
  if (gethostname(host, sizeof(host) - 1) != 0) std::snprintf(host, sizeof(host), "unknown");
  std::string name = fmt::format("{}:{}", host, getpid());
  const char* slurm_job = std::getenv("SLURM_ARRAY_JOB_ID");
  const char* slurm_task = std::getenv("SLURM_ARRAY_TASK_ID");
  if (slurm_job && slurm_task) name += fmt::format(" slurm {}_{}", slurm_job, slurm_task);
  return name;
}

namespace {

// Renews a claim's lease every third of the lease from its own connection (the work's connection
// is busy with the unit), until destroyed. A renewal that fails for the database's sake is tried
// again at the next beat; one that finds the unit taken over marks the claim lost.
class LeaseKeeper {
 public:
  LeaseKeeper(sql::Connection& conn, const Claim& claim, double lease_s)
      : conn_(conn), claim_(claim), lease_s_(lease_s), thread_([this] { Beat(); }) {}
  ~LeaseKeeper() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }
  LeaseKeeper(const LeaseKeeper&) = delete;
  LeaseKeeper& operator=(const LeaseKeeper&) = delete;
  bool lost() const { return lost_; }

 private:
  void Beat() {
    const auto interval = std::chrono::duration<double>(lease_s_ / 3);
    std::unique_lock<std::mutex> lock(mutex_);
    while (!wake_.wait_for(lock, interval, [this] { return stop_; })) {
      try {
        if (!RenewLease(conn_, claim_, lease_s_)) {
          lost_ = true;
          return;
        }
      } catch (const Error& e) {
        spdlog::warn("worker: could not renew the lease of unit {}: {}", claim_.key, e.what());
      }
    }
  }

  sql::Connection& conn_;
  const Claim claim_;
  const double lease_s_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
  std::atomic<bool> lost_{false};
  std::thread thread_;  // last: started when the rest is ready
};

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Runs one claimed unit to its end: done (with what it made), failed, or lost. Returns the
// outcome's name.
std::string RunUnit(sql::Connection& conn, sql::Connection& heartbeat, const Claim& claim,
                    double lease_s, UnitRunner& runner) {
  const auto start = std::chrono::steady_clock::now();
  UnitOutcome outcome;
  bool lost = false;
  std::optional<std::string> error;
  {
    LeaseKeeper keeper(heartbeat, claim, lease_s);
    try {
      outcome = runner.Run(conn, claim);
      lost = keeper.lost();
      if (!lost) {
        sql::Transaction tx(conn);
        lost = !CompleteUnit(conn, claim, SecondsSince(start));
        if (!lost) {
          if (outcome.commit) outcome.commit(conn);
          tx.Commit();
        }
      }
    } catch (const Error& e) {
      error = e.what();
    } catch (const std::bad_alloc&) {
      error = "not enough memory";
    }
  }
  if (outcome.cleanup) outcome.cleanup();
  if (error) return FailUnit(conn, claim, *error) ? "failed: " + *error : "lost";
  if (lost) return "lost";
  return outcome.skipped ? "skipped" : "done";
}

}  // namespace

WorkerReport RunWorker(const std::function<sql::Connection()>& connect,
                       const WorkerOptions& options, const RunnerFactory& make_runner,
                       const std::function<void(const Claim&, const std::string&)>& on_unit) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  ClaimOptions claim_options;
  claim_options.job_id = options.job_id;
  claim_options.lease_s = options.lease_s;
  claim_options.worker = options.worker.empty() ? DefaultWorkerName() : options.worker;
  sql::Connection conn = connect();
  sql::Connection heartbeat = connect();
  if (options.job_id) LoadJob(conn, *options.job_id);  // an Error naming a job that is not there
  std::map<int64_t, std::unique_ptr<UnitRunner>> runners;  // by job: each loads its scene once
  WorkerReport report;
  while (options.max_units == 0 || report.done + report.failed + report.lost < options.max_units) {
    const std::optional<Claim> claim = ClaimUnit(conn, claim_options);
    if (!claim) {
      // Units still running may come back when their lease expires (their worker died): wait for
      // the earliest expiry (at most a few seconds at a time, to see new work too).
      const std::optional<double> wait_s = SecondsToNextExpiry(conn, options.job_id);
      if (!wait_s) break;
      std::this_thread::sleep_for(std::chrono::duration<double>(std::clamp(*wait_s, 0.05, 2.0)));
      continue;
    }
    auto& runner = runners[claim->job_id];
    std::string outcome;
    try {
      if (!runner) runner = make_runner(conn, LoadJob(conn, claim->job_id));
      outcome = RunUnit(conn, heartbeat, *claim, options.lease_s, *runner);
    } catch (const Error& e) {  // the job's runner could not be made: the unit fails with why
      outcome = fmt::format("failed: {}", e.what());
      if (!FailUnit(conn, *claim, e.what())) outcome = "lost";
    }
    if (outcome == "done" || outcome == "skipped") {
      ++report.done;
      if (outcome == "skipped") ++report.skipped;
    } else if (outcome == "lost") {
      ++report.lost;
    } else {
      ++report.failed;
    }
    if (on_unit) on_unit(*claim, outcome);
  }
  report.seconds = SecondsSince(start);
  return report;
}

}  // namespace geolift::jobs
