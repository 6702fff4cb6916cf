// `geolift serve` as a child process for tests of the server over real sockets: started with
// --port 0 against a database URL, its port read from the line it prints when it listens, stopped
// (SIGTERM, then SIGKILL) when the object goes.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "tests/support/child_process.h"
#include "tests/support/pg_test.h"

namespace geolift::testing {

class ServeProcess {
 public:
  // Runs `geolift --db URL serve --port 0 ARGS...`; throws std::runtime_error (with the server's
  // stderr) when it exits or prints no listening line within `start_timeout_s`.
  ServeProcess(const std::string& db_url, const std::vector<std::string>& args = {},
               const std::vector<std::string>& env = {}, int start_timeout_s = 120);
  // The same against a test database (its URL), with `args` after --port 0.
  explicit ServeProcess(const TestDatabase& db, const std::vector<std::string>& args = {})
      : ServeProcess(db.url(), args) {}
  ~ServeProcess();
  ServeProcess(const ServeProcess&) = delete;
  ServeProcess& operator=(const ServeProcess&) = delete;

  int port() const { return port_; }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port_); }
  pid_t pid() const { return child_.pid(); }
  // Whether the child still runs (false once it exited or was killed).
  bool Alive() { return child_.Alive(); }
  // SIGTERM and wait (SIGKILL after `timeout_s`); the exit code, or -signal when it was killed.
  int Stop(int timeout_s = 30) { return child_.Stop(timeout_s); }
  // What it wrote on stderr so far (spdlog's log), for failure messages.
  std::string Log() const { return child_.Log(); }
  // What it wrote on stdout so far.
  std::string Output() const { return child_.Output(); }

 private:
  ChildProcess child_;
  int port_ = 0;
};

struct HttpReply {
  int status = 0;
  std::map<std::string, std::string> headers;  // names in lower case
  std::string body;
  std::string Header(const std::string& lower_case_name) const;
};
// GET `url` with curl (no URL globbing); status -1 when curl could not connect.
HttpReply HttpGet(const std::string& url);

}  // namespace geolift::testing
