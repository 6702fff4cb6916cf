// geolift's own PostgreSQL + PostGIS cluster under $GEOLIFT_HOME: created on first use (aside, and
// moved into place once configured), started on demand, reachable only through a unix socket in
// GEOLIFT_HOME/run (mode 0700, peer authentication for the OS user who made it) unless TCP is
// asked for, and run as an unprivileged OS user when geolift runs as root. Where it listens follows
// the home it is started from: a copied GEOLIFT_HOME gets a server of its own.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "core/process.h"

namespace geolift::sql {

class Connection;

// $GEOLIFT_HOME, else ~/.geolift.
std::filesystem::path DefaultGeoliftHome();

struct ClusterStartOptions {
  // Also listen on TCP at localhost:port (password authentication).
  bool tcp = false;
  int port = 5432;
  int timeout_s = 90;

  void Check() const;
};

struct ClusterStatus {
  bool initialised = false;
  bool running = false;
  std::optional<long> pid;
  std::string server_user;
  std::string version;  // PG_VERSION of the data directory
  int port = 5432;
  bool tcp = false;
};

class EmbeddedCluster {
 public:
  explicit EmbeddedCluster(std::filesystem::path home);

  // Creates the cluster if there is none, starts it if it is not running, creates the `geolift`
  // database, and returns its connection URL. Safe to call from several processes at once.
  std::string EnsureRunning(const ClusterStartOptions& options = {});
  // Stops the server if it runs (fast shutdown: open transactions roll back). Returns whether it
  // ran.
  bool Stop();
  ClusterStatus Status() const;
  // Creates the project database on the running server if it is not there (after a DROP
  // DATABASE, say), from the template database.
  void EnsureDatabase();
  // Fails unless the server behind `conn` runs from this home's data directory (a server of
  // another home must never answer for this one).
  void CheckServes(Connection& conn) const;

  // A libpq URL (psql and QGIS accept it) for the unix socket; with `tcp`, for localhost:port with
  // the password.
  std::string Url(bool tcp = false) const;

  const std::filesystem::path& home() const { return home_; }
  std::filesystem::path data_dir() const { return home_ / "pgdata"; }
  std::filesystem::path socket_dir() const { return home_ / "run"; }
  // The server's socket, there while it runs (or after it crashed).
  std::filesystem::path socket_file() const;
  std::filesystem::path log_file() const { return home_ / "log" / "postgres.log"; }

 private:
  bool Ping() const;
  // pgdata/ holds a cluster whose creation finished (initdb and geolift's settings).
  bool IsComplete() const;
  // The postmaster's pid, when a server runs from this data directory.
  std::optional<long> OwnServerPid() const;
  void Initialise();
  void DiscardIncomplete();
  void RemoveStaleStaging() const;
  void RunInitdb(const OsUser& user, const std::filesystem::path& target,
                 const std::string& password) const;
  std::string ServerOptions(const std::filesystem::path& bin) const;
  void ClearStaleServerFiles(const OsUser& user, const RunOptions& run);
  void Start(const ClusterStartOptions& options);
  Connection OpenAdmin() const;
  void CreateDatabase();
  int ConfiguredPort() const;

  std::filesystem::path home_;
};

// The directory holding initdb, pg_ctl and postgres: $GEOLIFT_PG_BINDIR, else the newest
// /usr/lib/postgresql/N/bin whose PostGIS extension is installed.
std::filesystem::path PostgresBinDir();

}  // namespace geolift::sql
