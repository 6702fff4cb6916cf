// The process heap on large pages. On the virtual machines this runs on a page fault costs
// microseconds (the campus lift touches 30 MB of fresh heap: 9,000 faults, a third of its CPU time)
// and TLB misses cost a page walk through two sets of tables. Backing the heap by transparent huge
// pages (2 MB) where the kernel offers them takes both away.
#pragma once

#include <cstddef>
#include <string>

namespace geolift {

// For this process: glibc malloc serves blocks up to 32 MB from the heap (not from a mapping of
// their own, faulted in page by page and unmapped on free) and never gives the heap back, and the
// heap is grown once by `reserve_bytes` (0: half the machine's memory, at least 256 MB and at most
// 16 GB; less where the system refuses that much) of address space, not of memory: its pages
// exist once written. The kernel is advised to back that range by huge pages. Call first thing in
// main, before any thread starts. Returns whether the reservation was made (it is not when
// GLIBC_TUNABLES already sets glibc's malloc, when the heap cannot grow, or the kernel refuses the
// advice); either way the program behaves the same, only slower.
bool UseHugePageHeap(size_t reserve_bytes = 0);

// The same for a child process (the database server), which glibc reads from its environment:
// "GLIBC_TUNABLES=..." with huge pages for malloc's memory and the same thresholds, followed by
// whatever GLIBC_TUNABLES this process has (its settings win).
std::string HugePageMallocTunablesEnv();

}  // namespace geolift
