#include "sql/database.h"

#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string_view>

#include "core/error.h"
#include "sql/embedded.h"
#include "sql/migrate.h"

namespace geolift::sql {

namespace {

// The embedded cluster's home, unless --db or $GEOLIFT_DB names another database.
std::optional<std::filesystem::path> EmbeddedHome(const DatabaseOptions& options) {
  if (options.url && !options.url->empty()) return std::nullopt;
  if (const char* env = std::getenv("GEOLIFT_DB"); env && *env) return std::nullopt;
  return options.home.empty() ? DefaultGeoliftHome() : options.home;
}

// --db naming a server's maintenance or template database would put the geolift schema there.
void RefuseMaintenanceDatabase(Connection& conn) {
  Result r = conn.Exec("SELECT current_database()");
  const std::string name(r.Text(0, 0));
  if (name == "postgres" || name == "template0" || name == "template1") {
    Fail(
        "--db/GEOLIFT_DB names the database '{}', which PostgreSQL keeps for administration and as "
        "a template; geolift will not install its schema there: create a database for the project "
        "(createdb geolift) and name it in the URL (dbname=geolift)",
        name);
  }
}

}  // namespace

std::string ResolveDatabaseUrl(const DatabaseOptions& options) {
  if (const auto home = EmbeddedHome(options)) return EmbeddedCluster(*home).EnsureRunning();
  if (options.url && !options.url->empty()) return *options.url;
  return std::getenv("GEOLIFT_DB");
}

Connection OpenDatabase(const DatabaseOptions& options) {
  const std::optional<std::filesystem::path> home = EmbeddedHome(options);
  if (home) {
    // The usual case, a running embedded server with its project database: connect straight
    // away (making sure of the server first costs a connection of its own, 0.02 s of every
    // command). Anything else takes the way below, which says what is wrong or mends it.
    const EmbeddedCluster cluster(*home);
    std::error_code ec;
    if (std::filesystem::exists(cluster.socket_file(), ec)) {
      std::optional<Connection> direct;
      try {
        direct.emplace(Connection::Open(cluster.Url()));
      } catch (const Error&) {
      }
      if (direct) {
        cluster.CheckServes(*direct);
        Migrate(*direct);
        return std::move(*direct);
      }
    }
  }
  const std::string url = ResolveDatabaseUrl(options);
  Connection conn = [&] {
    try {
      return Connection::Open(url);
    } catch (const Error& e) {
      // The embedded server runs but its project database was dropped: make it again.
      if (!home || std::string_view(e.what()).find("database \"geolift\" does not exist") ==
                       std::string_view::npos)
        throw;
      EmbeddedCluster(*home).EnsureDatabase();
      return Connection::Open(url);
    }
  }();
  if (home) {
    EmbeddedCluster(*home).CheckServes(conn);
  } else {
    RefuseMaintenanceDatabase(conn);
  }
  Migrate(conn);
  return conn;
}

}  // namespace geolift::sql
