// The point sources of the heights pass on hand-made clouds with known answers.
#include "lift/point_sources.h"

#include <gtest/gtest.h>

#include "lift/test_maps.h"

namespace geolift::lift {
namespace {

using test::AddPoints;
using test::Rect;

TEST(PointSources, NearFootprintsMarksThePointsInsideAndWithinTheDistance) {
  PointCloud cloud;
  for (double x : {-3.0, -0.9, 0.5, 5.0, 10.5, 11.2}) {
    cloud.xyz.emplace_back(x, 5.0, 0.0);
    cloud.classification.push_back(-1);
  }
  const PointGrid grid(cloud, 2.0);
  const PolygonRings footprint = Rect(0, 0, 10, 10);
  const std::vector<char> near = NearFootprints(grid, {&footprint}, 1.0);
  EXPECT_EQ(near, (std::vector<char>{0, 1, 1, 1, 1, 0}));
}

TEST(PointSources, TheFacadeTopIsTheWallsTopNotAStrayPointAboveIt) {
  // Four walls of a 10 x 10 building, points every 0.25 m up to 12 m, 0.1 m off the wall; one
  // stray point at 20 m over one wall.
  PointCloud cloud;
  const PolygonRings footprint = Rect(0, 0, 10, 10);
  for (double s = 0.25; s < 10; s += 0.5) {
    for (double z = 0.0; z <= 12.0 + 1e-9; z += 0.25) {
      for (const Eigen::Vector2d& p : {Eigen::Vector2d(s, -0.1), Eigen::Vector2d(10.1, s),
                                       Eigen::Vector2d(s, 10.1), Eigen::Vector2d(-0.1, s)}) {
        cloud.xyz.emplace_back(p.x(), p.y(), z);
        cloud.classification.push_back(-1);
      }
    }
  }
  cloud.xyz.emplace_back(5.0, -0.1, 20.0);
  cloud.classification.push_back(-1);
  const PointGrid grid(cloud, 2.0);
  HeightSource s;
  s.kind = HeightSource::Kind::kFacadeTop;
  s.percentile = 100;  // even the highest bin: the stray point is not its top
  const auto top = FacadeTop(grid, footprint, PointFilter(s));
  ASSERT_TRUE(top);
  EXPECT_DOUBLE_EQ(top->value_m, 12.0);
  EXPECT_EQ(top->points, static_cast<int64_t>(cloud.xyz.size()));
  // Facade points are no roof, also where they lie just inside the footprint: the cells inside
  // see no flat roof. Points over the whole footprint at 12 m are one.
  PointCloud inside;
  for (const Eigen::Vector3d& p : cloud.xyz) {
    inside.xyz.emplace_back(std::clamp(p.x(), 0.1, 9.9), std::clamp(p.y(), 0.1, 9.9), p.z());
    inside.classification.push_back(-1);
  }
  const PointGrid inside_grid(inside, 2.0);
  HeightSource roof;
  roof.kind = HeightSource::Kind::kRoofPoints;
  roof.min_points = 10;
  EXPECT_FALSE(RoofFromPoints(inside_grid, footprint, PointFilter(roof), 0.0));
  AddPoints(inside, 0, 0, 10, 10, 0.5, -1, [](double, double) { return 12.0; });
  const PointGrid roofed(inside, 2.0);
  const auto seen = RoofFromPoints(roofed, footprint, PointFilter(roof), 0.0);
  ASSERT_TRUE(seen);
  EXPECT_GT(seen->points, 400);
}

TEST(PointSources, TheGroundAroundIsTheRingOutsideAndTheModelInterpolatesIt) {
  PointCloud cloud;
  AddPoints(cloud, -4, -4, 14, 14, 0.5, 2, [](double x, double y) {
    const bool inside = x > 0 && x < 10 && y > 0 && y < 10;
    return inside ? 9.0 : 0.3;  // a roof inside, the ground outside
  });
  const PointGrid grid(cloud, 2.0);
  HeightSource s;
  s.kind = HeightSource::Kind::kGroundAround;
  s.buffer_m = 3.0;
  s.percentile = 50;
  const auto ground = GroundAround(grid, Rect(0, 0, 10, 10), PointFilter(s));
  ASSERT_TRUE(ground);
  EXPECT_DOUBLE_EQ(ground->value_m, 0.3);
  HeightSource g;
  g.kind = HeightSource::Kind::kInterpolated;
  g.classes = {2};
  const GroundModel model(grid, PointFilter(g));
  ASSERT_FALSE(model.empty());
  EXPECT_NEAR(*model.At({-2, -2}), 0.3, 1e-12) << "all 8 nearest cells are ground at 0.3";
  HeightSource none = g;
  none.classes = {9};
  EXPECT_TRUE(GroundModel(grid, PointFilter(none)).empty()) << "no water points";
  EXPECT_FALSE(GroundModel(grid, PointFilter(none)).At({0, 0}));
}

}  // namespace
}  // namespace geolift::lift
