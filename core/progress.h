// Progress of long work on stderr: done/total, rate, time left. On a terminal, a bar redrawn in
// place; otherwise (a batch log) a plain log line every $GEOLIFT_PROGRESS_SECONDS (default 10; none
// for work that ends sooner) and one when it ends. Silent with --quiet.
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
  enum class Mode { kOff, kBar, kLines };
  void Draw();
  void LogLine();
  // "12/40 features (30%, 85/s, 0 s left)" or "12 features (85/s)".
  std::string Status() const;
  double ElapsedSeconds() const;

  std::string what_;
  std::string unit_;
  uint64_t total_;
  uint64_t done_ = 0;
  Mode mode_;
  bool finished_ = false;
  bool logged_ = false;
  std::chrono::steady_clock::duration line_interval_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace geolift
