// Work units in the database (migration 0015): a job is one command over many units; workers on
// any number of machines claim units with FOR UPDATE SKIP LOCKED under a lease they renew. A
// worker that stops renewing (killed, its node gone) loses its unit to the next claim once the
// lease has expired; a unit completes only under the claim that holds it (its attempt number), so
// it is completed once whatever the workers do.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "sql/connection.h"

namespace geolift::jobs {

// The kinds the schema knows: context, index, resection, lift (workers run context and index).
bool IsJobKind(const std::string& kind);

struct UnitSpec {
  std::string key;  // unique in the job: an image's output folder
  nlohmann::json arguments = nlohmann::json::object();
};

// Makes a job of `kind` with `arguments` and its units, all queued, in one transaction. An Error
// for an unknown kind, no units, or a key given twice.
int64_t SubmitJob(sql::Connection& conn, const std::string& kind, const nlohmann::json& arguments,
                  const std::vector<UnitSpec>& units);

struct JobRecord {
  int64_t id = 0;
  std::string kind;
  nlohmann::json arguments;
};
// An Error naming the job when there is none.
JobRecord LoadJob(sql::Connection& conn, int64_t job_id);
// The units' arguments, in unit order.
std::vector<nlohmann::json> LoadUnitArguments(sql::Connection& conn, int64_t job_id);

struct ClaimOptions {
  std::optional<int64_t> job_id;  // only this job's units; else any job's, oldest first
  double lease_s = 60;
  std::string worker;  // who claims: host:pid

  void Check() const;
};

// A unit held by this worker: its `attempt` is the token every later call checks.
struct Claim {
  int64_t unit_id = 0;
  int64_t job_id = 0;
  std::string key;
  nlohmann::json arguments;
  int attempt = 0;
  std::string worker;
};

// Claims the next queued unit, or a running one whose lease has expired (its old attempt is then
// recorded as lost; a unit that has lost max_lost_leases leases is failed instead). nullopt when
// there is nothing to claim now.
std::optional<Claim> ClaimUnit(sql::Connection& conn, const ClaimOptions& options);

// Extends the lease by lease_s from now; false when the claim no longer holds the unit.
bool RenewLease(sql::Connection& conn, const Claim& claim, double lease_s);

// Marks the unit done, in the caller's transaction (so that what the unit made is committed with
// it); false, changing nothing, when the claim no longer holds the unit.
bool CompleteUnit(sql::Connection& conn, const Claim& claim, double seconds);

// Marks the unit failed with `error`; false when the claim no longer holds the unit.
bool FailUnit(sql::Connection& conn, const Claim& claim, const std::string& error);

// Gives the unit back unfinished (its worker was asked to stop): queued again at once, not after
// its lease, the attempt ended as released with `why` as its error (migration 0016; a release is
// not counted among the unit's lost leases). False, changing nothing, when the claim no longer
// holds the unit.
bool ReleaseUnit(sql::Connection& conn, const Claim& claim, const std::string& why);

// Seconds until the earliest lease of a running unit (of the job, or of any job) expires, at
// least 0; nullopt when no unit is running, so nothing can come back to the queue.
std::optional<double> SecondsToNextExpiry(sql::Connection& conn, std::optional<int64_t> job_id);

struct FailedUnit {
  std::string key;
  std::string error;
  int attempts = 0;
  std::string worker;
};

struct JobStatus {
  JobRecord job;
  std::string created_at;
  int64_t queued = 0, running = 0, done = 0, failed = 0;
  std::vector<FailedUnit> failures;  // in unit order

  nlohmann::json ToJson() const;
};

// Every job (oldest first) or the one given (an Error when there is none).
std::vector<JobStatus> LoadJobStatus(sql::Connection& conn, std::optional<int64_t> job_id);

// Requeues the job's failed units (their lost leases forgotten); returns how many.
int64_t RetryFailed(sql::Connection& conn, int64_t job_id);

}  // namespace geolift::jobs
