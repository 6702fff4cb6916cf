// libFuzzer's entry point for a binary holding exactly one target (fuzz_<name>).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const geolift::fuzz::FuzzFunction target = [] {
    const auto& targets = geolift::fuzz::Targets();
    if (targets.size() != 1) {
      std::fprintf(stderr, "geolift fuzz: %zu targets in one fuzzer binary\n", targets.size());
      std::abort();
    }
    return targets.begin()->second;
  }();
  target(geolift::fuzz::AsText(data, size));
  return 0;
}
