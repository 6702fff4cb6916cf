// Logging to stderr through spdlog; `--quiet` keeps only warnings and errors.
#pragma once

#include <spdlog/spdlog.h>

namespace geolift {

enum class Verbosity { kQuiet, kNormal, kVerbose };

// Sets up the process-wide logger (stderr, "geolift: " prefix). Call once at start-up.
void InitLogging(Verbosity verbosity);
Verbosity CurrentVerbosity();

// True when stderr is a terminal and the user did not ask for quiet: progress bars are drawn only
// then.
bool ShowProgress();

}  // namespace geolift
