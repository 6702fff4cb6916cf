// Pass 4: neighbours within the threshold meet at their mean, farther ones keep their heights;
// a terrain base stands on the lowest ground around it; a base from its own source snaps to the
// ground within the threshold.
#include "lift/stitching.h"

#include <gtest/gtest.h>

#include "lift/test_maps.h"

namespace geolift::lift {
namespace {

using test::Feature;
using test::Rect;

struct Stitching {
  RuleOf rule_of;
  PartitionedMap map;
  Heights heights;
  Stitched stitched;
  LiftReport report;
  // The stitched height of face `fi` at the partition vertex nearest (x, y).
  double At(size_t fi, double x, double y) const {
    int best = -1;
    for (int v : map.faces[fi].rings[0]) {
      if (best < 0 || (map.partition.vertices[v] - Eigen::Vector2d(x, y)).norm() <
                          (map.partition.vertices[best] - Eigen::Vector2d(x, y)).norm())
        best = v;
    }
    return stitched.final_height[fi].at(best);
  }
};
Stitching StitchOf(const LiftInput& in, const Rules& rules) {
  Stitching out;
  out.rule_of = AssignRules(in, rules, out.report);
  std::vector<std::vector<PolygonRings>> parts;
  for (const auto& f : in.features) parts.push_back(f.parts);
  out.map = BuildPartition(parts, out.rule_of);
  const PointGrid grid(in.points, 2.0);
  out.heights = LiftHeights(in, rules, out.rule_of, out.map, grid, out.report);
  out.stitched = Stitch(in, rules, out.rule_of, out.map, out.heights, out.report);
  return out;
}

const Rules& TestRules() {
  static const Rules rules = ParseRules(R"(
stitch_threshold_m: 0.5
rules:
  - {name: terrain_based, match: {labels: [building], layers: [t]}, lift: building,
     roof: [{attribute: h}], base: [{terrain: {}}]}
  - {name: own_base, match: {labels: [building]}, lift: building,
     roof: [{attribute: h}], base: [{attribute: base}]}
  - {name: ground, match: {}, lift: ground, height: [{attribute: z}]}
)",
                                        "test rules");
  return rules;
}

TEST(Stitching, NeighboursWithinTheThresholdMeetAtTheirMean) {
  LiftInput in;
  in.features.push_back(Feature(1, "plants", {Rect(0, 0, 10, 10)}, {{"z", 1.0}}));
  in.features.push_back(Feature(2, "plants", {Rect(10, 0, 20, 10)}, {{"z", 1.4}}));
  in.features.push_back(Feature(3, "plants", {Rect(20, 0, 30, 10)}, {{"z", 3.0}}));
  const Stitching s = StitchOf(in, TestRules());
  EXPECT_DOUBLE_EQ(s.At(0, 10, 0), 1.2);
  EXPECT_DOUBLE_EQ(s.At(1, 10, 0), 1.2);
  EXPECT_DOUBLE_EQ(s.At(0, 0, 0), 1.0) << "a vertex of one face keeps its height";
  EXPECT_DOUBLE_EQ(s.At(1, 20, 0), 1.4) << "1.6 m apart: not stitched";
  EXPECT_DOUBLE_EQ(s.At(2, 20, 0), 3.0);
}

TEST(Stitching, ATerrainBaseStandsOnTheLowestGroundAroundIt) {
  LiftInput in;
  // A building across the edge between two lawns at 0.2 and 1.5 m (too far apart to stitch), and
  // one with its own base 0.3 m off a lawn, snapped to it.
  in.features.push_back(Feature(1, "plants", {Rect(0, 0, 10, 20)}, {{"z", 0.2}}));
  in.features.push_back(Feature(2, "plants", {Rect(10, 0, 20, 20)}, {{"z", 1.5}}));
  LiftFeature b = Feature(3, "building", {{{{5, 20}, {15, 20}, {15, 25}, {5, 25}}}}, {{"h", 6}});
  b.layer = "t";
  in.features.push_back(b);
  in.features.push_back(Feature(4, "building", {Rect(2, -5, 8, 0)}, {{"h", 6}, {"base", 0.5}}));
  const Stitching s = StitchOf(in, TestRules());
  EXPECT_DOUBLE_EQ(s.At(2, 10, 20), 0.2) << "the lowest ground at the shared vertex";
  EXPECT_DOUBLE_EQ(s.At(2, 5, 20), 0.2);
  EXPECT_DOUBLE_EQ(s.At(2, 15, 20), 1.5);
  EXPECT_DOUBLE_EQ(s.At(2, 15, 25), 0.2) << "a vertex meeting no ground: the median of the others";
  EXPECT_DOUBLE_EQ(s.heights.features[2].base_m, 0.2) << "the median of the floor";
  EXPECT_DOUBLE_EQ(s.heights.features[2].roof_m, 6.2) << "the roof stands on it";
  EXPECT_DOUBLE_EQ(s.At(3, 2, 0), 0.2) << "its own base, snapped to the lawn within 0.5 m";
  EXPECT_DOUBLE_EQ(s.At(3, 2, -5), 0.5) << "where no ground meets it, its own base";
}

}  // namespace
}  // namespace geolift::lift
