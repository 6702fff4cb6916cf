#include "core/process.h"

#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <pwd.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>

extern char** environ;

#include "core/error.h"

namespace geolift {

std::optional<OsUser> FindOsUser(const std::string& name) {
  std::vector<char> buffer(16384);
  passwd pw{};
  passwd* found = nullptr;
  if (getpwnam_r(name.c_str(), &pw, buffer.data(), buffer.size(), &found) != 0 || !found) {
    return std::nullopt;
  }
  return OsUser{found->pw_name, found->pw_uid, found->pw_gid, found->pw_dir ? found->pw_dir : ""};
}

OsUser CurrentOsUser() {
  std::vector<char> buffer(16384);
  passwd pw{};
  passwd* found = nullptr;
  const uid_t uid = geteuid();
  if (getpwuid_r(uid, &pw, buffer.data(), buffer.size(), &found) != 0 || !found) {
    return OsUser{std::to_string(uid), uid, getegid(), ""};
  }
  return OsUser{found->pw_name, found->pw_uid, found->pw_gid, found->pw_dir ? found->pw_dir : ""};
}

namespace {

// Runs in the forked child: only async-signal-safe calls until exec.
[[noreturn]] void ExecChild(const std::vector<std::string>& argv, const RunOptions& options,
                            int out_fd, int err_fd, char** envp) {
  dup2(out_fd, STDOUT_FILENO);
  dup2(err_fd, STDERR_FILENO);
  const int devnull = open("/dev/null", O_RDONLY);
  if (devnull >= 0) dup2(devnull, STDIN_FILENO);
  // Close everything else (libpq sockets, lock files) so the child, and any server it starts, does
  // not keep our descriptors open.
  for (int fd = 3; fd < 1024; ++fd) close(fd);
  if (options.as_user) {
    if (setgroups(0, nullptr) != 0 || setgid(options.as_user->gid) != 0 ||
        setuid(options.as_user->uid) != 0) {
      const char msg[] = "geolift: cannot switch to the server user\n";
      (void)!write(STDERR_FILENO, msg, sizeof(msg) - 1);
      _exit(126);
    }
  }
  if (!options.work_dir.empty() && chdir(options.work_dir.c_str()) != 0) _exit(126);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  execve(args[0], args.data(), envp);
  const char msg[] = "geolift: exec failed\n";
  (void)!write(STDERR_FILENO, msg, sizeof(msg) - 1);
  _exit(127);
}

}  // namespace

RunResult RunProcess(const std::vector<std::string>& argv, const RunOptions& options) {
  if (argv.empty()) Fail("RunProcess: no program given");
  if (access(argv[0].c_str(), X_OK) != 0) Fail("{}: not found or not executable", argv[0]);
  // The child's environment, built before fork (no allocation after it).
  // Later entries of options.env win over earlier ones; "NAME=" removes NAME.
  std::vector<std::pair<std::string, std::string>> overrides;  // name -> "NAME=value" or ""
  for (const auto& o : options.env) {
    const std::string name = o.substr(0, o.find('='));
    std::erase_if(overrides, [&](const auto& p) { return p.first == name; });
    overrides.emplace_back(name, o.back() == '=' ? std::string() : o);
  }
  std::vector<std::string> env_strings;
  for (char** e = environ; e && *e; ++e) {
    const std::string entry(*e);
    const std::string name = entry.substr(0, entry.find('='));
    const bool overridden = std::any_of(overrides.begin(), overrides.end(),
                                        [&](const auto& p) { return p.first == name; });
    if (!overridden) env_strings.push_back(entry);
  }
  for (const auto& [name, entry] : overrides) {
    if (!entry.empty()) env_strings.push_back(entry);
  }
  std::vector<char*> envp;
  for (auto& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);

  int out[2];
  int err[2] = {-1, -1};
  if (pipe2(out, O_CLOEXEC) != 0) Fail("pipe: {}", std::strerror(errno));
  if (options.split_stderr && pipe2(err, O_CLOEXEC) != 0) Fail("pipe: {}", std::strerror(errno));
  const pid_t pid = fork();
  if (pid < 0) Fail("fork: {}", std::strerror(errno));
  if (pid == 0)
    ExecChild(argv, options, out[1], options.split_stderr ? err[1] : out[1], envp.data());
  close(out[1]);
  if (options.split_stderr) close(err[1]);

  RunResult result;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(options.timeout_s);
  bool timed_out = false;
  char buffer[65536];
  pollfd pfds[2] = {{out[0], POLLIN, 0}, {err[0], POLLIN, 0}};
  int open_fds = options.split_stderr ? 2 : 1;
  while (open_fds > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now())
                          .count();
    if (left <= 0) {
      timed_out = true;
      kill(pid, SIGKILL);
      break;
    }
    const int ready =
        poll(pfds, options.split_stderr ? 2 : 1, static_cast<int>(std::min<long long>(left, 1000)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    for (int k = 0; k < 2; ++k) {
      if (pfds[k].fd < 0 || !(pfds[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      const ssize_t n = read(pfds[k].fd, buffer, sizeof(buffer));
      if (n <= 0) {
        close(pfds[k].fd);
        pfds[k].fd = -1;
        --open_fds;
        continue;
      }
      (k == 0 ? result.output : result.error_output).append(buffer, static_cast<size_t>(n));
    }
  }
  for (auto& p : pfds) {
    if (p.fd >= 0) close(p.fd);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!timed_out && WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
  if (timed_out) result.output += "\n(killed after " + std::to_string(options.timeout_s) + " s)";
  return result;
}

bool UserCanTraverse(const OsUser& user, const std::filesystem::path& dir) {
  const pid_t pid = fork();
  if (pid < 0) return false;
  if (pid == 0) {
    if (getuid() == 0) {
      if (setgroups(0, nullptr) != 0 || setgid(user.gid) != 0 || setuid(user.uid) != 0) _exit(2);
    }
    _exit(access(dir.c_str(), X_OK) == 0 ? 0 : 1);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

}  // namespace geolift
