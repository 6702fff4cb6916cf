// A lifting rules file (`geolift lift --rules`), parsed from memory.
#include <string>

#include "lift/rules.h"
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"

GEOLIFT_FUZZ_TARGET(rules_yaml) {
  using namespace geolift::fuzz;
  RunParser([&] { geolift::lift::ParseRules(std::string(input), "rules.yaml"); });
}
