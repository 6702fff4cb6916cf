// Pass 5: a stairs face between a low and a high plaza is planned as steps of the configured rise
// across the direction it rises in; its step points are inserted into the neighbours' edges too;
// its mesh has level treads at the step heights.
#include "lift/stairs.h"

#include <gtest/gtest.h>

#include <set>

#include "lift/test_maps.h"

namespace geolift::lift {
namespace {

using test::Feature;
using test::Rect;

TEST(Stairs, StepsBetweenTheStitchedSidesAndTheirPointsInTheNeighbours) {
  const Rules rules = ParseRules(R"(
stitch_threshold_m: 0.6
rules:
  - {name: stairs, match: {attributes: {function: [trap]}}, lift: stairs, rise_m: 0.17,
     height: [{attribute: z}]}
  - {name: ground, match: {}, lift: ground, height: [{attribute: z}]}
)",
                                 "test rules");
  LiftInput in;
  in.features.push_back(Feature(1, "pavement", {Rect(0, 0, 10, 10)}, {{"z", 0.0}}));
  in.features.push_back(
      Feature(2, "pavement", {Rect(10, 0, 14, 10)}, {{"z", 0.51}, {"function", "trap"}}));
  in.features.push_back(Feature(3, "pavement", {Rect(14, 0, 24, 10)}, {{"z", 1.02}}));
  in.features.push_back(Feature(4, "plants", {Rect(0, -4, 24, 0)}, {{"z", 0.51}}));
  LiftReport report;
  const RuleOf rule_of = AssignRules(in, rules, report);
  std::vector<std::vector<PolygonRings>> parts;
  for (const auto& f : in.features) parts.push_back(f.parts);
  PartitionedMap map = BuildPartition(parts, rule_of);
  const PointGrid grid(in.points, 2.0);
  Heights heights = LiftHeights(in, rules, rule_of, map, grid, report);
  Stitched stitched = Stitch(in, rules, rule_of, map, heights, report);
  const size_t before = map.partition.vertices.size();
  const auto plans = PlanStairs(map, heights, stitched);
  ASSERT_EQ(plans.size(), 4u);
  EXPECT_FALSE(plans[0]);
  EXPECT_FALSE(plans[3]);
  ASSERT_TRUE(plans[1]);
  EXPECT_EQ(plans[1]->n, 7) << "1.02 m in steps of 0.17 m: 7 treads";
  EXPECT_NEAR(plans[1]->d.x(), 1.0, 1e-12) << "uphill to the east";
  EXPECT_NEAR(plans[1]->band, 4.0 / 7, 1e-12);
  // The stairs' new outline points on y = 0 are in the lawn south of it too, with heights.
  std::set<int> stairs_south, lawn;
  for (int v : map.faces[1].rings[0]) {
    if (v >= static_cast<int>(before) && std::abs(map.partition.vertices[v].y()) < 1e-9)
      stairs_south.insert(v);
  }
  for (int v : map.faces[3].rings[0]) lawn.insert(v);
  EXPECT_GE(stairs_south.size(), 6u) << "at least the 6 cut lines";
  for (int v : stairs_south) {
    EXPECT_TRUE(lawn.count(v)) << "vertex " << v;
    EXPECT_TRUE(stitched.final_height[3].count(v));
    EXPECT_TRUE(std::find(stitched.faces_at.At(v).begin(), stitched.faces_at.At(v).end(), 3) !=
                stitched.faces_at.At(v).end());
  }
  FeatureMesh mesh;
  MeshBuilder b(mesh);
  ASSERT_TRUE(
      BuildStairs(map.faces[1], *plans[1], map.partition, stitched.final_height[1], b, report));
  std::set<int64_t> treads;
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    if (mesh.kinds[t] == SurfaceKind::kTread)
      treads.insert(std::llround(mesh.vertices[mesh.triangles[t][0]].z() * 1000));
  }
  EXPECT_EQ(treads, (std::set<int64_t>{0, 170, 340, 510, 680, 850, 1020}));
  EXPECT_EQ(report.stairs, 1);
  EXPECT_EQ(report.stair_steps, 7);
}

}  // namespace
}  // namespace geolift::lift
