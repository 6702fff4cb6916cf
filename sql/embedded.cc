#include "sql/embedded.h"

#include <fcntl.h>
#include <libpq-fe.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/heap.h"
#include "core/process.h"
#include "sql/connection.h"
#include "sql/migrate.h"

namespace fs = std::filesystem;

namespace geolift::sql {
namespace {

constexpr const char* kDatabase = "geolift";
constexpr const char* kTemplateDatabase = "geolift_template";
constexpr const char* kRole = "geolift";
constexpr size_t kMaxSocketDirLength = 90;  // sun_path is 108 bytes, "/.s.PGSQL.NNNNN" takes 15

std::string PercentEncode(std::string_view text) {
  std::string out;
  for (unsigned char c : text) {
    if (std::isalnum(c) || c == '/' || c == '-' || c == '_' || c == '.' || c == '~') {
      out.push_back(static_cast<char>(c));
    } else {
      out += fmt::format("%{:02X}", c);
    }
  }
  return out;
}

std::string ReadFirstLine(const fs::path& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

// The OS user the server runs as: ourselves, or (as root, since PostgreSQL refuses to run as root)
// $GEOLIFT_SERVER_USER, else `postgres`, else `nobody`.
OsUser ServerUser() {
  if (geteuid() != 0) return CurrentOsUser();
  if (const char* name = std::getenv("GEOLIFT_SERVER_USER"); name && *name) {
    if (auto user = FindOsUser(name)) return *user;
    Fail("GEOLIFT_SERVER_USER={}: no such OS user", name);
  }
  for (const char* name : {"postgres", "nobody"}) {
    if (auto user = FindOsUser(name)) return *user;
  }
  Fail(
      "running as root and found no unprivileged OS user (postgres, nobody) to run the database "
      "server as; set GEOLIFT_SERVER_USER");
}

// The server user must be able to reach GEOLIFT_HOME. Grant exactly that (search permission, by ACL
// when setfacl exists) on each directory on the way that denies it.
void EnsureTraversable(const OsUser& user, const fs::path& home) {
  if (user.uid == geteuid()) return;
  fs::path partial;
  for (const auto& part : home) {
    partial /= part;
    if (UserCanTraverse(user, partial)) continue;
    const char* setfacl = "/usr/bin/setfacl";
    bool granted = false;
    if (access(setfacl, X_OK) == 0) {
      RunResult r = RunProcess({setfacl, "-m", "u:" + user.name + ":x", partial.string()});
      granted = r.exit_code == 0;
    }
    if (!granted) {
      struct stat st {};
      if (stat(partial.c_str(), &st) == 0 && chmod(partial.c_str(), st.st_mode | S_IXOTH) == 0) {
        spdlog::warn(
            "{}: added search permission for others so that the database server (user {}) "
            "can reach {}",
            partial.string(), user.name, home.string());
        granted = true;
      }
    }
    if (!granted || !UserCanTraverse(user, partial)) {
      Fail(
          "the database server runs as OS user '{}', which cannot reach {} (no search permission "
          "on "
          "{}); set GEOLIFT_HOME to a directory it can reach",
          user.name, home.string(), partial.string());
    }
    spdlog::debug("granted user {} search permission on {}", user.name, partial.string());
  }
}

void MakeOwnedDir(const fs::path& dir, const OsUser& owner) {
  fs::create_directories(dir);
  fs::permissions(dir, fs::perms::owner_all, fs::perm_options::replace);
  if (geteuid() == 0 && chown(dir.c_str(), owner.uid, owner.gid) != 0) {
    Fail("{}: cannot hand it to the database server user {}", dir.string(), owner.name);
  }
}

std::string RandomPassword() {
  std::random_device rd;
  std::string out;
  static constexpr char kChars[] = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
  for (int i = 0; i < 32; ++i) out.push_back(kChars[rd() % (sizeof(kChars) - 1)]);
  return out;
}

// How to run a PostgreSQL program: as the server user (when that is not us), from /.
RunOptions AsServerUser(const OsUser& user, int timeout_s) {
  RunOptions run;
  run.as_user = (user.uid == geteuid()) ? std::nullopt : std::optional<OsUser>(user);
  run.work_dir = "/";
  run.timeout_s = timeout_s;
  return run;
}

std::string SqlQuote(std::string_view value) {
  std::string out = "'";
  for (char c : value) {
    if (c == '\'') out.push_back('\'');
    out.push_back(c);
  }
  return out + "'";
}

std::string LogTail(const fs::path& log, size_t max_lines = 15) {
  std::ifstream in(log);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    lines.push_back(line);
    if (lines.size() > max_lines) lines.erase(lines.begin());
  }
  std::string out;
  for (const auto& l : lines) out += "\n  " + l;
  return out;
}

// An exclusive lock on GEOLIFT_HOME/lock for the life of the object.
class HomeLock {
 public:
  explicit HomeLock(const fs::path& home) {
    const fs::path path = home / "lock";
    fd_ = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
    if (fd_ < 0) Fail("{}: cannot open lock file", path.string());
    while (flock(fd_, LOCK_EX) != 0) {
      if (errno != EINTR) Fail("{}: cannot lock", path.string());
    }
  }
  ~HomeLock() {
    if (fd_ >= 0) close(fd_);
  }
  HomeLock(const HomeLock&) = delete;
  HomeLock& operator=(const HomeLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace

fs::path DefaultGeoliftHome() {
  if (const char* env = std::getenv("GEOLIFT_HOME"); env && *env) return fs::absolute(env);
  const char* home = std::getenv("HOME");
  fs::path base = (home && *home) ? fs::path(home) : CurrentOsUser().home;
  if (base.empty()) Fail("cannot tell where the home directory is; set GEOLIFT_HOME");
  return base / ".geolift";
}

constexpr const char* kPostgisLibrary = "postgis-3";

fs::path PostgresBinDir() {
  if (const char* env = std::getenv("GEOLIFT_PG_BINDIR"); env && *env) {
    if (!fs::exists(fs::path(env) / "postgres"))
      Fail("GEOLIFT_PG_BINDIR={}: no postgres there", env);
    return env;
  }
  fs::path fallback;
  for (int version = 20; version >= 12; --version) {
    const fs::path bin = fmt::format("/usr/lib/postgresql/{}/bin", version);
    if (!fs::exists(bin / "postgres")) continue;
    const fs::path control =
        fmt::format("/usr/share/postgresql/{}/extension/postgis.control", version);
    if (fs::exists(control)) return bin;
    if (fallback.empty()) fallback = bin;
  }
  if (!fallback.empty()) {
    Fail(
        "PostgreSQL is installed ({}) but PostGIS is not; install postgresql-15-postgis-3 "
        "(scripts/install-deps.sh)",
        fallback.string());
  }
  Fail(
      "PostgreSQL is not installed (no /usr/lib/postgresql/N/bin/postgres); install postgresql-15 "
      "and postgresql-15-postgis-3 (scripts/install-deps.sh), or give --db URL");
}

void ClusterStartOptions::Check() const {
  if (port < 1024 || port > 65535) FailUsage("--port {}: must be between 1024 and 65535", port);
  if (timeout_s <= 0) FailUsage("the start timeout must be positive");
}

EmbeddedCluster::EmbeddedCluster(fs::path home) : home_(fs::absolute(std::move(home))) {
  if (socket_dir().string().size() > kMaxSocketDirLength) {
    Fail(
        "GEOLIFT_HOME {} is too long for a unix socket path ({} characters at most); choose a "
        "shorter one",
        home_.string(), kMaxSocketDirLength - 4);
  }
}

int EmbeddedCluster::ConfiguredPort() const {
  const std::string line = ReadFirstLine(home_ / "port");
  const int port = line.empty() ? 5432 : std::atoi(line.c_str());
  return port > 0 ? port : 5432;
}

std::string EmbeddedCluster::Url(bool tcp) const {
  const int port = ConfiguredPort();
  if (tcp) {
    const std::string password = ReadFirstLine(home_ / "password");
    return fmt::format("postgresql://{}:{}@localhost:{}/{}", kRole, password, port, kDatabase);
  }
  return fmt::format("postgresql://{}@/{}?host={}&port={}", kRole, kDatabase,
                     PercentEncode(socket_dir().string()), port);
}

fs::path EmbeddedCluster::socket_file() const {
  return socket_dir() / fmt::format(".s.PGSQL.{}", ConfiguredPort());
}

bool EmbeddedCluster::Ping() const {
  const std::string conninfo =
      fmt::format("postgresql://{}@/postgres?host={}&port={}&connect_timeout=5", kRole,
                  PercentEncode(socket_dir().string()), ConfiguredPort());
  return PQping(conninfo.c_str()) == PQPING_OK;
}

ClusterStatus EmbeddedCluster::Status() const {
  ClusterStatus status;
  status.port = ConfiguredPort();
  status.initialised = fs::exists(data_dir() / "PG_VERSION");
  if (!status.initialised) return status;
  status.version = ReadFirstLine(data_dir() / "PG_VERSION");
  struct stat st {};
  if (stat(data_dir().c_str(), &st) == 0) {
    status.server_user = std::to_string(st.st_uid);
    for (const char* name : {"postgres", "nobody"}) {
      if (auto u = FindOsUser(name); u && u->uid == st.st_uid) status.server_user = u->name;
    }
    if (st.st_uid == geteuid()) status.server_user = CurrentOsUser().name;
  }
  status.running = Ping();
  if (status.running) {
    const std::string pid = ReadFirstLine(data_dir() / "postmaster.pid");
    if (!pid.empty()) status.pid = std::atol(pid.c_str());
    status.tcp = fs::exists(home_ / "tcp");
  }
  return status;
}

void EmbeddedCluster::Initialise() {
  const OsUser user = ServerUser();
  fs::create_directories(home_);
  EnsureTraversable(user, home_);
  MakeOwnedDir(data_dir(), user);
  MakeOwnedDir(socket_dir(), user);
  MakeOwnedDir(log_file().parent_path(), user);

  const std::string password = RandomPassword();
  {
    const fs::path path = home_ / "password";
    std::ofstream out(path, std::ios::trunc);
    out << password << "\n";
    fs::permissions(path, fs::perms::owner_read | fs::perms::owner_write,
                    fs::perm_options::replace);
  }
  const fs::path pwfile = socket_dir() / "initdb.pw";
  {
    std::ofstream out(pwfile, std::ios::trunc);
    out << password << "\n";
  }
  fs::permissions(pwfile, fs::perms::owner_read | fs::perms::owner_write,
                  fs::perm_options::replace);
  if (geteuid() == 0 && chown(pwfile.c_str(), user.uid, user.gid) != 0) {
    Fail("{}: cannot hand it to {}", pwfile.string(), user.name);
  }

  spdlog::info("creating the geolift database cluster in {} (server user {})", data_dir().string(),
               user.name);
  const RunOptions run = AsServerUser(user, 300);
  const fs::path bin = PostgresBinDir();
  RunResult r =
      RunProcess({(bin / "initdb").string(), "-D", data_dir().string(), "-U", kRole,
                  "--auth-local=trust", "--auth-host=scram-sha-256", "--pwfile=" + pwfile.string(),
                  "-E", "UTF8", "--no-locale", "--no-instructions"},
                 run);
  fs::remove(pwfile);
  if (r.exit_code != 0) {
    // Leave nothing half-made behind: the next attempt starts clean.
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(data_dir(), ec)) fs::remove_all(entry, ec);
    Fail("initdb failed for {}:\n{}", data_dir().string(), r.output);
  }

  // Settings for a single-user, bulk-loading spatial database. wal_level=minimal lets COPY into a
  // table created in the same transaction skip the WAL (every ingest does that).
  std::ofstream conf(data_dir() / "postgresql.conf", std::ios::app);
  conf << "\n# --- geolift ---\n"
       << "listen_addresses = ''\n"
       << "unix_socket_directories = " << SqlQuote(socket_dir().string()) << "\n"
       << "unix_socket_permissions = 0700\n"
       << "wal_level = minimal\n"
       << "max_wal_senders = 0\n"
       << "max_wal_size = 4GB\n"
       << "checkpoint_timeout = 15min\n"
       << "shared_buffers = 256MB\n"
       << "work_mem = 32MB\n"
       << "maintenance_work_mem = 512MB\n"
       << "timezone = 'UTC'\n"
       << "log_timezone = 'UTC'\n";
}

void EmbeddedCluster::Start(const ClusterStartOptions& options) {
  const OsUser user = ServerUser();
  EnsureTraversable(user, home_);
  if (options.tcp || options.port != 5432) {
    std::ofstream(home_ / "port", std::ios::trunc) << options.port << "\n";
  }
  if (options.tcp) {
    std::ofstream(home_ / "tcp", std::ios::trunc) << "localhost\n";
  }
  const bool tcp = fs::exists(home_ / "tcp");
  const int port = ConfiguredPort();
  RunOptions run = AsServerUser(user, options.timeout_s + 10);
  // The server's malloc on huge pages, like geolift's own (core/heap.h): a lift's COPY of the
  // campus costs its connection 0.10 s with 4 kB pages and 0.065 s with them.
  run.env.push_back(HugePageMallocTunablesEnv());
  const fs::path bin = PostgresBinDir();
  std::string server_options =
      fmt::format("-c port={} -c listen_addresses={}", port, tcp ? "localhost" : "''");
  // PostGIS loaded once by the server, which its connections inherit, instead of by every
  // connection at its first geometry: 20-30 ms of each geolift command (a lift of the campus takes
  // 0.3 s). A setting of the start, so that clusters made before have it too.
  if (fs::exists(bin.parent_path() / "lib" / (std::string(kPostgisLibrary) + ".so")))
    server_options += fmt::format(" -c shared_preload_libraries={}", kPostgisLibrary);
  spdlog::debug("starting the database server ({})", data_dir().string());
  const std::vector<std::string> start = {(bin / "pg_ctl").string(),
                                          "-D",
                                          data_dir().string(),
                                          "-l",
                                          log_file().string(),
                                          "-w",
                                          "-t",
                                          std::to_string(options.timeout_s),
                                          "-o",
                                          server_options,
                                          "start"};
  RunResult r = RunProcess(start, run);
  if (r.exit_code != 0 && r.output.find("another server might be running") != std::string::npos) {
    // A server runs but cannot be reached: its socket file was removed under it (a /tmp cleaner,
    // or the old server of a deleted GEOLIFT_HOME unlinking the same path on exit). Restart it.
    spdlog::warn("the database server in {} runs but its socket is gone; restarting it",
                 data_dir().string());
    RunProcess({(bin / "pg_ctl").string(), "-D", data_dir().string(), "-m", "fast", "-w", "stop"},
               run);
    r = RunProcess(start, run);
  }
  if (r.exit_code != 0 || !Ping()) {
    Fail("the database server in {} did not start: {}\nlast lines of {}:{}", data_dir().string(),
         r.output, log_file().string(), LogTail(log_file()));
  }
}

void EmbeddedCluster::CreateDatabase() {
  // The project database is a copy of geolift_template, a database that holds PostGIS and the
  // schema already: copying it takes a tenth of what CREATE EXTENSION postgis and the migrations
  // take in a new database. The template is made (and brought to this geolift's schema) here, the
  // first time it is needed; the caller holds the home lock, so no other geolift process connects
  // to the template meanwhile (CREATE DATABASE ... TEMPLATE refuses a template in use).
  auto url_of = [&](const char* database) {
    return fmt::format("postgresql://{}@/{}?host={}&port={}", kRole, database,
                       PercentEncode(socket_dir().string()), ConfiguredPort());
  };
  Connection admin = [&] {
    try {
      return Connection::Open(url_of("postgres"));
    } catch (const Error& e) {
      Fail("cannot connect to the geolift database server: {}", e.what());
    }
  }();
  auto exists = [&](const char* database) {
    return admin.Query("SELECT 1 FROM pg_database WHERE datname = $1", std::string(database))
               .Rows() == 1;
  };
  if (exists(kDatabase)) return;
  try {
    if (!exists(kTemplateDatabase)) {
      admin.Exec(fmt::format("CREATE DATABASE {}", kTemplateDatabase));
      admin.Exec(
          fmt::format("ALTER DATABASE {} SET search_path = geolift, public", kTemplateDatabase));
    }
    {
      Connection tmpl = Connection::Open(url_of(kTemplateDatabase));
      Migrate(tmpl);
    }
    admin.Exec(fmt::format("CREATE DATABASE {} TEMPLATE {}", kDatabase, kTemplateDatabase));
    admin.Exec(fmt::format("ALTER DATABASE {} SET search_path = geolift, public", kDatabase));
  } catch (const Error& e) {
    Fail("cannot create the geolift database: {}", e.what());
  }
}

std::string EmbeddedCluster::EnsureRunning(const ClusterStartOptions& options) {
  options.Check();
  const bool wants_change = options.tcp || options.port != 5432;
  if (!wants_change && fs::exists(data_dir() / "PG_VERSION") && Ping()) return Url();
  fs::create_directories(home_);
  HomeLock lock(home_);
  if (!fs::exists(data_dir() / "PG_VERSION")) Initialise();
  if (Ping() && wants_change) {
    const bool tcp_now = fs::exists(home_ / "tcp");
    if (options.port != ConfiguredPort() || options.tcp != tcp_now) {
      Fail(
          "the geolift database server is already running on port {} ({}); stop it first "
          "(geolift db stop)",
          ConfiguredPort(), tcp_now ? "socket and TCP" : "socket only");
    }
  }
  if (!Ping()) {
    // A server that is starting up or shutting down answers "reject" for a while; wait for it.
    if (fs::exists(data_dir() / "postmaster.pid")) {
      for (int i = 0; i < 20 && !Ping(); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (!Ping()) Start(options);
  }
  CreateDatabase();
  return Url();
}

void EmbeddedCluster::EnsureDatabase() {
  HomeLock lock(home_);
  CreateDatabase();
}

bool EmbeddedCluster::Stop() {
  if (!fs::exists(data_dir() / "PG_VERSION")) return false;
  HomeLock lock(home_);
  if (!fs::exists(data_dir() / "postmaster.pid")) return false;
  const OsUser user = ServerUser();
  const RunOptions run = AsServerUser(user, 120);
  RunResult r = RunProcess({(PostgresBinDir() / "pg_ctl").string(), "-D", data_dir().string(), "-m",
                            "fast", "-w", "stop"},
                           run);
  if (r.exit_code != 0) {
    if (r.output.find("Is server running?") != std::string::npos) return false;
    Fail("cannot stop the database server in {}: {}", data_dir().string(), r.output);
  }
  fs::remove(home_ / "tcp");
  return true;
}

}  // namespace geolift::sql
