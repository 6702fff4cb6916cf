#include "tests/support/serve_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <iterator>
#include <regex>
#include <stdexcept>
#include <thread>

extern char** environ;

#include "core/process.h"

namespace geolift::testing {
namespace {

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Our environment with `extra` ("NAME=value") added or replacing, built before fork.
std::vector<std::string> ChildEnvironment(const std::vector<std::string>& extra) {
  std::vector<std::string> env;
  auto name_of = [](const std::string& entry) { return entry.substr(0, entry.find('=')); };
  for (char** e = environ; *e; ++e) {
    const std::string entry = *e;
    bool replaced = false;
    for (const auto& x : extra) replaced |= name_of(x) == name_of(entry);
    if (!replaced) env.push_back(entry);
  }
  env.insert(env.end(), extra.begin(), extra.end());
  return env;
}

std::vector<char*> Pointers(std::vector<std::string>& strings) {
  std::vector<char*> out;
  for (auto& s : strings) out.push_back(s.data());
  out.push_back(nullptr);
  return out;
}

std::vector<std::string> ServeArgv(const std::string& db_url,
                                   const std::vector<std::string>& args) {
  std::vector<std::string> argv = {
      GeoliftBinary().string(), "--db", db_url, "serve", "--port", "0"};
  argv.insert(argv.end(), args.begin(), args.end());
  return argv;
}

}  // namespace

ChildProcess::ChildProcess(const std::vector<std::string>& argv_in,
                           const std::vector<std::string>& env) {
  std::vector<std::string> argv = argv_in;
  std::vector<std::string> envp = ChildEnvironment(env);
  std::vector<char*> argv_p = Pointers(argv);
  std::vector<char*> envp_p = Pointers(envp);
  const std::string out_path = (dir_ / "stdout").string();
  const std::string err_path = (dir_ / "stderr").string();
  pid_ = fork();
  if (pid_ < 0) throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
  if (pid_ == 0) {
    // The child must not outlive a test that crashed.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    const int out = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (out < 0 || err < 0) _exit(126);
    dup2(out, 1);
    dup2(err, 2);
    execve(argv_p[0], argv_p.data(), envp_p.data());
    _exit(127);
  }
}

ChildProcess::~ChildProcess() { Stop(); }

bool ChildProcess::Alive() {
  if (pid_ <= 0) return false;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) {
    exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
    pid_ = -1;
    return false;
  }
  return true;
}

void ChildProcess::Signal(int signal) {
  if (Alive()) kill(pid_, signal);
}

int ChildProcess::Wait(int timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  while (Alive()) {
    if (std::chrono::steady_clock::now() > deadline) return kStillRunning;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return exit_status_;
}

int ChildProcess::Stop(int timeout_s) {
  if (!Alive()) return exit_status_;
  kill(pid_, SIGTERM);
  if (Wait(timeout_s) == kStillRunning) {
    kill(pid_, SIGKILL);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    exit_status_ = -SIGKILL;
  }
  return exit_status_;
}

std::string ChildProcess::Log() const { return ReadAll(dir_ / "stderr"); }
std::string ChildProcess::Output() const { return ReadAll(dir_ / "stdout"); }

ServeProcess::ServeProcess(const std::string& db_url, const std::vector<std::string>& args,
                           const std::vector<std::string>& env, int start_timeout_s)
    : child_(ServeArgv(db_url, args), env) {
  const std::regex listening(R"(listening on http://[^ ]*:(\d+)/)");
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(start_timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    std::smatch m;
    const std::string out = Output();
    if (std::regex_search(out, m, listening)) {
      port_ = std::stoi(m[1]);
      return;
    }
    if (!Alive()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const std::string why = Alive() ? "printed no listening line in time" : "exited";
  Stop(5);
  throw std::runtime_error("geolift serve " + why + ":\n" + Output() + Log());
}

ServeProcess::~ServeProcess() { Stop(); }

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
