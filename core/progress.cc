#include "core/progress.h"

#include <fmt/format.h>

#include <cstdio>

#include "core/log.h"

namespace geolift {

Progress::Progress(std::string what, uint64_t total, std::string unit)
    : what_(std::move(what)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(ShowProgress()),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

Progress::~Progress() { Finish(); }

void Progress::Set(uint64_t done) {
  done_ = done;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ < std::chrono::milliseconds(200)) return;
  last_draw_ = now;
  Draw();
}

void Progress::Draw() {
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed_s > 0 ? done_ / elapsed_s : 0.0;
  std::string line;
  if (total_ > 0) {
    const double fraction = std::min(1.0, static_cast<double>(done_) / total_);
    const int width = 24;
    const int filled = static_cast<int>(fraction * width);
    const double left_s = rate > 0 ? (total_ - std::min(done_, total_)) / rate : 0.0;
    line = fmt::format("\r{} [{}{}] {}/{} {} ({:.0f}/s, {:.0f}s left)  ", what_,
                       std::string(filled, '#'), std::string(width - filled, '.'), done_, total_,
                       unit_, rate, left_s);
  } else {
    line = fmt::format("\r{} {} {} ({:.0f}/s)  ", what_, done_, unit_, rate);
  }
  std::fputs(line.c_str(), stderr);
  std::fflush(stderr);
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (enabled_) {
    std::fputs("\r\033[K", stderr);
    std::fflush(stderr);
  }
}

}  // namespace geolift
