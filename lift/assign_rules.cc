#include "lift/assign_rules.h"

#include <fmt/format.h>

#include <map>
#include <string>

namespace geolift::lift {
namespace {

std::map<std::string, std::string> AttributeText(const LiftFeature& f) {
  std::map<std::string, std::string> out;
  for (auto it = f.attributes.begin(); it != f.attributes.end(); ++it) {
    if (it->is_null()) continue;
    out[it.key()] = it->is_string() ? it->get<std::string>() : it->dump();
  }
  return out;
}

}  // namespace

RuleOf AssignRules(const LiftInput& input, const Rules& rules, LiftReport& report) {
  const auto& features = input.features;
  RuleOf rule_of(features.size(), nullptr);
  for (size_t i = 0; i < features.size(); ++i) {
    const LiftFeature& f = features[i];
    auto ov = input.overrides.find(f.id);
    if (ov != input.overrides.end() && ov->second.rule) {
      for (const Rule& r : rules.rules) {
        if (r.name == *ov->second.rule) rule_of[i] = &r;
      }
      if (!rule_of[i])
        report.problems.push_back(
            fmt::format("feature {}: its override names rule '{}', which the rules lack", f.id,
                        *ov->second.rule));
    }
    if (!rule_of[i]) rule_of[i] = rules.Find(f.label, f.layer, AttributeText(f));
    if (!rule_of[i]) {
      ++report.not_matched;
      continue;
    }
    if (rule_of[i]->kind == LiftKind::kSkip) {
      ++report.skipped;
      ++report.features_per_rule[rule_of[i]->name];
      rule_of[i] = nullptr;
      continue;
    }
    ++report.features_per_rule[rule_of[i]->name];
  }
  return rule_of;
}

}  // namespace geolift::lift
