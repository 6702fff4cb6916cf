// Pass 6: a building face becomes a closed prism from its floor to its roof; the jump between two
// ground faces is closed by a wall in the higher one's mesh, facing the lower; the sheet features
// are the stitched ones.
#include "lift/meshes.h"

#include <gtest/gtest.h>

#include "lift/test_maps.h"

namespace geolift::lift {
namespace {

using test::Feature;
using test::Rect;

TEST(Meshes, PrismsForBuildingsSurfacesForGroundAndWallsAtJumps) {
  const Rules rules = ParseRules(R"(
rules:
  - {name: b, match: {labels: [building]}, lift: building, roof: [{attribute: h}],
     base: [{terrain: {}}]}
  - {name: bridge, match: {labels: [bridge]}, lift: ground, stitch: false,
     height: [{attribute: z}]}
  - {name: ground, match: {}, lift: ground, height: [{attribute: z}]}
)",
                                 "test rules");
  LiftInput in;
  in.features.push_back(Feature(1, "plants", {Rect(0, 0, 10, 10)}, {{"z", 0.0}}));
  in.features.push_back(Feature(2, "plants", {Rect(10, 0, 20, 10)}, {{"z", 2.0}}));
  in.features.push_back(Feature(3, "building", {Rect(2, 2, 6, 6)}, {{"h", 5.0}}));
  in.features.push_back(Feature(4, "bridge", {Rect(0, 20, 20, 24)}, {{"z", 6.0}}));
  LiftReport report;
  const RuleOf rule_of = AssignRules(in, rules, report);
  std::vector<std::vector<PolygonRings>> parts;
  for (const auto& f : in.features) parts.push_back(f.parts);
  PartitionedMap map = BuildPartition(parts, rule_of);
  const PointGrid grid(in.points, 2.0);
  Heights heights = LiftHeights(in, rules, rule_of, map, grid, report);
  Stitched stitched = Stitch(in, rules, rule_of, map, heights, report);
  const auto plans = PlanStairs(map, heights, stitched);
  std::vector<int64_t> sheet;
  int sunk = 0;
  const LiftedModel model = BuildMeshes(in, rule_of, map, heights, stitched, plans, report, sheet,
                                        [&](const FeatureMesh&) { ++sunk; });
  ASSERT_EQ(model.meshes.size(), 4u);
  EXPECT_EQ(sunk, 4);
  EXPECT_EQ(sheet, (std::vector<int64_t>{1, 2, 3}));
  const FeatureMesh& building = model.meshes[2];
  EXPECT_EQ(building.feature_id, 3);
  EXPECT_TRUE(building.solid);
  EXPECT_TRUE(IsClosedOutwardShell(building.vertices, building.triangles));
  double v6 = 0;
  for (const auto& t : building.triangles)
    v6 += building.vertices[t[0]].dot(building.vertices[t[1]].cross(building.vertices[t[2]]));
  EXPECT_NEAR(v6 / 6, 16 * 5.0, 1e-9);
  EXPECT_EQ(building.height_source, "attribute h");
  // The wall: 2 triangles in the higher lawn, vertical, facing west.
  EXPECT_EQ(report.walls, 2);
  const FeatureMesh& high = model.meshes[1];
  int walls = 0;
  for (size_t t = 0; t < high.triangles.size(); ++t) {
    if (high.kinds[t] != SurfaceKind::kWall) continue;
    ++walls;
    const auto& tri = high.triangles[t];
    const Eigen::Vector3d n = (high.vertices[tri[1]] - high.vertices[tri[0]])
                                  .cross(high.vertices[tri[2]] - high.vertices[tri[0]]);
    EXPECT_LT(n.x(), 0);
    EXPECT_NEAR(n.z(), 0, 1e-12);
  }
  EXPECT_EQ(walls, 2);
  EXPECT_TRUE(model.meshes[3].elevated);
  for (const auto& v : model.meshes[3].vertices) EXPECT_DOUBLE_EQ(v.z(), 6.0);
}

}  // namespace
}  // namespace geolift::lift
