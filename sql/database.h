// Which database a command talks to: --db URL, else $GEOLIFT_DB, else the embedded cluster.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "sql/connection.h"

namespace geolift::sql {

struct DatabaseOptions {
  std::optional<std::string> url;  // --db; falls back to $GEOLIFT_DB
  std::filesystem::path home;      // empty: DefaultGeoliftHome()
};

// The URL the options resolve to (starting the embedded cluster when it is the one meant).
std::string ResolveDatabaseUrl(const DatabaseOptions& options);

// Connects and brings the schema up to date.
Connection OpenDatabase(const DatabaseOptions& options);

}  // namespace geolift::sql
