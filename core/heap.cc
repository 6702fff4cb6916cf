#include "core/heap.h"

#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>

namespace geolift {
namespace {

constexpr size_t kHugePageBytes = size_t{2} << 20;
constexpr int kMmapThresholdBytes = 32 << 20;  // glibc's largest
constexpr int kTopPadBytes = 64 << 20;         // each later growth of the heap

const char* InheritedTunables() {
  const char* t = std::getenv("GLIBC_TUNABLES");
  return t ? t : "";
}

}  // namespace

bool UseHugePageHeap(size_t reserve_bytes) {
  if (std::strstr(InheritedTunables(), "glibc.malloc.")) return false;  // the user's choice
  mallopt(M_MMAP_THRESHOLD, kMmapThresholdBytes);
  mallopt(M_TRIM_THRESHOLD, static_cast<int>(reserve_bytes * 2));
  // One growth of the heap by the whole reservation: a block of a few megabytes (more than the
  // heap has free this early, less than the mmap threshold) with the reservation as top pad.
  mallopt(M_TOP_PAD, static_cast<int>(reserve_bytes));
  const uintptr_t before = reinterpret_cast<uintptr_t>(sbrk(0));
  void* volatile probe = std::malloc(size_t{4} << 20);  // volatile: the call must happen
  const uintptr_t after = reinterpret_cast<uintptr_t>(sbrk(0));
  std::free(probe);
  mallopt(M_TOP_PAD, kTopPadBytes);
  if (probe == nullptr || before == uintptr_t(-1) || after <= before) return false;
  const uintptr_t begin = (before + kHugePageBytes - 1) & ~(kHugePageBytes - 1);
  if (after <= begin + kHugePageBytes) return false;
  return madvise(reinterpret_cast<void*>(begin), after - begin, MADV_HUGEPAGE) == 0;
}

std::string HugePageMallocTunablesEnv() {
  std::string env = "GLIBC_TUNABLES=glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=" +
                    std::to_string(kMmapThresholdBytes) +
                    ":glibc.malloc.top_pad=" + std::to_string(kTopPadBytes / 2) +
                    ":glibc.malloc.trim_threshold=" + std::to_string(kTopPadBytes * 4);
  const std::string inherited = InheritedTunables();
  if (!inherited.empty()) env += ":" + inherited;
  return env;
}

}  // namespace geolift
