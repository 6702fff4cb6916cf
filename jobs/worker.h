// geolift worker: claims units (jobs/queue.h) and runs them until none is left, renewing each
// unit's lease from a second connection while the unit runs, and completing it in one transaction
// with what it made (UnitOutcome::commit), only while the claim still holds the unit.
#pragma once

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

  void Check() const;
};

struct WorkerReport {
  int64_t done = 0;
  int64_t skipped = 0;  // of done: already complete
  int64_t failed = 0;
  int64_t lost = 0;  // units whose lease this worker lost before completing them
  double seconds = 0;
};

// host:pid, and the Slurm job and array task when Slurm runs the worker.
std::string DefaultWorkerName();

// Claims and runs units until none is queued and none is running under a lease that could still
// expire (a unit held by a worker that dies comes back to the queue: the worker waits for it), or
// until max_units. `connect` opens a connection (called twice: work and heartbeats). `on_unit`
// hears of every unit (outcome "done", "skipped", "failed: ...", "lost").
WorkerReport RunWorker(const std::function<sql::Connection()>& connect,
                       const WorkerOptions& options, const RunnerFactory& make_runner,
                       const std::function<void(const Claim&, const std::string&)>& on_unit = {});

}  // namespace geolift::jobs
