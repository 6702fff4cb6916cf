// The embedded cluster's safety (issue 13, items 1, 2 and 5), each in a GEOLIFT_HOME of its own:
// a kill during the very first command leaves no open server behind; a copied home gets a server
// of its own and never answers for the original; a root-run cluster reaches its home by an ACL for
// the server user alone, and refuses (changing nothing) where it cannot grant one.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/process.h"
#include "sql/embedded.h"
#include "tests/support/pg_test.h"

namespace geolift {
namespace {

namespace fs = std::filesystem;
using testing::GeoliftBinary;
using testing::TempDir;

RunResult Geolift(const fs::path& home, const std::vector<std::string>& args,
                  const std::vector<std::string>& extra_env = {}) {
  std::vector<std::string> argv = {GeoliftBinary().string()};
  argv.insert(argv.end(), args.begin(), args.end());
  RunOptions run;
  run.env = {"GEOLIFT_DB=", "GEOLIFT_HOME=" + home.string()};
  run.env.insert(run.env.end(), extra_env.begin(), extra_env.end());
  run.split_stderr = true;
  run.timeout_s = 180;
  return RunProcess(argv, run);
}

std::string Trimmed(std::string text) {
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  return text;
}

std::string UrlOf(const fs::path& home) {
  const RunResult r = Geolift(home, {"db", "url"});
  EXPECT_EQ(r.exit_code, 0) << r.error_output;
  return Trimmed(r.output);
}

// psql as ourselves, or (as root) as another OS user.
RunResult Psql(const std::string& url, const std::string& sql,
               const std::optional<std::string>& os_user = std::nullopt) {
  std::vector<std::string> argv = {"/usr/bin/psql", url, "-XAtc", sql};
  if (os_user) argv.insert(argv.begin(), {"/usr/sbin/runuser", "-u", *os_user, "--"});
  RunOptions run;
  run.timeout_s = 30;
  run.work_dir = "/";
  return RunProcess(argv, run);
}

std::vector<std::string> Lines(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::string ServerUserOf(const fs::path& home) {
  struct stat st {};
  if (stat((home / "pgdata").c_str(), &st) != 0) return "";
  for (const char* name : {"postgres", "nobody"}) {
    if (auto u = FindOsUser(name); u && u->uid == st.st_uid) return u->name;
  }
  return CurrentOsUser().name;
}

long PostmasterPid(const fs::path& home) {
  const auto lines = Lines(home / "pgdata" / "postmaster.pid");
  return lines.empty() ? 0 : std::atol(lines[0].c_str());
}

// Starts geolift in the background (not waited for): its pid.
pid_t StartGeolift(const fs::path& home, const std::vector<std::string>& args) {
  const pid_t pid = fork();
  if (pid != 0) return pid;
  setenv("GEOLIFT_HOME", home.c_str(), 1);
  unsetenv("GEOLIFT_DB");
  const int devnull = ::open("/dev/null", O_WRONLY);
  dup2(devnull, 1);
  dup2(devnull, 2);
  std::vector<char*> argv;
  std::string binary = GeoliftBinary().string();
  argv.push_back(binary.data());
  std::vector<std::string> copies = args;
  for (auto& a : copies) argv.push_back(a.data());
  argv.push_back(nullptr);
  execv(binary.c_str(), argv.data());
  _exit(127);
}

// Processes whose command line names `home` (initdb, pg_ctl or a server left by a killed
// command).
std::vector<pid_t> ProcessesNaming(const fs::path& home) {
  std::vector<pid_t> out;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || !std::isdigit(static_cast<unsigned char>(name[0]))) continue;
    std::ifstream in(entry.path() / "cmdline", std::ios::binary);
    std::string cmdline((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (cmdline.find(home.string()) != std::string::npos) out.push_back(std::stoi(name));
  }
  return out;
}

// Stops the home's server and whatever a killed command left running in it.
void StopEverything(const fs::path& home) {
  Geolift(home, {"db", "stop"});
  for (int i = 0; i < 100 && !ProcessesNaming(home).empty(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  for (pid_t pid : ProcessesNaming(home)) kill(pid, SIGKILL);
}

// The running server of `home` listens on home/run (mode 0700) only, and no socket of the
// system's shared directories belongs to a server in `home`.
void ExpectListensOnlyInside(const fs::path& home) {
  const auto pid_file = Lines(home / "pgdata" / "postmaster.pid");
  ASSERT_GE(pid_file.size(), 6u);
  EXPECT_EQ(pid_file[4], (home / "run").string()) << "socket directory";
  EXPECT_EQ(pid_file[5], "") << "listen address";
  struct stat st {};
  ASSERT_EQ(stat((home / "run").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0700u);
  for (const char* shared : {"/var/run/postgresql", "/run/postgresql", "/tmp"}) {
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(shared, ec)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind(".s.PGSQL.", 0) != 0 || entry.path().extension() != ".lock") continue;
      const auto lock = Lines(entry.path());
      ASSERT_GE(lock.size(), 2u);
      EXPECT_NE(lock[1].rfind(home.string(), 0), 0u)
          << entry.path() << " is a socket of a server in " << home;
    }
  }
}

// Nobody but the OS user who made the cluster connects: not `nobody`, not the server user.
void ExpectOnlyOwnerConnects(const fs::path& home) {
  const std::string url = UrlOf(home);
  const RunResult own = Psql(url, "SELECT 1");
  EXPECT_EQ(own.exit_code, 0) << own.output;
  if (geteuid() != 0) return;  // another OS user can only be tried as root
  for (const std::string& user : {std::string("nobody"), ServerUserOf(home)}) {
    const RunResult other = Psql(url, "SELECT 1", user);
    EXPECT_NE(other.exit_code, 0) << user << " connected: " << other.output;
  }
}

// How long a whole first `geolift init` takes on this machine, in milliseconds.
int FirstInitMs() {
  TempDir dir;
  const auto start = std::chrono::steady_clock::now();
  const RunResult init = Geolift(dir / "home", {"init", "--crs", "EPSG:28992"});
  const auto took = std::chrono::steady_clock::now() - start;
  EXPECT_EQ(init.exit_code, 0) << init.error_output;
  StopEverything(dir / "home");
  return static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(took).count());
}

// The recipe: `geolift init & sleep T; kill -9 $!`, then `geolift info`. The kills fall
// at fixed times and at fractions of a whole init here, so that one lands in each step (initdb,
// server start, template, CREATE DATABASE) on a fast machine and a slow one alike: a kill during
// CREATE DATABASE leaves its backend committing after the process is gone.
TEST(EmbeddedSafety, KillDuringFirstInitLeavesNoOpenServer) {
  const int whole_ms = FirstInitMs();
  std::vector<int> delays_ms = {300, 1200};
  for (const double fraction : {0.6, 0.8, 0.9, 0.97})
    delays_ms.push_back(static_cast<int>(fraction * whole_ms));
  for (const int delay_ms : delays_ms) {
    SCOPED_TRACE("killed after " + std::to_string(delay_ms) + " ms");
    TempDir dir;
    const fs::path home = dir / "home";
    const pid_t pid = StartGeolift(home, {"init", "--crs", "EPSG:28992"});
    ASSERT_GT(pid, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);

    const RunResult info = Geolift(home, {"info", "--json"});
    EXPECT_EQ(info.exit_code, 0) << info.error_output;
    ExpectListensOnlyInside(home);
    ExpectOnlyOwnerConnects(home);
    const RunResult init = Geolift(home, {"init", "--crs", "EPSG:28992"});
    EXPECT_EQ(init.exit_code, 0) << init.error_output;
    StopEverything(home);
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(home, ec)) {
      EXPECT_EQ(entry.path().filename().string().rfind("pgdata.init-", 0), std::string::npos)
          << "a stale staging directory is left: " << entry.path();
    }
  }
}

// Started by hand (pg_ctl without geolift's command line), the cluster listens nowhere: its files
// name no socket directory, so it refuses to start rather than open one in a shared directory.
TEST(EmbeddedSafety, StartedWithoutGeoliftItListensNowhere) {
  TempDir dir;
  const fs::path home = dir / "home";
  ASSERT_EQ(Geolift(home, {"db", "start"}).exit_code, 0);
  ASSERT_EQ(Geolift(home, {"db", "stop"}).exit_code, 0);
  const std::string pg_ctl = (sql::PostgresBinDir() / "pg_ctl").string();
  std::vector<std::string> argv = {pg_ctl,
                                   "-D",
                                   (home / "pgdata").string(),
                                   "-l",
                                   (home / "log" / "bare.log").string(),
                                   "-w",
                                   "-t",
                                   "20",
                                   "start"};
  if (geteuid() == 0)
    argv.insert(argv.begin(), {"/usr/sbin/runuser", "-u", ServerUserOf(home), "--"});
  RunOptions run;
  run.work_dir = "/";
  const RunResult bare = RunProcess(argv, run);
  EXPECT_NE(bare.exit_code, 0) << bare.output;
  std::ifstream log(home / "log" / "bare.log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("no socket created for listening"), std::string::npos) << text;
  StopEverything(home);
}

// `cp -a H H2` while H's server runs, then H2 is used: H2 gets its own server on H2/run, H's
// server is left alone, and each URL reaches its own data.
TEST(EmbeddedSafety, CopiedHomeGetsItsOwnServer) {
  TempDir dir;
  const fs::path h = dir / "h";
  const fs::path h2 = dir / "h2";
  const fs::path h3 = dir / "h3";
  ASSERT_EQ(Geolift(h, {"init", "--crs", "EPSG:28992"}).exit_code, 0);
  const long h_pid = PostmasterPid(h);
  ASSERT_GT(h_pid, 0);
  ASSERT_EQ(RunProcess({"/bin/cp", "-a", h.string(), h2.string()}).exit_code, 0);

  const RunResult info = Geolift(h2, {"info", "--json"});
  ASSERT_EQ(info.exit_code, 0) << info.error_output;
  EXPECT_NE(PostmasterPid(h2), h_pid);
  EXPECT_EQ(PostmasterPid(h), h_pid);
  EXPECT_EQ(kill(static_cast<pid_t>(h_pid), 0), 0) << "H's server must still run";
  ExpectListensOnlyInside(h);
  ExpectListensOnlyInside(h2);
  const std::string h_url = UrlOf(h), h2_url = UrlOf(h2);
  EXPECT_EQ(Psql(h_url, "SHOW data_directory").output, (h / "pgdata").string() + "\n");
  EXPECT_EQ(Psql(h2_url, "SHOW data_directory").output, (h2 / "pgdata").string() + "\n");
  ASSERT_EQ(Psql(h2_url, "CREATE TABLE only_in_h2 ()").exit_code, 0);
  EXPECT_EQ(Psql(h_url, "SELECT to_regclass('only_in_h2') IS NULL").output, "t\n");

  // Stopping the copy stops the copy's server only.
  ASSERT_EQ(Geolift(h2, {"db", "stop"}).exit_code, 0);
  EXPECT_EQ(kill(static_cast<pid_t>(h_pid), 0), 0) << "H's server must still run";

  // A copy of a stopped home (the case: the socket path was in postgresql.conf) starts on
  // its own socket, not on the original's.
  ASSERT_EQ(Geolift(h, {"db", "stop"}).exit_code, 0);
  ASSERT_EQ(RunProcess({"/bin/cp", "-a", h.string(), h3.string()}).exit_code, 0);
  ASSERT_EQ(Geolift(h3, {"info"}).exit_code, 0);
  ExpectListensOnlyInside(h3);
  EXPECT_FALSE(fs::exists(h / "run" / ".s.PGSQL.5432"));
  StopEverything(h3);

  // A server that answers on H's socket but runs from another data directory (started by hand
  // there) is refused, not used.
  std::vector<std::string> argv = {
      (sql::PostgresBinDir() / "pg_ctl").string(),
      "-D",
      (h2 / "pgdata").string(),
      "-l",
      (h2 / "log" / "foreign.log").string(),
      "-w",
      "-o",
      "-c unix_socket_directories='" + (h / "run").string() + "' -c listen_addresses=''",
      "start"};
  if (geteuid() == 0)
    argv.insert(argv.begin(), {"/usr/sbin/runuser", "-u", ServerUserOf(h2), "--"});
  RunOptions run;
  run.work_dir = "/";
  const RunResult foreign = RunProcess(argv, run);
  ASSERT_EQ(foreign.exit_code, 0) << foreign.output;
  const RunResult refused = Geolift(h, {"info"});
  EXPECT_EQ(refused.exit_code, 1);
  EXPECT_NE(refused.error_output.find("serves " + (h2 / "pgdata").string()), std::string::npos)
      << refused.error_output;
  StopEverything(h2);
  StopEverything(h);
}

// As root, the server user reaches GEOLIFT_HOME through a directory that denies it search
// permission only by an ACL entry for that user; without setfacl geolift refuses and changes
// nothing (it never adds search permission for every user).
TEST(EmbeddedSafety, RootGrantsSearchByAclOnlyOrRefuses) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root (the server then runs as another OS user)";
  TempDir dir;
  const fs::path locked = dir / "locked";
  fs::create_directory(locked);
  fs::permissions(locked, fs::perms::owner_all, fs::perm_options::replace);
  const fs::path home = locked / "home";

  const RunResult refused = Geolift(home, {"db", "start"}, {"PATH=/nonexistent"});
  EXPECT_EQ(refused.exit_code, 1) << refused.error_output;
  EXPECT_NE(refused.error_output.find(locked.string()), std::string::npos) << refused.error_output;
  EXPECT_NE(refused.error_output.find("setfacl"), std::string::npos) << refused.error_output;
  struct stat st {};
  ASSERT_EQ(stat(locked.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0700u) << "the directory's mode must not change";
  RunResult acl = RunProcess({"/usr/bin/getfacl", "-cp", locked.string()});
  EXPECT_EQ(acl.output.find("user:postgres"), std::string::npos) << acl.output;
  EXPECT_FALSE(fs::exists(home / "pgdata"));

  const RunResult started = Geolift(home, {"db", "start"});
  ASSERT_EQ(started.exit_code, 0) << started.error_output;
  const std::string server_user = ServerUserOf(home);
  ASSERT_EQ(stat(locked.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0007, 0u) << "others must get no permission";
  acl = RunProcess({"/usr/bin/getfacl", "-cp", locked.string()});
  EXPECT_NE(acl.output.find("user:" + server_user + ":--x"), std::string::npos) << acl.output;
  StopEverything(home);
}

// A cluster of an older geolift: its postgresql.conf named the socket directory and its pg_hba.conf
// trusted every local connection. Started by this geolift, it gets today's settings first; a
// half-made one (initdb done, no geolift settings: the kill of the issue) is moved aside and made
// again.
TEST(EmbeddedSafety, OlderClustersAreBroughtUpToDate) {
  TempDir dir;
  const fs::path home = dir / "home";
  ASSERT_EQ(Geolift(home, {"db", "start"}).exit_code, 0);
  ASSERT_EQ(Geolift(home, {"db", "stop"}).exit_code, 0);
  const fs::path data = home / "pgdata";
  std::ofstream(data / "postgresql.conf", std::ios::app)
      << "unix_socket_directories = '" << (dir / "elsewhere").string() << "'\n";
  std::ofstream(data / "pg_hba.conf", std::ios::trunc) << "local all all trust\n";
  const RunResult info = Geolift(home, {"info"});
  ASSERT_EQ(info.exit_code, 0) << info.error_output;
  ExpectListensOnlyInside(home);
  ExpectOnlyOwnerConnects(home);
  for (const std::string& line : Lines(data / "pg_hba.conf"))
    EXPECT_EQ(line.find("trust"), std::string::npos) << line;
  for (const std::string& line : Lines(data / "postgresql.conf"))
    EXPECT_EQ(line.find("elsewhere"), std::string::npos) << line;
  ASSERT_EQ(Geolift(home, {"db", "stop"}).exit_code, 0);

  // Half-made: no geolift settings.
  std::string conf;
  for (const std::string& line : Lines(data / "postgresql.conf"))
    if (line != "# --- geolift ---") conf += line + "\n";
  std::ofstream(data / "postgresql.conf", std::ios::trunc) << conf;
  const RunResult again = Geolift(home, {"info"});
  ASSERT_EQ(again.exit_code, 0) << again.error_output;
  EXPECT_NE(again.error_output.find("did not finish"), std::string::npos) << again.error_output;
  ExpectListensOnlyInside(home);
  bool aside = false;
  for (const auto& entry : fs::directory_iterator(home))
    aside |= entry.path().filename().string().rfind("pgdata.incomplete-", 0) == 0;
  EXPECT_TRUE(aside) << "the half-made cluster is kept aside";
  StopEverything(home);
}

}  // namespace
}  // namespace geolift
