// Pass 3: heights by the first source that gives one, overrides winning, per-vertex heights from
// the points around each vertex.
#include "lift/heights.h"

#include <gtest/gtest.h>

#include "lift/test_maps.h"

namespace geolift::lift {
namespace {

using test::AddPoints;
using test::Feature;
using test::Rect;

struct Lifted {
  RuleOf rule_of;
  PartitionedMap map;
  Heights heights;
  LiftReport report;
};
Lifted HeightsOf(const LiftInput& in, const Rules& rules) {
  Lifted out;
  out.rule_of = AssignRules(in, rules, out.report);
  std::vector<std::vector<PolygonRings>> parts;
  for (const auto& f : in.features) parts.push_back(f.parts);
  out.map = BuildPartition(parts, out.rule_of);
  const PointGrid grid(in.points, 2.0);
  out.heights = LiftHeights(in, rules, out.rule_of, out.map, grid, out.report);
  return out;
}

TEST(Heights, TheFirstSourceThatGivesAValueWins) {
  const Rules rules = ParseRules(R"(
rules:
  - name: b
    match: {labels: [building]}
    lift: building
    roof: [{attribute: h, unit: cm}, {levels: storeys, level_height_m: 3.5},
           {points: {cloud: classified, classes: [6], percentile: 50, min_points: 5}}, {default_m: 7}]
    base: [{points: {cloud: classified, classes: [2], percentile: 50, buffer_m: 2, min_points: 5}}]
)",
                                 "test rules");
  LiftInput in;
  in.features.push_back(Feature(1, "building", {Rect(0, 0, 10, 10)}, {{"h", "1250"}}));
  in.features.push_back(Feature(2, "building", {Rect(20, 0, 30, 10)}, {{"storeys", 4}}));
  in.features.push_back(Feature(3, "building", {Rect(40, 0, 50, 10)}));
  in.features.push_back(Feature(4, "building", {Rect(60, 0, 70, 10)}));
  AddPoints(in.points, 40, 0, 50, 10, 1.0, 6, [](double, double) { return 14.0; });
  AddPoints(in.points, -2, -2, 72, 12, 0.5, 2, [](double x, double) { return x < 35 ? 1.0 : 2.0; });
  const Lifted l = HeightsOf(in, rules);
  const auto& h = l.heights.features;
  EXPECT_DOUBLE_EQ(h[0].roof_m - h[0].base_m, 12.5);
  EXPECT_EQ(h[0].source, "attribute h");
  EXPECT_DOUBLE_EQ(h[1].roof_m - h[1].base_m, 14.0);
  EXPECT_EQ(h[1].source, "storeys x 3.5 m");
  EXPECT_DOUBLE_EQ(h[2].roof_m, 14.0) << "points give an absolute roof";
  EXPECT_EQ(h[2].source, "points p50");
  EXPECT_EQ(*h[2].points, 100);
  EXPECT_DOUBLE_EQ(h[3].roof_m - h[3].base_m, 7.0);
  EXPECT_EQ(h[3].source, "default");
  EXPECT_DOUBLE_EQ(h[0].base_m, 1.0);
  EXPECT_DOUBLE_EQ(h[3].base_m, 2.0);
  EXPECT_EQ(l.report.height_sources.at("points p50"), 1);
  // Every vertex of a building face is at its base before stitching.
  for (int v : l.map.faces[3].rings[0]) EXPECT_DOUBLE_EQ(l.heights.faces[3].height.at(v), 2.0);
}

TEST(Heights, VertexSurfacesTakeThePointsAroundEachVertexAndOverridesWin) {
  const Rules rules = ParseRules(R"(
rules:
  - name: g
    match: {}
    lift: ground
    surface: vertices
    vertex_radius_m: 1.0
    height: [{points: {cloud: classified, classes: [2], percentile: 50, min_points: 3}}]
)",
                                 "test rules");
  LiftInput in;
  in.features.push_back(Feature(1, "plants", {Rect(0, 0, 10, 10)}));
  in.features.push_back(Feature(2, "plants", {Rect(20, 0, 30, 10)}));
  AddPoints(in.points, -1, -1, 31, 11, 0.25, 2, [](double x, double) { return 0.1 * x; });
  in.overrides[2] = {3.0, std::nullopt, std::nullopt};
  const Lifted l = HeightsOf(in, rules);
  const Face& face = l.map.faces[0];
  for (int v : face.rings[0]) {
    EXPECT_NEAR(l.heights.faces[0].height.at(v), 0.1 * l.map.partition.vertices[v].x(), 0.013)
        << "the median of the points within a metre of the vertex";
  }
  EXPECT_NEAR(l.heights.features[0].base_m, 0.5, 0.013) << "the median of all inside";
  EXPECT_EQ(l.heights.features[1].source, "override");
  for (int v : l.map.faces[1].rings[0]) EXPECT_DOUBLE_EQ(l.heights.faces[1].height.at(v), 3.0);
}

TEST(Heights, RobustPlaneIgnoresOutliers) {
  PointCloud cloud;
  AddPoints(cloud, 0, 0, 10, 10, 0.5, 2,
            [](double x, double y) { return 0.05 * x - 0.02 * y + 1; });
  for (int i = 0; i < 30; ++i) {  // a car on it
    cloud.xyz.emplace_back(2 + 0.1 * i, 3, 2.5);
    cloud.classification.push_back(2);
  }
  std::vector<int> idx(cloud.xyz.size());
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int>(i);
  const auto plane = RobustPlane(cloud, idx, 0.15);
  ASSERT_TRUE(plane);
  EXPECT_NEAR(plane->x(), 0.05, 1e-9);
  EXPECT_NEAR(plane->y(), -0.02, 1e-9);
  EXPECT_NEAR(plane->z(), 1.0, 1e-9);
}

}  // namespace
}  // namespace geolift::lift
