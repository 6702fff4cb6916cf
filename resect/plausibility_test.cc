#include "resect/plausibility.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/error.h"
#include "resect/test_boxes.h"

namespace geolift::resect {
namespace {

constexpr uint8_t kBuilding = 1, kPavement = 3;

using test_scenes::AddBox;

// Pavement at z = 0 (100 x 100 m) with a 20 x 20 x 12 m building in the middle; a raised plaza
// 2 m high to the west.
query::RayScene Site() {
  query::SceneTriangles s;
  s.Add({{-50, -50, 0}, {50, -50, 0}, {50, 50, 0}, {-50, 50, 0}}, {{0, 1, 2}, {0, 2, 3}}, 1,
        kPavement);
  AddBox(s, {-10, -10, 0}, {10, 10, 12}, 2, kBuilding);
  AddBox(s, {-40, -10, 0}, {-30, 10, 2}, 3, kPavement);
  return query::RayScene(s);
}

GisCheck At(const query::RayScene& site, const Eigen::Vector3d& centre, double pitch_deg = 0) {
  const double p = pitch_deg * 3.14159265358979323846 / 180;
  const Eigen::Vector3d target = centre + Eigen::Vector3d(0, std::cos(p), std::sin(p));
  return CheckPoseAgainstMap(site, CamFromWorldLookingAt(centre, target), {kBuilding});
}

TEST(Plausibility, APersonOnTheGroundIsPlausibleAndTheRestIsNot) {
  const query::RayScene site = Site();
  const GisCheck street = At(site, {0, -30, 1.6});
  EXPECT_EQ(street.verdict, PoseVerdict::kPlausible) << street.reason;
  EXPECT_NEAR(*street.surface_height_m, 0, 1e-4);
  EXPECT_NEAR(street.height_above_surface_m, 1.6, 1e-4);
  EXPECT_NEAR(street.tilt_deg, 0, 1e-6);
  EXPECT_EQ(At(site, {-35, 0, 3.7}).verdict, PoseVerdict::kPlausible) << "on the plaza";
  EXPECT_EQ(At(site, {0, -30, -2}).verdict, PoseVerdict::kBelowGround);
  EXPECT_EQ(At(site, {-35, 0, 0.5}).verdict, PoseVerdict::kBelowGround) << "inside the plaza";
  const GisCheck inside = At(site, {0, 0, 5});
  EXPECT_EQ(inside.verdict, PoseVerdict::kInsideBuilding);
  EXPECT_NE(inside.reason.find("7.0 m under the roof of feature 2"), std::string::npos)
      << inside.reason;
  EXPECT_EQ(At(site, {0, -30, 9}).verdict, PoseVerdict::kTooHigh);
  EXPECT_EQ(At(site, {0, 0, 13.5}).verdict, PoseVerdict::kPlausible) << "on the roof";
  EXPECT_EQ(At(site, {0, -30, 1.6}, 45).verdict, PoseVerdict::kTilted);
  EXPECT_EQ(At(site, {0, -30, 1.6}, 25).verdict, PoseVerdict::kPlausible);
  const GisCheck off = At(site, {500, 500, 80});
  EXPECT_EQ(off.verdict, PoseVerdict::kPlausible);
  EXPECT_FALSE(off.surface_height_m.has_value());
  GisCheckOptions bad;
  bad.max_tilt_deg = 0;
  EXPECT_THROW(bad.Check(), UsageError);
}

}  // namespace
}  // namespace geolift::resect
