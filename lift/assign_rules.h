// Lift pass 1, rules: which rule lifts which feature (an override may name another rule). Counts
// the features per rule, those no rule matches and those a rule skips into the report.
#pragma once

#include <vector>

#include "lift/lifter.h"

namespace geolift::lift {

// The rule of each feature of the input, by index; nullptr where none lifts it (no rule matched,
// or the rule says skip).
using RuleOf = std::vector<const Rule*>;

RuleOf AssignRules(const LiftInput& input, const Rules& rules, LiftReport& report);

}  // namespace geolift::lift
