#include "jobs/queue.h"

#include <fmt/format.h>

#include <algorithm>
#include <set>

#include "core/error.h"

namespace geolift::jobs {

bool IsJobKind(const std::string& kind) {
  return kind == "context" || kind == "index" || kind == "resection" || kind == "lift";
}

namespace {

nlohmann::json ParseJson(std::string_view text, const char* what) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    Fail("the {} in the database are not JSON: {}", what, e.what());
  }
}

// Ends the attempt that held the unit (outcome done, failed or lost).
void EndAttempt(sql::Connection& conn, int64_t unit_id, int attempt, const std::string& outcome,
                const std::optional<std::string>& error) {
  conn.Query(
      "UPDATE job_unit_attempts SET outcome = $3, error = $4, finished_at = now() "
      "WHERE unit_id = $1 AND attempt = $2 AND outcome IS NULL",
      unit_id, attempt, outcome, error);
}

// The oldest claimable unit, locked (SKIP LOCKED: units other workers are claiming are passed).
sql::Result LockNextUnit(sql::Connection& conn, const ClaimOptions& o) {
  return conn.Query(
      "SELECT u.id, u.state, u.attempts, u.lost_leases, j.max_lost_leases, coalesce(u.worker, '') "
      "FROM job_units u JOIN jobs j ON j.id = u.job_id "
      "WHERE ($1::bigint IS NULL OR u.job_id = $1) "
      "  AND (u.state = 'queued' OR (u.state = 'running' AND u.lease_expires < now())) "
      "ORDER BY u.job_id, u.id LIMIT 1 FOR UPDATE OF u SKIP LOCKED",
      o.job_id);
}

}  // namespace

int64_t SubmitJob(sql::Connection& conn, const std::string& kind, const nlohmann::json& arguments,
                  const std::vector<UnitSpec>& units) {
  if (!IsJobKind(kind))
    Fail("unknown job kind '{}': the kinds are context, index, resection, lift", kind);
  if (units.empty()) Fail("a {} job needs at least one unit", kind);
  std::set<std::string> keys;
  nlohmann::json rows = nlohmann::json::array();
  for (const UnitSpec& u : units) {
    if (!keys.insert(u.key).second) Fail("the {} job has the unit '{}' twice", kind, u.key);
    rows.push_back({{"key", u.key}, {"arguments", u.arguments}});
  }
  sql::Transaction tx(conn);
  const int64_t job_id =
      conn.Query("INSERT INTO jobs (kind, arguments) VALUES ($1, $2::jsonb) RETURNING id", kind,
                 arguments.dump())
          .Int(0, 0);
  conn.Query(
      "INSERT INTO job_units (job_id, key, arguments) "
      "SELECT $1, r.value->>'key', r.value->'arguments' "
      "FROM jsonb_array_elements($2::jsonb) WITH ORDINALITY AS r ORDER BY r.ordinality",
      job_id, rows.dump());
  tx.Commit();
  return job_id;
}

JobRecord LoadJob(sql::Connection& conn, int64_t job_id) {
  const sql::Result r =
      conn.Query("SELECT id, kind, arguments::text FROM jobs WHERE id = $1", job_id);
  if (r.Rows() == 0) Fail("there is no job {} (geolift jobs status lists them)", job_id);
  return {r.Int(0, 0), std::string(r.Text(0, 1)), ParseJson(r.Text(0, 2), "job's arguments")};
}

std::vector<nlohmann::json> LoadUnitArguments(sql::Connection& conn, int64_t job_id) {
  const sql::Result r =
      conn.Query("SELECT arguments::text FROM job_units WHERE job_id = $1 ORDER BY id", job_id);
  std::vector<nlohmann::json> out;
  out.reserve(static_cast<size_t>(r.Rows()));
  for (int i = 0; i < r.Rows(); ++i) out.push_back(ParseJson(r.Text(i, 0), "units' arguments"));
  return out;
}

void ClaimOptions::Check() const {
  // A lease shorter than a second would be renewed more often than a database round trip allows
  // on a busy server; longer than a day would keep a lost unit from the others for too long.
  if (!(lease_s >= 1 && lease_s <= 86400))
    FailUsage("--lease-s must be between 1 and 86400 seconds, not {}", lease_s);
  if (worker.empty()) FailUsage("a worker needs a name");
  if (job_id && *job_id <= 0) FailUsage("--job must be a job id (1 or more), not {}", *job_id);
}

std::optional<Claim> ClaimUnit(sql::Connection& conn, const ClaimOptions& o) {
  o.Check();
  for (;;) {
    sql::Transaction tx(conn);
    const sql::Result next = LockNextUnit(conn, o);
    if (next.Rows() == 0) {
      tx.Commit();
      return std::nullopt;
    }
    const int64_t unit_id = next.Int(0, 0);
    int64_t lost = next.Int(0, 3);
    if (next.Text(0, 1) == "running") {  // its worker stopped renewing the lease
      EndAttempt(conn, unit_id, static_cast<int>(next.Int(0, 2)), "lost", std::nullopt);
      ++lost;
      if (lost >= next.Int(0, 4)) {
        conn.Query(
            "UPDATE job_units SET state = 'failed', lease_expires = NULL, lost_leases = $2, "
            "finished_at = now(), error = $3 WHERE id = $1",
            unit_id, lost,
            fmt::format("its workers stopped renewing their lease {} times (killed, out of memory "
                        "or their node lost; the last was {})",
                        lost, next.Text(0, 5)));
        tx.Commit();
        continue;
      }
    }
    const sql::Result claimed = conn.Query(
        "UPDATE job_units SET state = 'running', attempts = attempts + 1, lost_leases = $2, "
        "worker = $3, lease_expires = now() + make_interval(secs => $4), claimed_at = now(), "
        "finished_at = NULL, error = NULL WHERE id = $1 "
        "RETURNING job_id, key, arguments::text, attempts",
        unit_id, lost, o.worker, o.lease_s);
    Claim c;
    c.unit_id = unit_id;
    c.job_id = claimed.Int(0, 0);
    c.key = claimed.Text(0, 1);
    c.arguments = ParseJson(claimed.Text(0, 2), "unit's arguments");
    c.attempt = static_cast<int>(claimed.Int(0, 3));
    c.worker = o.worker;
    conn.Query("INSERT INTO job_unit_attempts (unit_id, attempt, worker) VALUES ($1, $2, $3)",
               unit_id, c.attempt, o.worker);
    tx.Commit();
    return c;
  }
}

bool RenewLease(sql::Connection& conn, const Claim& claim, double lease_s) {
  return conn.Query(
                 "UPDATE job_units SET lease_expires = now() + make_interval(secs => $3) "
                 "WHERE id = $1 AND attempts = $2 AND state = 'running'",
                 claim.unit_id, claim.attempt, lease_s)
             .Affected() == 1;
}

bool CompleteUnit(sql::Connection& conn, const Claim& claim, double seconds) {
  const bool held = conn.Query(
                            "UPDATE job_units SET state = 'done', lease_expires = NULL, "
                            "finished_at = now(), seconds = $3 "
                            "WHERE id = $1 AND attempts = $2 AND state = 'running'",
                            claim.unit_id, claim.attempt, seconds)
                        .Affected() == 1;
  if (held) EndAttempt(conn, claim.unit_id, claim.attempt, "done", std::nullopt);
  return held;
}

bool FailUnit(sql::Connection& conn, const Claim& claim, const std::string& error) {
  sql::Transaction tx(conn);
  const bool held = conn.Query(
                            "UPDATE job_units SET state = 'failed', lease_expires = NULL, "
                            "finished_at = now(), error = $3 "
                            "WHERE id = $1 AND attempts = $2 AND state = 'running'",
                            claim.unit_id, claim.attempt, error)
                        .Affected() == 1;
  if (held) EndAttempt(conn, claim.unit_id, claim.attempt, "failed", error);
  tx.Commit();
  return held;
}

bool ReleaseUnit(sql::Connection& conn, const Claim& claim, const std::string& why) {
  sql::Transaction tx(conn);
  const bool held = conn.Query(
                            "UPDATE job_units SET state = 'queued', lease_expires = NULL "
                            "WHERE id = $1 AND attempts = $2 AND state = 'running'",
                            claim.unit_id, claim.attempt)
                        .Affected() == 1;
  if (held) EndAttempt(conn, claim.unit_id, claim.attempt, "released", why);
  tx.Commit();
  return held;
}

std::optional<double> SecondsToNextExpiry(sql::Connection& conn, std::optional<int64_t> job_id) {
  // (Not greatest(0, ...): it would turn the NULL of no running unit into 0.)
  const std::optional<double> s =
      conn.Query(
              "SELECT extract(epoch FROM min(lease_expires) - now())::float8 "
              "FROM job_units WHERE state = 'running' AND ($1::bigint IS NULL OR job_id = $1)",
              job_id)
          .OptDouble(0, 0);
  if (!s) return std::nullopt;
  return std::max(0.0, *s);
}

nlohmann::json JobStatus::ToJson() const {
  nlohmann::json failed_units = nlohmann::json::array();
  for (const FailedUnit& f : failures)
    failed_units.push_back(
        {{"key", f.key}, {"error", f.error}, {"attempts", f.attempts}, {"worker", f.worker}});
  return {{"id", job.id},
          {"kind", job.kind},
          {"arguments", job.arguments},
          {"created_at", created_at},
          {"queued", queued},
          {"running", running},
          {"done", done},
          {"failed", failed},
          {"failed_units", failed_units}};
}

std::vector<JobStatus> LoadJobStatus(sql::Connection& conn, std::optional<int64_t> job_id) {
  if (job_id) LoadJob(conn, *job_id);  // names a job that does not exist
  const sql::Result r = conn.Query(
      "SELECT j.id, j.kind, j.arguments::text, j.created_at::text, "
      "  count(*) FILTER (WHERE u.state = 'queued'), count(*) FILTER (WHERE u.state = 'running'), "
      "  count(*) FILTER (WHERE u.state = 'done'), count(*) FILTER (WHERE u.state = 'failed') "
      "FROM jobs j LEFT JOIN job_units u ON u.job_id = j.id "
      "WHERE $1::bigint IS NULL OR j.id = $1 GROUP BY j.id ORDER BY j.id",
      job_id);
  std::vector<JobStatus> out;
  for (int i = 0; i < r.Rows(); ++i) {
    JobStatus s;
    s.job = {r.Int(i, 0), std::string(r.Text(i, 1)), ParseJson(r.Text(i, 2), "job's arguments")};
    s.created_at = r.Text(i, 3);
    s.queued = r.Int(i, 4);
    s.running = r.Int(i, 5);
    s.done = r.Int(i, 6);
    s.failed = r.Int(i, 7);
    const sql::Result f = conn.Query(
        "SELECT key, error, attempts, coalesce(worker, '') FROM job_units "
        "WHERE job_id = $1 AND state = 'failed' ORDER BY id",
        s.job.id);
    for (int k = 0; k < f.Rows(); ++k)
      s.failures.push_back({std::string(f.Text(k, 0)), std::string(f.Text(k, 1)),
                            static_cast<int>(f.Int(k, 2)), std::string(f.Text(k, 3))});
    out.push_back(std::move(s));
  }
  return out;
}

int64_t RetryFailed(sql::Connection& conn, int64_t job_id) {
  LoadJob(conn, job_id);
  return conn
      .Query(
          "UPDATE job_units SET state = 'queued', error = NULL, lost_leases = 0, "
          "finished_at = NULL WHERE job_id = $1 AND state = 'failed'",
          job_id)
      .Affected();
}

}  // namespace geolift::jobs
