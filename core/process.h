// Running helper programs (initdb, pg_ctl) with their output captured, optionally as another OS
// user.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace geolift {

struct OsUser {
  std::string name;
  uid_t uid = 0;
  gid_t gid = 0;
  std::filesystem::path home;
};

// Looks up a user by name; nullopt when there is no such user.
std::optional<OsUser> FindOsUser(const std::string& name);
OsUser CurrentOsUser();

struct RunOptions {
  std::optional<OsUser> as_user;   // drop to this user in the child (needs root)
  std::filesystem::path work_dir;  // empty: inherit
  int timeout_s = 120;             // the child is killed after this long
  // Extra environment variables, "NAME=value" (added to, or replacing, ours); "NAME=" removes NAME.
  std::vector<std::string> env;
  // Keep stderr apart in RunResult::error_output instead of mixing it into output.
  bool split_stderr = false;
};

struct RunResult {
  int exit_code = -1;        // -1 when killed by a signal or the timeout
  std::string output;        // stdout (and stderr unless split_stderr)
  std::string error_output;  // stderr with split_stderr
};

// Runs argv[0] (a full path) with the given arguments. Throws Error only when the program cannot be
// started at all; a non-zero exit is reported in the result for the caller to explain.
RunResult RunProcess(const std::vector<std::string>& argv, const RunOptions& options = {});

// True when `user` may traverse (search) every directory from / down to `dir`.
bool UserCanTraverse(const OsUser& user, const std::filesystem::path& dir);

}  // namespace geolift
