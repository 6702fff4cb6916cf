// Errors: one exception type for bad input and failed operations, caught once in the CLI.
#pragma once

#include <fmt/format.h>

#include <stdexcept>
#include <string>

namespace geolift {

// What went wrong, in words a user can act on: the file, the record and the reason.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A command line that cannot be acted on (unknown flag value, missing argument). Exit code 2.
class UsageError : public Error {
 public:
  using Error::Error;
};

template <typename... Args>
[[noreturn]] void Fail(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

template <typename... Args>
[[noreturn]] void FailUsage(fmt::format_string<Args...> format, Args&&... args) {
  throw UsageError(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace geolift
