#include "jobs/worker.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <future>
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
  if (!(grace_s >= 0 && grace_s <= 86400))
    FailUsage("--grace-s must be between 0 and 86400 seconds, not {}", grace_s);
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

// Whether the worker was asked to stop and the unit in hand has had its grace (`asked`: when the
// first request was seen). A second request ends the grace at once.
bool GraceOver(const WorkerOptions& o,
               std::optional<std::chrono::steady_clock::time_point>& asked) {
  const int requests = o.stop_requests ? o.stop_requests->load() : 0;
  if (requests == 0) return false;
  const auto now = std::chrono::steady_clock::now();
  if (!asked) asked = now;
  return requests >= 2 || now - *asked >= std::chrono::duration<double>(o.grace_s);
}

// Waits for the unit's work; false when the worker was asked to stop and the grace ran out first
// (the stop is checked after each wait, so that with no grace a unit is handed back even when its
// work happens to end at the same moment).
bool WaitForWork(std::future<UnitOutcome>& work, const WorkerOptions& o) {
  std::optional<std::chrono::steady_clock::time_point> asked;
  for (;;) {
    const bool ready = work.wait_for(std::chrono::milliseconds(20)) == std::future_status::ready;
    if (GraceOver(o, asked)) return false;
    if (ready) return true;
  }
}

struct UnitEnd {
  std::string outcome;
  bool work_left_running = false;
};

std::string HandBack(sql::Connection& conn, const Claim& claim) {
  try {
    return ReleaseUnit(conn, claim, "its worker was asked to stop before the unit was done")
               ? "handed back"
               : "lost";
  } catch (const Error& e) {  // the lease runs out instead
    spdlog::warn("worker: could not hand back unit {}: {}", claim.key, e.what());
    return "lost";
  }
}

// Runs one claimed unit to its end: done (with what it made), failed, lost, or handed back
// unfinished (asked to stop). The work runs on a thread of its own, holding the runner and the
// work's connection, so that a unit handed back can leave it running (detached) to the process's
// end.
UnitEnd RunUnit(const std::shared_ptr<sql::Connection>& conn, sql::Connection& heartbeat,
                const Claim& claim, const WorkerOptions& o,
                const std::shared_ptr<UnitRunner>& runner) {
  const auto start = std::chrono::steady_clock::now();
  auto keeper = std::make_unique<LeaseKeeper>(heartbeat, claim, o.lease_s);
  std::packaged_task<UnitOutcome()> task(
      [conn, runner, claim] { return runner->Run(*conn, claim); });
  std::future<UnitOutcome> work = task.get_future();
  std::thread thread(std::move(task));
  if (!WaitForWork(work, o)) {
    thread.detach();
    keeper.reset();  // the heartbeat connection is free for the hand-back
    return {HandBack(heartbeat, claim), true};
  }
  thread.join();
  UnitOutcome outcome;
  bool lost = false;
  std::optional<std::string> error;
  try {
    outcome = work.get();
    lost = keeper->lost();
    if (!lost) {
      sql::Transaction tx(*conn);
      lost = !CompleteUnit(*conn, claim, SecondsSince(start));
      if (!lost) {
        if (outcome.commit) outcome.commit(*conn);
        tx.Commit();
      }
    }
  } catch (const Error& e) {
    error = e.what();
  } catch (const std::bad_alloc&) {
    error = "not enough memory";
  }
  keeper.reset();
  if (outcome.cleanup) outcome.cleanup();
  if (error) return {FailUnit(*conn, claim, *error) ? "failed: " + *error : "lost"};
  if (lost) return {"lost"};
  if (outcome.skipped) return {"skipped"};
  return {outcome.note.empty() ? "done" : "done: " + outcome.note};
}

bool StopAsked(const WorkerOptions& o) { return o.stop_requests && o.stop_requests->load() > 0; }

// Sleeps `seconds`, waking early when the worker is asked to stop.
void Nap(double seconds, const WorkerOptions& o) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!StopAsked(o) && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
}

std::atomic<int> g_stop_requests{0};
std::atomic<int> g_last_signal{0};
std::atomic<bool> g_stop_signals_live{false};

void CountStopSignal(int signal) {
  g_last_signal.store(signal);
  g_stop_requests.fetch_add(1);
}

struct sigaction g_previous_term, g_previous_int;

}  // namespace

StopSignals::StopSignals() {
  if (g_stop_signals_live.exchange(true)) Fail("internal: StopSignals made twice");
  g_stop_requests.store(0);
  g_last_signal.store(0);
  struct sigaction count = {};
  count.sa_handler = CountStopSignal;
  sigemptyset(&count.sa_mask);
  count.sa_flags = SA_RESTART;  // the database's reads and writes go on
  sigaction(SIGTERM, &count, &g_previous_term);
  sigaction(SIGINT, &count, &g_previous_int);
}

StopSignals::~StopSignals() {
  sigaction(SIGTERM, &g_previous_term, nullptr);
  sigaction(SIGINT, &g_previous_int, nullptr);
  g_stop_signals_live.store(false);
}

const std::atomic<int>* StopSignals::requests() const { return &g_stop_requests; }
int StopSignals::last_signal() const { return g_last_signal.load(); }

WorkerReport RunWorker(const std::function<sql::Connection()>& connect,
                       const WorkerOptions& options, const RunnerFactory& make_runner,
                       const std::function<void(const Claim&, const std::string&)>& on_unit) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  ClaimOptions claim_options;
  claim_options.job_id = options.job_id;
  claim_options.lease_s = options.lease_s;
  claim_options.worker = options.worker.empty() ? DefaultWorkerName() : options.worker;
  // Shared with the thread of a unit's work, which may outlive this call (work_left_running).
  const auto conn = std::make_shared<sql::Connection>(connect());
  sql::Connection heartbeat = connect();
  if (options.job_id) LoadJob(*conn, *options.job_id);  // an Error naming a job that is not there
  std::map<int64_t, std::shared_ptr<UnitRunner>> runners;  // by job: each loads its scene once
  WorkerReport report;
  while ((options.max_units == 0 ||
          report.done + report.failed + report.lost + report.handed_back < options.max_units) &&
         !report.work_left_running && !StopAsked(options)) {
    const std::optional<Claim> claim = ClaimUnit(*conn, claim_options);
    if (!claim) {
      // Units still running may come back when their lease expires (their worker died): wait for
      // the earliest expiry (at most a few seconds at a time, to see new work too).
      const std::optional<double> wait_s = SecondsToNextExpiry(*conn, options.job_id);
      if (!wait_s) break;
      Nap(std::clamp(*wait_s, 0.05, 2.0), options);
      continue;
    }
    auto& runner = runners[claim->job_id];
    UnitEnd end;
    try {
      if (!runner) runner = make_runner(*conn, LoadJob(*conn, claim->job_id));
      end = RunUnit(conn, heartbeat, *claim, options, runner);
    } catch (const Error& e) {  // the job's runner could not be made: the unit fails with why
      end.outcome = fmt::format("failed: {}", e.what());
      if (!FailUnit(*conn, *claim, e.what())) end.outcome = "lost";
    }
    const std::string& outcome = end.outcome;
    report.work_left_running = end.work_left_running;
    if (outcome.rfind("done", 0) == 0 || outcome == "skipped") {
      ++report.done;
      if (outcome == "skipped") ++report.skipped;
    } else if (outcome == "lost") {
      ++report.lost;
    } else if (outcome == "handed back") {
      ++report.handed_back;
    } else {
      ++report.failed;
    }
    if (on_unit) on_unit(*claim, outcome);
  }
  report.stopped = StopAsked(options);
  report.seconds = SecondsSince(start);
  return report;
}

}  // namespace geolift::jobs
