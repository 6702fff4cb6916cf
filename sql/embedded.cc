#include "sql/embedded.h"

#include <fcntl.h>
#include <libpq-fe.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <optional>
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

// A program on $PATH (setfacl: the acl package), if it is there.
std::optional<fs::path> FindOnPath(const std::string& name) {
  const char* env = std::getenv("PATH");
  std::stringstream dirs(env && *env ? env : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    if (dir.empty()) continue;
    const fs::path candidate = fs::path(dir) / name;
    if (access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return std::nullopt;
}

// Grants `user` search permission on `dir` by an ACL entry of its own (user:NAME:--x); nothing
// for anyone else. Refuses, saying what to do, when that cannot be done.
void GrantSearchByAcl(const OsUser& user, const fs::path& dir, const fs::path& home) {
  const std::string entry = "u:" + user.name + ":x";
  const std::string advice = fmt::format(
      "grant it yourself (setfacl -m {} {}), or set GEOLIFT_HOME to a directory that user can "
      "reach; geolift never opens a directory to every user",
      entry, dir.string());
  const std::optional<fs::path> setfacl = FindOnPath("setfacl");
  if (!setfacl) {
    Fail(
        "the database server runs as OS user '{}', which cannot reach {}: {} gives it no search "
        "permission, and setfacl (which geolift uses to grant that user alone search permission) "
        "is not installed; install it (apt-get install acl), {}",
        user.name, home.string(), dir.string(), advice);
  }
  RunResult r = RunProcess({setfacl->string(), "-m", entry, dir.string()});
  if (r.exit_code != 0 || !UserCanTraverse(user, dir)) {
    Fail(
        "the database server runs as OS user '{}', which cannot reach {}: {} gives it no search "
        "permission, and setfacl -m {} failed ({}); {}",
        user.name, home.string(), dir.string(), entry, r.output, advice);
  }
  spdlog::info("granted OS user {} search permission on {} (ACL entry user:{}:--x)", user.name,
               dir.string(), user.name);
}

// The server user must be able to reach GEOLIFT_HOME: each directory on the way that denies it
// search permission gets an ACL entry for that user alone.
void EnsureTraversable(const OsUser& user, const fs::path& home) {
  if (user.uid == geteuid()) return;
  fs::path partial;
  for (const auto& part : home) {
    partial /= part;
    if (!UserCanTraverse(user, partial)) GrantSearchByAcl(user, partial, home);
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

// Whether one of the process's arguments holds `path` (initdb -D PATH, postgres -D PATH).
bool CommandLineNames(const fs::path& proc_dir, const std::string& path) {
  std::ifstream in(proc_dir / "cmdline", std::ios::binary);
  for (std::string arg; std::getline(in, arg, '\0');) {
    if (arg.find(path) != std::string::npos) return true;
  }
  return false;
}

// Stops (SIGKILL) the processes working on `dir`, and waits until they are gone.
void KillProcessesNaming(const fs::path& dir) {
  std::vector<pid_t> pids;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    if (CommandLineNames(entry.path(), dir.string())) pids.push_back(std::stoi(name));
  }
  for (pid_t pid : pids) kill(pid, SIGKILL);
  for (int i = 0; i < 50; ++i) {
    bool alive = false;
    for (pid_t pid : pids)
      alive |= fs::exists(fmt::format("/proc/{}/cmdline", pid), ec) &&
               CommandLineNames(fmt::format("/proc/{}", pid), dir.string());
    if (!alive) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

// Marks the settings geolift appends to postgresql.conf: a cluster without them is one whose
// creation was cut short (by an older geolift, which configured it after initdb).
constexpr const char* kConfigMarker = "# --- geolift ---";
// initdb works in GEOLIFT_HOME/pgdata.init-PID-RANDOM, renamed to pgdata/ when complete.
constexpr const char* kStagingPrefix = "pgdata.init-";

void WritePrivateFile(const fs::path& path, const std::string& line) {
  {
    std::ofstream out(path, std::ios::trunc);
    if (!out) Fail("{}: cannot write it", path.string());
    out << line << "\n";
  }
  fs::permissions(path, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
}

// Replaces the contents of a file initdb made, keeping its owner (the server user) and mode.
void Rewrite(const fs::path& path, const std::string& text, std::ios::openmode mode) {
  std::ofstream out(path, mode);
  out << text;
  if (!out) Fail("{}: cannot write it", path.string());
}

void WriteAuthConfig(const fs::path& data_dir, const std::string& client_os_user) {
  Rewrite(data_dir / "pg_hba.conf",
          "# geolift: over the private socket, only the OS user who made this cluster (map\n"
          "# geolift in pg_ident.conf); over TCP (geolift db start --tcp), the password.\n"
          "local all all peer map=geolift\n"
          "host all all 127.0.0.1/32 scram-sha-256\n"
          "host all all ::1/128 scram-sha-256\n",
          std::ios::trunc);
  Rewrite(data_dir / "pg_ident.conf", fmt::format("geolift \"{}\" {}\n", client_os_user, kRole),
          std::ios::trunc);
}

// Written before the server first starts. Started by geolift, the server gets its socket
// directory (GEOLIFT_HOME/run, mode 0700), port and TCP address on its command line; started any
// other way it has no socket and refuses to start. Connections over the socket are taken only
// from `client_os_user` (peer authentication), TCP ones (db start --tcp) only with the password.
void WriteServerConfig(const fs::path& data_dir, const std::string& client_os_user) {
  // Settings for a single-user, bulk-loading spatial database. wal_level=minimal lets COPY into a
  // table created in the same transaction skip the WAL (every ingest does that).
  Rewrite(data_dir / "postgresql.conf",
          fmt::format("\n{}\n", kConfigMarker) +
              "listen_addresses = ''\n"
              "unix_socket_directories = ''\n"
              "unix_socket_permissions = 0700\n"
              "wal_level = minimal\n"
              "max_wal_senders = 0\n"
              "max_wal_size = 4GB\n"
              "checkpoint_timeout = 15min\n"
              "shared_buffers = 256MB\n"
              "work_mem = 32MB\n"
              "maintenance_work_mem = 512MB\n"
              "timezone = 'UTC'\n"
              "log_timezone = 'UTC'\n",
          std::ios::app);
  WriteAuthConfig(data_dir, client_os_user);
}

std::vector<std::string> ReadLines(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// A cluster made by an older geolift named its socket directory in postgresql.conf (a copy of the
// home then took over the original's socket) and trusted every local connection: brought to
// today's settings before it starts.
void UpgradeOlderConfig(const fs::path& data_dir) {
  std::vector<std::string> conf = ReadLines(data_dir / "postgresql.conf");
  bool changed = false;
  for (std::string& line : conf) {
    if (line.rfind("unix_socket_directories = '", 0) == 0 &&
        line != "unix_socket_directories = ''") {
      line = "unix_socket_directories = ''";
      changed = true;
    }
  }
  if (changed) {
    std::string text;
    for (const std::string& line : conf) text += line + "\n";
    Rewrite(data_dir / "postgresql.conf", text, std::ios::trunc);
  }
  for (const std::string& line : ReadLines(data_dir / "pg_hba.conf")) {
    if (line.rfind("local", 0) == 0 && line.find("trust") != std::string::npos) {
      WriteAuthConfig(data_dir, CurrentOsUser().name);
      return;
    }
  }
}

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
  // pg_ctl hands the paths to a shell, and the socket directory is a comma-separated list.
  constexpr std::string_view kRefused = "\"'$`\\,";
  for (unsigned char c : home_.string()) {
    if (c < 0x20 || c == 0x7f || kRefused.find(static_cast<char>(c)) != std::string_view::npos) {
      Fail(
          "GEOLIFT_HOME {} holds a character the database server's start command cannot carry "
          "(one of {} or a control character); choose another directory",
          home_.string(), kRefused);
    }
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

bool EmbeddedCluster::IsComplete() const {
  if (!fs::exists(data_dir() / "PG_VERSION")) return false;
  std::ifstream conf(data_dir() / "postgresql.conf");
  std::stringstream text;
  text << conf.rdbuf();
  return text.str().find(kConfigMarker) != std::string::npos;
}

std::optional<long> EmbeddedCluster::OwnServerPid() const {
  const long pid = std::atol(ReadFirstLine(data_dir() / "postmaster.pid").c_str());
  if (pid <= 0) return std::nullopt;
  // A postmaster works in its data directory: the pid of a copied postmaster.pid (or of a process
  // that took a dead server's pid) works elsewhere.
  std::error_code ec;
  const bool here = fs::equivalent(fmt::format("/proc/{}/cwd", pid), data_dir(), ec);
  if (ec || !here) return std::nullopt;
  return pid;
}

void EmbeddedCluster::CheckServes(Connection& conn) const {
  Result r = conn.Exec("SHOW data_directory");
  const std::string served(r.Text(0, 0));
  std::error_code ec;
  if (fs::equivalent(served, data_dir(), ec) && !ec) return;
  Fail(
      "the database server answering on {} serves {}, not {} (a server of a copied or moved "
      "GEOLIFT_HOME, started while that home's files pointed here); stop it (GEOLIFT_HOME={} "
      "geolift db stop) and run the command again",
      socket_dir().string(), served, data_dir().string(), fs::path(served).parent_path().string());
}

ClusterStatus EmbeddedCluster::Status() const {
  ClusterStatus status;
  status.port = ConfiguredPort();
  status.initialised = IsComplete();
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
  status.pid = OwnServerPid();
  status.running = status.pid && Ping();
  if (status.running) status.tcp = fs::exists(home_ / "tcp");
  return status;
}

void EmbeddedCluster::DiscardIncomplete() {
  const OsUser user = ServerUser();
  if (OwnServerPid()) {
    RunProcess({(PostgresBinDir() / "pg_ctl").string(), "-D", data_dir().string(), "-m",
                "immediate", "-w", "stop"},
               AsServerUser(user, 60));
  }
  // Kept aside rather than deleted: a cluster is never removed on a guess.
  const fs::path aside = home_ / fmt::format("pgdata.incomplete-{}", std::time(nullptr));
  fs::rename(data_dir(), aside);
  spdlog::warn(
      "{}: an earlier creation of the database cluster did not finish (it has no geolift "
      "settings); moved to {} (remove it when you like) and making the cluster again",
      data_dir().string(), aside.string());
}

void EmbeddedCluster::RemoveStaleStaging() const {
  // Under the home lock, a staging directory is one a killed command left; the initdb it ran (and
  // that initdb's postgres) may still be writing in it: they are stopped first.
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(home_, ec)) {
    if (entry.path().filename().string().rfind(kStagingPrefix, 0) != 0) continue;
    KillProcessesNaming(entry.path());
    std::error_code ignored;
    fs::remove_all(entry.path(), ignored);
  }
}

void EmbeddedCluster::RunInitdb(const OsUser& user, const fs::path& target,
                                const std::string& password) const {
  const fs::path pwfile = socket_dir() / "initdb.pw";
  WritePrivateFile(pwfile, password);
  if (geteuid() == 0 && chown(pwfile.c_str(), user.uid, user.gid) != 0) {
    Fail("{}: cannot hand it to {}", pwfile.string(), user.name);
  }
  spdlog::info("creating the geolift database cluster in {} (server user {})", data_dir().string(),
               user.name);
  const fs::path bin = PostgresBinDir();
  RunResult r =
      RunProcess({(bin / "initdb").string(), "-D", target.string(), "-U", kRole,
                  "--auth-local=peer", "--auth-host=scram-sha-256", "--pwfile=" + pwfile.string(),
                  "-E", "UTF8", "--no-locale", "--no-instructions"},
                 AsServerUser(user, 300));
  fs::remove(pwfile);
  if (r.exit_code != 0) {
    std::error_code ec;
    fs::remove_all(target, ec);
    Fail("initdb failed for {}:\n{}", data_dir().string(), r.output);
  }
}

void EmbeddedCluster::Initialise() {
  const OsUser user = ServerUser();
  fs::create_directories(home_);
  EnsureTraversable(user, home_);
  if (fs::exists(data_dir())) DiscardIncomplete();
  RemoveStaleStaging();
  MakeOwnedDir(socket_dir(), user);
  MakeOwnedDir(log_file().parent_path(), user);
  // Made aside and moved into place once configured: a kill at any point leaves either no
  // pgdata/ or a complete one, never a cluster that starts with PostgreSQL's defaults.
  const fs::path staging =
      home_ / fmt::format("{}{}-{}", kStagingPrefix, getpid(), RandomPassword().substr(0, 8));
  MakeOwnedDir(staging, user);
  const std::string password = RandomPassword();
  WritePrivateFile(home_ / "password", password);
  RunInitdb(user, staging, password);
  WriteServerConfig(staging, CurrentOsUser().name);
  fs::rename(staging, data_dir());
}

std::string EmbeddedCluster::ServerOptions(const fs::path& bin) const {
  const bool tcp = fs::exists(home_ / "tcp");
  // Where it listens follows the home it is started from, never a path kept in its files (a copy
  // of the home would take over the original's socket). The shell of pg_ctl reads this line: the
  // home holds no quote (see the constructor).
  std::string options = fmt::format(
      "-c port={} -c listen_addresses={} -c unix_socket_directories='\"{}\"' "
      "-c unix_socket_permissions=0700",
      ConfiguredPort(), tcp ? "localhost" : "''", socket_dir().string());
  // PostGIS loaded once by the server, which its connections inherit, instead of by every
  // connection at its first geometry: 20-30 ms of each geolift command (a lift of the campus takes
  // 0.3 s). A setting of the start, so that clusters made before have it too.
  if (fs::exists(bin.parent_path() / "lib" / (std::string(kPostgisLibrary) + ".so")))
    options += fmt::format(" -c shared_preload_libraries={}", kPostgisLibrary);
  return options;
}

void EmbeddedCluster::ClearStaleServerFiles(const OsUser& user, const RunOptions& run) {
  const fs::path pg_ctl = PostgresBinDir() / "pg_ctl";
  if (OwnServerPid()) {
    // It runs but cannot be reached: its socket file was removed under it (a /tmp cleaner, say).
    spdlog::warn("the database server in {} runs but its socket is gone; restarting it",
                 data_dir().string());
    RunProcess({pg_ctl.string(), "-D", data_dir().string(), "-m", "fast", "-w", "stop"}, run);
  }
  if (OwnServerPid())
    Fail("cannot stop the unreachable database server in {}", data_dir().string());
  // No server of this home runs. A postmaster.pid naming a live process came with a copy of the
  // home (the original's server, which must not be signalled or waited for); one naming a dead
  // process is left to PostgreSQL, which checks for backends it left behind. Socket files here
  // are a dead server's or a copy's.
  std::error_code ec;
  const long listed = std::atol(ReadFirstLine(data_dir() / "postmaster.pid").c_str());
  if (listed > 0 && (kill(static_cast<pid_t>(listed), 0) == 0 || errno == EPERM))
    fs::remove(data_dir() / "postmaster.pid", ec);
  for (const auto& entry : fs::directory_iterator(socket_dir(), ec)) {
    if (entry.path().filename().string().rfind(".s.PGSQL.", 0) == 0) fs::remove(entry.path(), ec);
  }
  RemoveStaleStaging();
  MakeOwnedDir(socket_dir(), user);  // 0700 and the server user's, in a copy too
  MakeOwnedDir(log_file().parent_path(), user);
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
  RunOptions run = AsServerUser(user, options.timeout_s + 10);
  // The server's malloc on huge pages, like geolift's own (core/heap.h): a lift's COPY of the
  // campus costs its connection 0.10 s with 4 kB pages and 0.065 s with them.
  run.env.push_back(HugePageMallocTunablesEnv());
  ClearStaleServerFiles(user, run);
  UpgradeOlderConfig(data_dir());
  const fs::path bin = PostgresBinDir();
  spdlog::debug("starting the database server ({})", data_dir().string());
  RunResult r =
      RunProcess({(bin / "pg_ctl").string(), "-D", data_dir().string(), "-l", log_file().string(),
                  "-w", "-t", std::to_string(options.timeout_s), "-o", ServerOptions(bin), "start"},
                 run);
  if (r.exit_code != 0 || !Ping()) {
    Fail("the database server in {} did not start: {}\nlast lines of {}:{}", data_dir().string(),
         r.output, log_file().string(), LogTail(log_file()));
  }
}

namespace {

// A geolift killed while it made the database leaves its backend running: PostgreSQL notices a
// dead client only between statements, so a CREATE DATABASE (or a migration of the template)
// carries on, uncommitted, after the process is gone. The next geolift would see no database,
// then fail on "already exists" when that backend commits, or find the template in use. The
// caller holds the home lock, so every such backend is an orphan: end it (its work rolls back)
// and wait until it is gone.
void EndOrphanedCreation(Connection& admin) {
  constexpr const char* kOrphans =
      "SELECT count(*) FROM (SELECT pg_terminate_backend(pid) FROM pg_stat_activity"
      " WHERE pid <> pg_backend_pid() AND usename = $1"
      " AND (datname = $2 OR (state = 'active' AND query ILIKE 'CREATE DATABASE%')))"
      " AS ended";
  for (int attempt = 0; attempt < 100; ++attempt) {
    const auto ended = admin.Query(kOrphans, std::string(kRole), std::string(kTemplateDatabase));
    if (ended.Rows() == 0 || ended.Int(0, 0) == 0) return;
    if (attempt == 0) spdlog::info("ending the database work of a geolift that was killed");
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  Fail(
      "a backend left by a killed geolift still works on the database after 10 s; run "
      "geolift db stop, then try again");
}

}  // namespace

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
      return OpenAdmin();
    } catch (const Error& e) {
      Fail("cannot connect to the geolift database server: {}", e.what());
    }
  }();
  CheckServes(admin);
  EndOrphanedCreation(admin);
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

Connection EmbeddedCluster::OpenAdmin() const {
  return Connection::Open(fmt::format("postgresql://{}@/postgres?host={}&port={}", kRole,
                                      PercentEncode(socket_dir().string()), ConfiguredPort()));
}

std::string EmbeddedCluster::EnsureRunning(const ClusterStartOptions& options) {
  options.Check();
  const bool wants_change = options.tcp || options.port != 5432;
  if (!wants_change && IsComplete() && Ping()) {
    Connection admin = OpenAdmin();
    CheckServes(admin);
    return Url();
  }
  fs::create_directories(home_);
  HomeLock lock(home_);
  if (!IsComplete()) Initialise();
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
    if (OwnServerPid()) {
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
  // Only a server that runs from this data directory: a copied postmaster.pid names another's.
  if (!OwnServerPid()) return false;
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
