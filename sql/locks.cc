#include "sql/locks.h"

#include <spdlog/spdlog.h>

namespace geolift::sql {
namespace {

// geolift's pair of advisory keys (the migrations use a one-bigint key, which PostgreSQL keeps
// apart from two-integer keys).
constexpr int kLockSpace = 7411520;
constexpr int kCreationKey = 1;

}  // namespace

void LockProjectCreation(Connection& conn) {
  Result got =
      conn.Query("SELECT pg_try_advisory_xact_lock($1::int, $2::int)", kLockSpace, kCreationKey);
  if (got.Bool(0, 0)) return;
  spdlog::info("another geolift command is adding to this project; waiting for it to finish");
  conn.Query("SELECT pg_advisory_xact_lock($1::int, $2::int)", kLockSpace, kCreationKey);
}

}  // namespace geolift::sql
