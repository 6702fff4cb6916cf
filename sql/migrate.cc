#include "sql/migrate.h"

#include <spdlog/spdlog.h>

#include "core/error.h"

namespace geolift::sql {

// Defined in the generated migrations_data.cc.
extern const std::vector<Migration> kEmbeddedMigrations;

const std::vector<Migration>& Migrations() { return kEmbeddedMigrations; }

int LatestSchemaVersion() { return Migrations().empty() ? 0 : Migrations().back().version; }

int CurrentSchemaVersion(Connection& conn) {
  Result exists = conn.Exec("SELECT to_regclass('geolift.schema_version') IS NOT NULL");
  if (!exists.Bool(0, 0)) return 0;
  Result r = conn.Exec("SELECT coalesce(max(version), 0) FROM geolift.schema_version");
  return static_cast<int>(r.Int(0, 0));
}

int Migrate(Connection& conn) { return MigrateTo(conn, LatestSchemaVersion()); }

int MigrateTo(Connection& conn, int version) {
  const int latest = LatestSchemaVersion();
  if (version < 1 || version > latest)
    Fail("no schema version {} (this geolift knows 1 to {})", version, latest);
  int current = CurrentSchemaVersion(conn);
  if (current >= version && current <= latest) return 0;
  if (current > latest) {
    Fail(
        "the database schema is version {}, newer than this geolift understands ({}); "
        "upgrade geolift",
        current, latest);
  }
  Transaction tx(conn);
  // One key for all geolift processes: the second to arrive waits, then finds nothing to do.
  conn.Exec("SELECT pg_advisory_xact_lock(7411520)");
  conn.Exec("CREATE SCHEMA IF NOT EXISTS geolift");
  conn.Exec(
      "CREATE TABLE IF NOT EXISTS geolift.schema_version ("
      " version integer PRIMARY KEY, name text NOT NULL,"
      " applied_at timestamptz NOT NULL DEFAULT now())");
  current = CurrentSchemaVersion(conn);
  int applied = 0;
  for (const Migration& m : Migrations()) {
    if (m.version <= current || m.version > version) continue;
    spdlog::debug("applying schema migration {:04d}_{}", m.version, m.name);
    try {
      conn.Exec(std::string(m.sql));
    } catch (const Error& e) {
      Fail("schema migration {:04d}_{} failed: {}", m.version, m.name, e.what());
    }
    conn.Query("INSERT INTO geolift.schema_version (version, name) VALUES ($1, $2)", m.version,
               m.name);
    ++applied;
  }
  tx.Commit();
  return applied;
}

}  // namespace geolift::sql
