// Pass 1: rules per feature, overrides naming rules, skips and features no rule matches.
#include "lift/assign_rules.h"

#include <gtest/gtest.h>

#include "lift/test_maps.h"

namespace geolift::lift {
namespace {

using test::Feature;
using test::Rect;

TEST(AssignRules, FirstMatchWinsOverridesNameRulesSkipsAndMissesAreCounted) {
  const Rules rules = ParseRules(R"(
rules:
  - {name: sheds, match: {labels: [building], attributes: {kind: [shed]}}, lift: skip}
  - {name: buildings, match: {labels: [building]}, lift: building}
  - {name: grass, match: {labels: [plants]}, lift: ground}
)",
                                 "test rules");
  LiftInput in;
  in.features.push_back(Feature(1, "building", {Rect(0, 0, 1, 1)}));
  in.features.push_back(Feature(2, "building", {Rect(0, 0, 1, 1)}, {{"kind", "shed"}}));
  in.features.push_back(Feature(3, "water", {Rect(0, 0, 1, 1)}));
  in.features.push_back(Feature(4, "plants", {Rect(0, 0, 1, 1)}));
  in.features.push_back(Feature(5, "plants", {Rect(0, 0, 1, 1)}));
  in.overrides[4] = {std::nullopt, std::nullopt, std::string("buildings")};
  in.overrides[5] = {std::nullopt, std::nullopt, std::string("no such rule")};
  LiftReport report;
  const RuleOf rule_of = AssignRules(in, rules, report);
  ASSERT_EQ(rule_of.size(), 5u);
  EXPECT_EQ(rule_of[0]->name, "buildings");
  EXPECT_EQ(rule_of[1], nullptr) << "skipped";
  EXPECT_EQ(rule_of[2], nullptr) << "no rule matches water";
  EXPECT_EQ(rule_of[3]->name, "buildings") << "the override's rule";
  EXPECT_EQ(rule_of[4]->name, "grass") << "an unknown rule in an override: the rules decide";
  EXPECT_EQ(report.skipped, 1);
  EXPECT_EQ(report.not_matched, 1);
  EXPECT_EQ(report.features_per_rule["buildings"], 2);
  EXPECT_EQ(report.features_per_rule["sheds"], 1);
  EXPECT_EQ(report.features_per_rule["grass"], 1);
  ASSERT_EQ(report.problems.size(), 1u);
  EXPECT_NE(report.problems[0].find("no such rule"), std::string::npos) << report.problems[0];
}

}  // namespace
}  // namespace geolift::lift
