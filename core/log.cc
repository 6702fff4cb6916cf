#include "core/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <unistd.h>

#include <atomic>

namespace geolift {
namespace {
std::atomic<Verbosity> g_verbosity{Verbosity::kNormal};
}

void InitLogging(Verbosity verbosity) {
  g_verbosity = verbosity;
  auto logger = spdlog::stderr_color_mt("geolift");
  logger->set_pattern("%^%l%$: %v");
  switch (verbosity) {
    case Verbosity::kQuiet:
      logger->set_level(spdlog::level::warn);
      break;
    case Verbosity::kNormal:
      logger->set_level(spdlog::level::info);
      break;
    case Verbosity::kVerbose:
      logger->set_level(spdlog::level::debug);
      break;
  }
  spdlog::set_default_logger(logger);
}

Verbosity CurrentVerbosity() { return g_verbosity; }

bool ShowProgress() { return g_verbosity != Verbosity::kQuiet && isatty(STDERR_FILENO) == 1; }

}  // namespace geolift
