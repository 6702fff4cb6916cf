// `geolift serve --port 0` as a child process on a test database, for tests that talk to it over
// loopback with real clients; and a plain HTTP GET through curl.
#pragma once

#include <sys/types.h>

#include <map>
#include <string>
#include <vector>

#include "tests/support/pg_test.h"

namespace geolift::testing {

class ServeProcess {
 public:
  // Starts `geolift --db URL serve --port 0 [extra_args]` and waits (up to 120 s) for the line
  // that names its port; throws std::runtime_error when it does not come.
  explicit ServeProcess(const TestDatabase& db, const std::vector<std::string>& extra_args = {});
  // SIGTERM, then SIGKILL if it has not stopped within 10 s.
  ~ServeProcess();
  ServeProcess(const ServeProcess&) = delete;
  ServeProcess& operator=(const ServeProcess&) = delete;

  int port() const { return port_; }
  std::string url() const;  // "http://127.0.0.1:PORT"

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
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
