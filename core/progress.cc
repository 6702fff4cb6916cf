#include "core/progress.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "core/log.h"

namespace geolift {

namespace {

// $GEOLIFT_PROGRESS_SECONDS when it is a number >= 0, else 10 s.
std::chrono::steady_clock::duration LineInterval() {
  double seconds = 10;
  if (const char* text = std::getenv("GEOLIFT_PROGRESS_SECONDS")) {
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    if (end != text && *end == '\0' && std::isfinite(value) && value >= 0) seconds = value;
  }
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(seconds));
}

// Not a terminal, and not --quiet: a batch log, which gets a line now and then.
bool LogProgressLines() {
  return CurrentVerbosity() != Verbosity::kQuiet && isatty(STDERR_FILENO) != 1;
}

}  // namespace

Progress::Progress(std::string what, uint64_t total, std::string unit)
    : what_(std::move(what)),
      unit_(std::move(unit)),
      total_(total),
      mode_(ShowProgress()       ? Mode::kBar
            : LogProgressLines() ? Mode::kLines
                                 : Mode::kOff),
      line_interval_(LineInterval()),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

Progress::~Progress() { Finish(); }

void Progress::Set(uint64_t done) {
  done_ = done;
  if (mode_ == Mode::kOff) return;
  const auto now = std::chrono::steady_clock::now();
  const auto interval = mode_ == Mode::kBar ? std::chrono::milliseconds(200) : line_interval_;
  if (now - last_draw_ < interval) return;
  last_draw_ = now;
  if (mode_ == Mode::kBar) {
    Draw();
  } else {
    LogLine();
  }
}

double Progress::ElapsedSeconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

std::string Progress::Status() const {
  const double elapsed_s = ElapsedSeconds();
  const double rate = elapsed_s > 0 ? done_ / elapsed_s : 0.0;
  if (total_ == 0) return fmt::format("{} {} ({:.0f}/s)", done_, unit_, rate);
  const double fraction = std::min(1.0, static_cast<double>(done_) / total_);
  const double left_s = rate > 0 ? (total_ - std::min(done_, total_)) / rate : 0.0;
  return fmt::format("{}/{} {} ({:.0f}%, {:.0f}/s, {:.0f} s left)", done_, total_, unit_,
                     100 * fraction, rate, left_s);
}

void Progress::Draw() {
  std::string line;
  if (total_ > 0) {
    const double fraction = std::min(1.0, static_cast<double>(done_) / total_);
    const int width = 24;
    const int filled = static_cast<int>(fraction * width);
    line = fmt::format("\r{} [{}{}] {}  ", what_, std::string(filled, '#'),
                       std::string(width - filled, '.'), Status());
  } else {
    line = fmt::format("\r{} {}  ", what_, Status());
  }
  std::fputs(line.c_str(), stderr);
  std::fflush(stderr);
}

void Progress::LogLine() {
  logged_ = true;
  spdlog::info("{}: {}", what_, Status());
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (mode_ == Mode::kBar) {
    std::fputs("\r\033[K", stderr);
    std::fflush(stderr);
  } else if (mode_ == Mode::kLines && logged_) {
    spdlog::info("{}: {} {} in {:.0f} s", what_, done_, unit_, ElapsedSeconds());
  }
}

}  // namespace geolift
