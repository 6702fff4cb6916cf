// A program run as a child process by a test, its stdout and stderr kept in files: started at
// construction, stopped (SIGTERM, then SIGKILL) when the object goes, and dying with the test if
// the test crashes.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

#include "tests/support/pg_test.h"

namespace geolift::testing {

class ChildProcess {
 public:
  // Runs argv (argv[0] a full path) with our environment plus `env` ("NAME=value"); throws
  // std::runtime_error when it cannot fork.
  explicit ChildProcess(const std::vector<std::string>& argv,
                        const std::vector<std::string>& env = {});
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }  // -1 once it has ended
  // Whether the child still runs (false once it exited or was killed).
  bool Alive();
  // Sends `signal` (SIGSTOP, SIGKILL, ...) while it runs.
  void Signal(int signal);
  // Waits up to `timeout_s` for it to end; the exit code, -signal when a signal ended it, or
  // kStillRunning.
  int Wait(int timeout_s);
  // SIGTERM and wait (SIGKILL after `timeout_s`); the exit code, or -signal when it was killed.
  int Stop(int timeout_s = 30);
  std::string Log() const;     // stderr so far
  std::string Output() const;  // stdout so far

  static constexpr int kStillRunning = -1000;

 private:
  TempDir dir_;
  pid_t pid_ = -1;
  int exit_status_ = 0;
};

}  // namespace geolift::testing
