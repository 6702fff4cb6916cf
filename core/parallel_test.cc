#include "core/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

namespace geolift {
namespace {

TEST(ParallelFor, CallsEveryIndexOnceOnSeveralThreads) {
  for (size_t n : {size_t{0}, size_t{1}, size_t{15}, size_t{16}, size_t{17}, size_t{1000}}) {
    std::vector<std::atomic<int>> calls(n);
    std::mutex mutex;
    std::set<std::thread::id> threads;
    ParallelFor(
        n,
        [&](size_t i) {
          ++calls[i];
          std::lock_guard lock(mutex);
          threads.insert(std::this_thread::get_id());
        },
        /*max_threads=*/4, /*chunk=*/4);
    for (size_t i = 0; i < n; ++i) EXPECT_EQ(calls[i], 1) << "n " << n << " index " << i;
    if (n <= 4) {
      EXPECT_LE(threads.size(), 1u) << "a loop of one chunk runs on the caller";
    }
  }
}

TEST(ParallelFor, RethrowsTheFirstExceptionAfterEveryThreadStopped) {
  std::atomic<int> running{0};
  EXPECT_THROW(ParallelFor(
                   10000,
                   [&](size_t i) {
                     ++running;
                     if (i == 5000) throw std::runtime_error("item 5000");
                     --running;
                   },
                   4, 8),
               std::runtime_error);
  EXPECT_EQ(running, 1) << "only the throwing call is left unfinished, and no call runs on";
}

}  // namespace
}  // namespace geolift
