#include "tests/fuzz/fuzz_target.h"

#include <cstdio>
#include <cstdlib>

namespace geolift::fuzz {

namespace {

std::map<std::string, FuzzFunction>& MutableTargets() {
  static std::map<std::string, FuzzFunction> targets;
  return targets;
}

}  // namespace

bool RegisterTarget(const char* name, FuzzFunction function) {
  if (!MutableTargets().emplace(name, function).second) {
    std::fprintf(stderr, "geolift fuzz: target %s defined twice\n", name);
    std::abort();
  }
  return true;
}

const std::map<std::string, FuzzFunction>& Targets() { return MutableTargets(); }

}  // namespace geolift::fuzz
