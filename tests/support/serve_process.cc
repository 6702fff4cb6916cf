#include "tests/support/serve_process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <regex>
#include <stdexcept>
#include <thread>

#include "core/process.h"

namespace geolift::testing {

ServeProcess::ServeProcess(const TestDatabase& db, const std::vector<std::string>& extra_args) {
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error("pipe failed");
  std::vector<std::string> args = {"geolift", "--db", db.url(), "serve", "--port", "0"};
  args.insert(args.end(), extra_args.begin(), extra_args.end());
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const std::string binary = GeoliftBinary().string();
  pid_ = fork();
  if (pid_ < 0) throw std::runtime_error("fork failed");
  if (pid_ == 0) {
    dup2(fds[1], STDOUT_FILENO);
    execv(binary.c_str(), argv.data());
    _exit(127);
  }
  close(fds[1]);
  stdout_fd_ = fds[0];
  // The first line: "geolift serve: listening on http://127.0.0.1:PORT/ (...)".
  std::string line;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (line.find('\n') == std::string::npos && std::chrono::steady_clock::now() < deadline) {
    pollfd p{stdout_fd_, POLLIN, 0};
    if (poll(&p, 1, 1000) <= 0) continue;
    char buffer[512];
    const ssize_t n = read(stdout_fd_, buffer, sizeof buffer);
    if (n <= 0) break;  // the server ended
    line.append(buffer, static_cast<size_t>(n));
  }
  std::smatch m;
  if (!std::regex_search(line, m, std::regex(R"(listening on http://127\.0\.0\.1:(\d+)/)"))) {
    throw std::runtime_error("geolift serve did not say where it listens; it printed: " + line);
  }
  port_ = std::stoi(m[1]);
}

ServeProcess::~ServeProcess() {
  if (pid_ > 0) {
    kill(pid_, SIGTERM);
    int status = 0;
    bool ended = false;
    for (int i = 0; i < 200 && !ended; ++i) {
      ended = waitpid(pid_, &status, WNOHANG) == pid_;
      if (!ended) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    if (!ended) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
    }
  }
  if (stdout_fd_ >= 0) close(stdout_fd_);
}

std::string ServeProcess::url() const { return "http://127.0.0.1:" + std::to_string(port_); }

std::string HttpReply::Header(const std::string& lower_case_name) const {
  const auto it = headers.find(lower_case_name);
  return it == headers.end() ? "" : it->second;
}

HttpReply HttpGet(const std::string& url) {
  RunOptions options;
  options.split_stderr = true;
  options.timeout_s = 60;
  const RunResult r =
      RunProcess({"/usr/bin/curl", "-s", "-S", "-g", "-i", "--max-time", "30", url}, options);
  HttpReply reply;
  if (r.exit_code != 0) {
    reply.status = -1;
    reply.body = r.error_output;
    return reply;
  }
  const size_t end = r.output.find("\r\n\r\n");
  const std::string head = r.output.substr(0, end);
  reply.body = end == std::string::npos ? "" : r.output.substr(end + 4);
  size_t line_start = 0;
  bool first = true;
  while (line_start < head.size()) {
    size_t line_end = head.find("\r\n", line_start);
    if (line_end == std::string::npos) line_end = head.size();
    const std::string line = head.substr(line_start, line_end - line_start);
    line_start = line_end + 2;
    if (first) {
      first = false;
      const size_t space = line.find(' ');
      if (space != std::string::npos) reply.status = std::stoi(line.substr(space + 1, 3));
      continue;
    }
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string name = line.substr(0, colon);
    for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    size_t value = colon + 1;
    while (value < line.size() && line[value] == ' ') ++value;
    reply.headers[name] = line.substr(value);
  }
  return reply;
}

}  // namespace geolift::testing
