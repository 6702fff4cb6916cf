#include "sql/database.h"

#include <cstdlib>
#include <string_view>

#include "core/error.h"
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
  const bool embedded = !(options.url && !options.url->empty()) &&
                        !(std::getenv("GEOLIFT_DB") && *std::getenv("GEOLIFT_DB"));
  const std::string url = ResolveDatabaseUrl(options);
  Connection conn = [&] {
    try {
      return Connection::Open(url);
    } catch (const Error& e) {
      // The embedded server runs but its project database was dropped: make it again.
      if (!embedded || std::string_view(e.what()).find("database \"geolift\" does not exist") ==
                           std::string_view::npos)
        throw;
      EmbeddedCluster(options.home.empty() ? DefaultGeoliftHome() : options.home).EnsureDatabase();
      return Connection::Open(url);
    }
  }();
  Migrate(conn);
  return conn;
}

}  // namespace geolift::sql
