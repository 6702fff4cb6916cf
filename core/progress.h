// A progress line on stderr for long work: done/total, rate, time left. Silent when not a terminal.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace geolift {

class Progress {
 public:
  // `total` may be 0 when unknown; `unit` names what is counted ("points", "features").
  Progress(std::string what, uint64_t total, std::string unit);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void Add(uint64_t n) { Set(done_ + n); }
  void Set(uint64_t done);
  // Clears the line. Called by the destructor too.
  void Finish();

 private:
  void Draw();

  std::string what_;
  std::string unit_;
  uint64_t total_;
  uint64_t done_ = 0;
  bool enabled_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace geolift
