// The process heap on large pages. On the virtual machines this runs on a page fault costs
// microseconds (the campus lift touches 30 MB of fresh heap: 9,000 faults, a third of its CPU time)
// and TLB misses cost a page walk through two sets of tables. Backing the heap by transparent huge
// pages (2 MB) where the kernel offers them takes both away.
#pragma once

#include <cstddef>
#include <string>

namespace geolift {

// For this process: glibc malloc serves blocks up to 32 MB from the heap (not from a mapping of
// their own, faulted in page by page and unmapped on free), keeps what is freed, and the heap is
// grown once by `reserve_bytes` of address space (not memory: pages exist when first written)
// which is advised to the kernel as huge-page memory. Call first thing in main, before any thread
// starts. Returns whether the reservation was made (it is not when GLIBC_TUNABLES already sets
// glibc's malloc, when the heap cannot grow, or the kernel refuses the advice); either way the
// program behaves the same, only slower.
bool UseHugePageHeap(size_t reserve_bytes = size_t{256} << 20);

// The same for a child process (the database server), which glibc reads from its environment:
// "GLIBC_TUNABLES=..." with huge pages for malloc's memory and the same thresholds, followed by
// whatever GLIBC_TUNABLES this process has (its settings win).
std::string HugePageMallocTunablesEnv();

}  // namespace geolift
