#include "core/process.h"

#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <pwd.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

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
                            int out_fd) {
  dup2(out_fd, STDOUT_FILENO);
  dup2(out_fd, STDERR_FILENO);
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
  execv(args[0], args.data());
  const char msg[] = "geolift: exec failed\n";
  (void)!write(STDERR_FILENO, msg, sizeof(msg) - 1);
  _exit(127);
}

}  // namespace

RunResult RunProcess(const std::vector<std::string>& argv, const RunOptions& options) {
  if (argv.empty()) Fail("RunProcess: no program given");
  if (access(argv[0].c_str(), X_OK) != 0) Fail("{}: not found or not executable", argv[0]);
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) Fail("pipe: {}", std::strerror(errno));
  const pid_t pid = fork();
  if (pid < 0) Fail("fork: {}", std::strerror(errno));
  if (pid == 0) ExecChild(argv, options, fds[1]);
  close(fds[1]);

  RunResult result;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(options.timeout_s);
  bool timed_out = false;
  char buffer[4096];
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now())
                          .count();
    if (left <= 0) {
      timed_out = true;
      kill(pid, SIGKILL);
      break;
    }
    pollfd pfd{fds[0], POLLIN, 0};
    const int ready = poll(&pfd, 1, static_cast<int>(std::min<long long>(left, 1000)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    const ssize_t n = read(fds[0], buffer, sizeof(buffer));
    if (n <= 0) break;
    result.output.append(buffer, static_cast<size_t>(n));
  }
  close(fds[0]);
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
