#include "sql/database.h"

#include <cstdlib>

#include "sql/embedded.h"
#include "sql/migrate.h"

namespace geolift::sql {

std::string ResolveDatabaseUrl(const DatabaseOptions& options) {
  if (options.url && !options.url->empty()) return *options.url;
  if (const char* env = std::getenv("GEOLIFT_DB"); env && *env) return env;
  EmbeddedCluster cluster(options.home.empty() ? DefaultGeoliftHome() : options.home);
  return cluster.EnsureRunning();
}

Connection OpenDatabase(const DatabaseOptions& options) {
  Connection conn = Connection::Open(ResolveDatabaseUrl(options));
  Migrate(conn);
  return conn;
}

}  // namespace geolift::sql
