// Errors a request handler raises, and how they reach the client: JSON problem details (RFC 7807,
// application/problem+json) with the status that fits: 400 a bad request, 404 an unknown thing,
// 413 too large, 503 while the database is away.
#pragma once

#include <fmt/format.h>

#include <string>

#include "core/error.h"

namespace httplib {
struct Response;
}  // namespace httplib

namespace geolift::serve {

class HttpError : public Error {
 public:
  HttpError(int status, std::string title, const std::string& detail)
      : Error(detail), status_(status), title_(std::move(title)) {}
  int status() const { return status_; }
  const std::string& title() const { return title_; }

 private:
  int status_;
  std::string title_;
};

template <typename... Args>
[[noreturn]] void FailBadRequest(fmt::format_string<Args...> format, Args&&... args) {
  throw HttpError(400, "Bad Request", fmt::format(format, std::forward<Args>(args)...));
}
template <typename... Args>
[[noreturn]] void FailNotFound(fmt::format_string<Args...> format, Args&&... args) {
  throw HttpError(404, "Not Found", fmt::format(format, std::forward<Args>(args)...));
}
template <typename... Args>
[[noreturn]] void FailTooLarge(fmt::format_string<Args...> format, Args&&... args) {
  throw HttpError(413, "Payload Too Large", fmt::format(format, std::forward<Args>(args)...));
}
template <typename... Args>
[[noreturn]] void FailUnavailable(fmt::format_string<Args...> format, Args&&... args) {
  throw HttpError(503, "Service Unavailable", fmt::format(format, std::forward<Args>(args)...));
}

// Writes a problem-details body: {"type": "about:blank", "title", "status", "detail", "instance"}.
void WriteProblem(httplib::Response& res, int status, const std::string& title,
                  const std::string& detail, const std::string& instance);

}  // namespace geolift::serve
