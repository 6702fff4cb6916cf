// geolift worker: claims units (jobs/queue.h) and runs them until none is left, renewing each
// unit's lease from a second connection while the unit runs, and completing it in one transaction
// with what it made (UnitOutcome::commit), only while the claim still holds the unit.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "jobs/queue.h"
#include "sql/connection.h"

namespace geolift::jobs {

// What a unit's work leaves to do. `commit` runs in the transaction that marks the unit done, so
// that its rows and its files are there exactly when the unit is (throwing rolls the completion
// back and fails the unit); `cleanup` runs afterwards whatever happened (a lost lease included).
struct UnitOutcome {
  std::function<void(sql::Connection&)> commit;
  std::function<void()> cleanup;
  bool skipped = false;  // the output was already complete
  std::string note;      // what a done unit has to say ("refused: ..."), shown with its outcome
};

// Runs the units of one job. Made once per job a worker meets (the scene is loaded once).
class UnitRunner {
 public:
  virtual ~UnitRunner() = default;
  // Does the unit's work; an Error fails the unit with its message.
  virtual UnitOutcome Run(sql::Connection& conn, const Claim& claim) = 0;
};

using RunnerFactory =
    std::function<std::unique_ptr<UnitRunner>(sql::Connection& conn, const JobRecord& job)>;

struct WorkerOptions {
  std::optional<int64_t> job_id;  // only this job's units
  double lease_s = 60;
  int64_t max_units = 0;  // stop after this many units (0: until none is left)
  std::string worker;     // the name in job_units.worker; DefaultWorkerName() when empty
  // Stop requests (StopSignals counts SIGTERM and SIGINT): from the first on, the worker claims no
  // more units and gives the unit in hand grace_s to finish; then, or at a second request, it
  // hands the unit back (queued again at once, the attempt ended as released) and stops.
  const std::atomic<int>* stop_requests = nullptr;
  double grace_s = 20;  // below Slurm's KillWait (30 s by default) between SIGTERM and SIGKILL

  void Check() const;
};

struct WorkerReport {
  int64_t done = 0;
  int64_t skipped = 0;  // of done: already complete
  int64_t failed = 0;
  int64_t lost = 0;         // units whose lease this worker lost before completing them
  int64_t handed_back = 0;  // units given back unfinished when asked to stop
  bool stopped = false;     // asked to stop (before the jobs ran out of units, or not)
  // A unit handed back unfinished is still being worked on by a thread of this process (its work
  // cannot be interrupted, and what it makes is thrown away): end the process soon, without
  // unwinding (std::_Exit), as `geolift worker` does after its summary.
  bool work_left_running = false;
  double seconds = 0;
};

// While it lives, SIGTERM and SIGINT are counted (requests()) instead of ending the process: the
// stop_requests of a worker. One at a time.
class StopSignals {
 public:
  StopSignals();
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  const std::atomic<int>* requests() const;
  int last_signal() const;  // the last one counted (0: none yet)
};

// host:pid, and the Slurm job and array task when Slurm runs the worker.
std::string DefaultWorkerName();

// Claims and runs units until none is queued and none is running under a lease that could still
// expire (a unit held by a worker that dies comes back to the queue: the worker waits for it), or
// until max_units, or until asked to stop (options.stop_requests). `connect` opens a connection
// (called twice: work and heartbeats). Each unit's work runs on a thread of its own, so that a
// stop request can stop waiting for it. `on_unit` hears of every unit (outcome "done",
// "done: NOTE", "skipped", "failed: ...", "lost", "handed back").
WorkerReport RunWorker(const std::function<sql::Connection()>& connect,
                       const WorkerOptions& options, const RunnerFactory& make_runner,
                       const std::function<void(const Claim&, const std::string&)>& on_unit = {});

}  // namespace geolift::jobs
