#include "core/heap.h"

#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>

namespace geolift {
namespace {

constexpr size_t kHugePageBytes = size_t{2} << 20;
constexpr int kMmapThresholdBytes = 32 << 20;  // glibc's largest
constexpr int kTopPadBytes = 64 << 20;         // each later growth of the heap
constexpr int kDefaultMmapMax = 65536;         // glibc's
constexpr size_t kMinReserveBytes = size_t{256} << 20;
constexpr size_t kMaxReserveBytes = size_t{16} << 30;

const char* InheritedTunables() {
  const char* t = std::getenv("GLIBC_TUNABLES");
  return t ? t : "";
}

}  // namespace

bool UseHugePageHeap(size_t reserve_bytes) {
  if (std::strstr(InheritedTunables(), "glibc.malloc.")) return false;  // the user's choice
  if (reserve_bytes == 0) {
    const long pages = sysconf(_SC_PHYS_PAGES), page_bytes = sysconf(_SC_PAGESIZE);
    const size_t physical = pages > 0 && page_bytes > 0 ? size_t(pages) * size_t(page_bytes) : 0;
    reserve_bytes = std::clamp(physical / 2, kMinReserveBytes, kMaxReserveBytes);
  }
  mallopt(M_MMAP_THRESHOLD, kMmapThresholdBytes);
  mallopt(M_TRIM_THRESHOLD, -1);  // never trimmed: the reservation stays, and its pages are reused
  mallopt(M_TOP_PAD, kTopPadBytes);
  // One growth of the heap by the whole reservation: a block of that size from the heap (mmap off
  // for it), freed at once; where the system refuses that much, half as much, and so on.
  mallopt(M_MMAP_MAX, 0);
  const uintptr_t before = reinterpret_cast<uintptr_t>(sbrk(0));
  void* volatile probe = nullptr;  // volatile: the calls must happen
  for (size_t r = reserve_bytes; probe == nullptr && r >= kMinReserveBytes; r /= 2)
    probe = std::malloc(r);
  const uintptr_t after = reinterpret_cast<uintptr_t>(sbrk(0));
  std::free(probe);
  mallopt(M_MMAP_MAX, kDefaultMmapMax);
  if (probe == nullptr || before == uintptr_t(-1) || after <= before) return false;
  const uintptr_t begin = (before + kHugePageBytes - 1) & ~(kHugePageBytes - 1);
  if (after <= begin + kHugePageBytes) return false;
  return madvise(reinterpret_cast<void*>(begin), after - begin, MADV_HUGEPAGE) == 0;
}

std::string HugePageMallocTunablesEnv() {
  std::string env = "GLIBC_TUNABLES=glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=" +
                    std::to_string(kMmapThresholdBytes) +
                    ":glibc.malloc.top_pad=" + std::to_string(kTopPadBytes / 2) +
                    ":glibc.malloc.trim_threshold=" + std::to_string(size_t{kTopPadBytes} * 4);
  const std::string inherited = InheritedTunables();
  if (!inherited.empty()) env += ":" + inherited;
  return env;
}

}  // namespace geolift
