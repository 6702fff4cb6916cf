// A fuzz target: one parser fed arbitrary bytes. Each <name>_fuzz.cc defines one with
// GEOLIFT_FUZZ_TARGET(name) { ... input ... }; linked into its own libFuzzer binary (fuzz_<name>,
// GEOLIFT_FUZZ=ON with clang) or, with every other target, into fuzz_replay_test, which runs the
// seed corpus and the kept regressions of each target in the ordinary build.
#pragma once

#include <map>
#include <string>
#include <string_view>

namespace geolift::fuzz {

using FuzzFunction = void (*)(std::string_view input);

// Adds a target to Targets(); returns true (for a static initialiser).
bool RegisterTarget(const char* name, FuzzFunction function);
// The targets linked into this binary, by name.
const std::map<std::string, FuzzFunction>& Targets();

}  // namespace geolift::fuzz

#define GEOLIFT_FUZZ_TARGET(name)                                     \
  static void GeoliftFuzz_##name(std::string_view input);             \
  [[maybe_unused]] static const bool geolift_fuzz_registered_##name = \
      ::geolift::fuzz::RegisterTarget(#name, GeoliftFuzz_##name);     \
  static void GeoliftFuzz_##name(std::string_view input)
