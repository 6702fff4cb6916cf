// Numbered schema migrations (sql/migrations/NNNN_name.sql), embedded in the binary at build time.
#pragma once

#include <string_view>
#include <vector>

#include "sql/connection.h"

namespace geolift::sql {

struct Migration {
  int version;
  std::string_view name;
  std::string_view sql;
};

// All migrations known to this build, in version order.
const std::vector<Migration>& Migrations();
int LatestSchemaVersion();

// The version recorded in geolift.schema_version, 0 for a database geolift has never touched.
int CurrentSchemaVersion(Connection& conn);

// Creates the geolift schema if needed and applies every pending migration in one transaction,
// serialised against other geolift processes by an advisory lock. Returns how many were applied.
// Refuses a database whose schema is newer than this build.
int Migrate(Connection& conn);
// The same, up to schema `version` only (tests of a migration: data of the version before it).
int MigrateTo(Connection& conn, int version);

}  // namespace geolift::sql
