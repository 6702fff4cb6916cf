// A parallel loop over independent items, on std::thread (the lift links no TBB): for work whose
// items share nothing but read-only input and write only their own slot of the output.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace geolift {

// Calls fn(i) once for every i in [0, n), on up to `max_threads` threads (0: one per core), which
// take chunks of `chunk` consecutive indices in turn. Returns when all calls have; the first
// exception a call throws is rethrown here (the other threads stop taking chunks). Small loops run
// on the calling thread alone.
template <typename Fn>
void ParallelFor(size_t n, Fn&& fn, unsigned max_threads = 0, size_t chunk = 16) {
  unsigned threads = max_threads ? max_threads : std::max(1u, std::thread::hardware_concurrency());
  threads = static_cast<unsigned>(std::min<size_t>(threads, (n + chunk - 1) / chunk));
  if (threads <= 1) {
    for (size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&] {
    while (!failed.load(std::memory_order_relaxed)) {
      const size_t begin = next.fetch_add(chunk);
      if (begin >= n) return;
      try {
        for (size_t i = begin; i < std::min(n, begin + chunk); ++i) fn(i);
      } catch (...) {
        std::lock_guard lock(error_mutex);
        if (!error) error = std::current_exception();
        failed = true;
      }
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace geolift
