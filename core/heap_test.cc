#include "core/heap.h"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

namespace geolift {
namespace {

bool KernelOffersHugePages() {
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string modes;
  std::getline(in, modes);
  return !modes.empty() && modes.find("[never]") == std::string::npos;
}

long MinorFaults() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_minflt;
}

TEST(Heap, FreshHeapMemoryFaultsInHugePages) {
  if (!KernelOffersHugePages()) GTEST_SKIP() << "transparent huge pages are off on this kernel";
  ASSERT_TRUE(UseHugePageHeap());
  // 48 MB in 2 MB blocks, each written through: 12,288 faults of 4 kB pages, 24 of huge ones.
  constexpr size_t kBlock = size_t{2} << 20, kBlocks = 24;
  const long before = MinorFaults();
  std::vector<char*> blocks;
  for (size_t i = 0; i < kBlocks; ++i) {
    blocks.push_back(static_cast<char*>(std::malloc(kBlock)));
    ASSERT_NE(blocks.back(), nullptr);
    std::memset(blocks.back(), static_cast<int>(i + 1), kBlock);
  }
  const long faults = MinorFaults() - before;
  long sum = 0;
  for (char* b : blocks) {
    sum += b[kBlock - 1];
    std::free(b);
  }
  EXPECT_EQ(sum, kBlocks * (kBlocks + 1) / 2);
  EXPECT_LT(faults, static_cast<long>(kBlocks * kBlock / 4096 / 8)) << faults << " faults";
}

TEST(Heap, TheChildsTunablesKeepTheInheritedOnesLast) {
  const char* saved = std::getenv("GLIBC_TUNABLES");
  const std::string saved_value = saved ? saved : "";
  unsetenv("GLIBC_TUNABLES");
  std::string env = HugePageMallocTunablesEnv();
  EXPECT_EQ(env.rfind("GLIBC_TUNABLES=glibc.malloc.hugetlb=1:", 0), 0u) << env;
  EXPECT_NE(env.find("glibc.malloc.mmap_threshold=33554432"), std::string::npos) << env;
  setenv("GLIBC_TUNABLES", "glibc.malloc.hugetlb=0", 1);
  env = HugePageMallocTunablesEnv();
  EXPECT_EQ(env.substr(env.size() - std::strlen(":glibc.malloc.hugetlb=0")),
            ":glibc.malloc.hugetlb=0");
  // The user's malloc settings are theirs: this process keeps them too.
  EXPECT_FALSE(UseHugePageHeap());
  if (saved)
    setenv("GLIBC_TUNABLES", saved_value.c_str(), 1);
  else
    unsetenv("GLIBC_TUNABLES");
}

}  // namespace
}  // namespace geolift
