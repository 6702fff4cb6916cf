// The context features on a scene whose every answer is known by hand: a pavement plane z = 0, a
// wall 7.5 m high whose face is 30 m ahead (y = 30), and a low wall (1 m, y = 4 .. 4.2, x <= -1 m)
// in front of the camera's left half; a pinhole camera (f = 500 px, 640 x 480, principal point at
// the centre) 1.5 m above the plane at the origin, looking north (+y) level. A point at depth D
// and map x X is seen at u = 320 + 500 X / D; the plane at depth D at v = 240 + 500 * 1.5 / D.
#include "detect/context_features.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "resect/test_boxes.h"

namespace geolift::detect {
namespace {

constexpr uint8_t kBuilding = 1, kPavement = 3, kSky = 5;

class ContextFeatures : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    query::SceneTriangles t;
    t.Add({{-100, -10, 0}, {100, -10, 0}, {100, 300, 0}, {-100, 300, 0}}, {{0, 1, 2}, {0, 2, 3}}, 1,
          kPavement);
    resect::test_scenes::AddBox(t, {-50, 30, 0}, {50, 31, 7.5}, 2, kBuilding);
    resect::test_scenes::AddBox(t, {-50, 4, 0}, {-1, 4.2, 1}, 3, kBuilding);
    scene_ = new query::RayScene(t);
    view_ = new LocalView;
    view_->camera = {CameraModel::kPinhole, 640, 480, {500, 500, 320, 240}};
    view_->cam_from_local = CamFromWorldLookingAt({0, 0, 1.5}, {0, 10, 1.5});
    maps_ = new query::ContextMaps;
    scene_->Render(query::PixelRays(view_->camera), view_->cam_from_local, *maps_);
  }
  static void TearDownTestSuite() {
    delete maps_;
    delete view_;
    delete scene_;
  }
  static DetectionContext Context(const Box& box, int component = 0, double score = 0.5) {
    return ComputeDetectionContext(*scene_, *view_, *maps_, {box, score, component}, options_);
  }
  static query::RayScene* scene_;
  static LocalView* view_;
  static query::ContextMaps* maps_;
  static ContextOptions options_;
};
query::RayScene* ContextFeatures::scene_ = nullptr;
LocalView* ContextFeatures::view_ = nullptr;
query::ContextMaps* ContextFeatures::maps_ = nullptr;
ContextOptions ContextFeatures::options_;

// Foot at v = 315: the plane at depth 500 * 1.5 / 75 = 10 m; x = 2 m there is u = 420. The box is
// 85 px tall, so h = 10 * 85 / 500 = 1.7 m.
const Box kPedestrian{400, 230, 440, 315};

TEST_F(ContextFeatures, FootRayMeetsThePlaneAtTheAnalyticDepthAndGivesTheHeight) {
  const DetectionContext c = Context(kPedestrian);
  EXPECT_DOUBLE_EQ(c.image_height_px, 85);
  EXPECT_EQ(c.foot.pixel, Eigen::Vector2d(420, 315));
  ASSERT_EQ(c.foot.hits.size(), 1u);
  ASSERT_TRUE(c.foot.Valid());
  EXPECT_NEAR(c.foot.Contact().depth_m, 10.0, 1e-4);
  EXPECT_NEAR(c.foot.Contact().range_m, 10.0 * std::sqrt(1 + 0.2 * 0.2 + 0.15 * 0.15), 1e-4);
  EXPECT_NEAR(c.foot.HeightM(), 10.0 * 85 / 500, 1e-5);
  EXPECT_EQ(c.foot.Contact().label_id, kPavement);
  EXPECT_NEAR(c.foot.Contact().normal_local.z(), 1.0, 1e-6);
  EXPECT_NEAR(c.foot.Contact().point_local.x(), 2.0, 1e-4);
  EXPECT_TRUE(IsWalkableLabel(c.foot.Contact().label_id));
  EXPECT_TRUE(IsHorizontal(c.foot.Contact().normal_local, options_));
}

TEST_F(ContextFeatures, EveryIntersectionAlongTheFootRayAndTheOneNearestThePriorHeight) {
  // Foot at (70, 315): x_n = -0.5, y_n = 0.15. It meets the low wall's front at depth 4 (z = 0.9
  // m), its back at 4.2 (z = 0.87 m), then the plane at 10 m (x = -5).
  const DetectionContext c = Context({50, 230, 90, 315});
  ASSERT_EQ(c.foot.hits.size(), 3u);
  EXPECT_NEAR(c.foot.hits[0].depth_m, 4.0, 1e-4);
  EXPECT_NEAR(c.foot.hits[1].depth_m, 4.2, 1e-4);
  EXPECT_NEAR(c.foot.hits[2].depth_m, 10.0, 1e-4);
  EXPECT_EQ(c.foot.hits[0].label_id, kBuilding);
  EXPECT_NEAR(c.foot.hits[0].normal_local.y(), -1.0, 1e-6);  // facing the camera
  EXPECT_NEAR(c.foot.hits[1].normal_local.y(), -1.0, 1e-6);  // the back face, turned to the ray
  EXPECT_NEAR(c.foot.heights_m[0], 4.0 * 85 / 500, 1e-5);
  EXPECT_NEAR(c.foot.heights_m[1], 4.2 * 85 / 500, 1e-5);
  EXPECT_EQ(c.foot.chosen, 2);
  EXPECT_EQ(c.foot.Contact().label_id, kPavement);
}

TEST_F(ContextFeatures, FootOnTheWallAndAFootRayThatMeetsNothing) {
  // Foot at (320, 170): y_n = -0.14 meets the wall at depth 30, z = 1.5 + 4.2 = 5.7 m. 60 px tall:
  // h = 30 * 60 / 500 = 3.6 m.
  const DetectionContext wall = Context({300, 110, 340, 170});
  ASSERT_TRUE(wall.foot.Valid());
  EXPECT_NEAR(wall.foot.Contact().depth_m, 30.0, 1e-4);
  EXPECT_NEAR(wall.foot.HeightM(), 3.6, 1e-5);
  EXPECT_EQ(wall.foot.Contact().label_id, kBuilding);
  EXPECT_FALSE(IsHorizontal(wall.foot.Contact().normal_local, options_));
  const std::vector<float> f = AssembleFeatures(wall, options_);
  EXPECT_NEAR(f[1], (3.6 - 1.7) * (3.6 - 1.7), 1e-4);
  EXPECT_EQ(f[2], 0.f);
  EXPECT_EQ(f[3], 0.f);
  EXPECT_EQ(f[4], 0.f);
  // Foot at v = 60: y_n = -0.36 passes over the wall (z = 12.3 m at depth 30): v_i = 0.
  const DetectionContext sky = Context({300, 20, 340, 60});
  EXPECT_FALSE(sky.foot.Valid());
  EXPECT_TRUE(sky.foot.hits.empty());
  const std::vector<float> g = AssembleFeatures(sky, options_);
  EXPECT_EQ(std::vector<float>(g.begin() + 1, g.begin() + 5), (std::vector<float>{0, 0, 0, 1}));
}

TEST_F(ContextFeatures, PriorHeightDepthAndTheGroundBelowTheHead) {
  // z_o = 1.7 * 500 / 85 = 10 m; near and far for 1.7 -+ 2 * 0.1: 1.5 and 1.9 m.
  const DetectionContext c = Context(kPedestrian);
  EXPECT_NEAR(c.prior.depth_m, 10.0, 1e-9);
  EXPECT_NEAR(c.prior.depth_near_m, 1.5 * 500 / 85, 1e-9);
  EXPECT_NEAR(c.prior.depth_far_m, 1.9 * 500 / 85, 1e-9);
  // The top ray (420, 230), y_n = -0.02, meets the wall at 30 m: behind the head.
  ASSERT_TRUE(c.prior.top_ray_hit.has_value());
  EXPECT_NEAR(c.prior.top_ray_hit->depth_m, 30.0, 1e-4);
  EXPECT_FALSE(c.prior.behind_model);
  // The head at depth 10: x = 2, z = 1.5 + 10 * 0.02 = 1.7 m over the plane.
  EXPECT_NEAR(c.prior.head_local.x(), 2.0, 1e-9);
  EXPECT_NEAR(c.prior.head_local.y(), 10.0, 1e-9);
  EXPECT_NEAR(c.prior.head_local.z(), 1.7, 1e-9);
  ASSERT_TRUE(c.prior.Valid());
  EXPECT_NEAR(c.prior.HeightM(), 1.7, 1e-5);
  EXPECT_EQ(c.prior.below_head->label_id, kPavement);

  // The sky-and-wall box (60 px): z_o = 850 / 60 m; its top ray (y_n = -0.26) passes over the
  // wall; the head at z = 1.5 + 0.26 z_o.
  const DetectionContext high = Context({300, 110, 340, 170});
  const double z_o = 1.7 * 500 / 60;
  EXPECT_FALSE(high.prior.top_ray_hit.has_value());
  ASSERT_TRUE(high.prior.Valid());
  EXPECT_NEAR(high.prior.HeightM(), 1.5 + 0.26 * z_o, 1e-4);
  const std::vector<float> f = AssembleFeatures(high, options_);
  EXPECT_NEAR(f[5], std::pow(1.5 + 0.26 * z_o - 1.7, 2), 1e-3);
  EXPECT_EQ(f[6], 1.f);  // pavement below
  EXPECT_EQ(f[7], 1.f);  // horizontal
  EXPECT_EQ(f[8], 0.f);

  // A 10 px box: z_o = 85 m, but its top ray (y_n = -0.08) meets the wall at 30 m, nearer than
  // 1.5 * 500 / 10 = 75 m: the head would be behind the model, the estimate invalid.
  const DetectionContext tiny = Context({310, 200, 320, 210});
  EXPECT_TRUE(tiny.prior.behind_model);
  EXPECT_FALSE(tiny.prior.Valid());
  const std::vector<float> g = AssembleFeatures(tiny, options_);
  EXPECT_EQ(std::vector<float>(g.begin() + 5, g.begin() + 9), (std::vector<float>{0, 0, 0, 1}));
}

TEST_F(ContextFeatures, HistogramsOfABoxHalfOnTheWallAndHalfSky) {
  // The wall's top (7.5 m at depth 30) is at y_n = -6 / 30 = -0.2, v = 140: rows 0..139 are sky,
  // 140.. the wall, facing the camera. The box's thirds are rows 110..129, 130..149, 150..169.
  const DetectionContext c = Context({300, 110, 340, 170});
  for (const auto& r : c.regions) EXPECT_EQ(r.pixels, 20 * 40);
  const auto& top = c.regions[0];
  const auto& centre = c.regions[1];
  const auto& bottom = c.regions[2];
  EXPECT_DOUBLE_EQ(top.labels[4], 1.0);  // sky
  EXPECT_DOUBLE_EQ(top.labels[0], 0.0);
  EXPECT_EQ(top.normals, (std::array<double, 4>{0, 0, 0, 0}));  // no surface
  EXPECT_DOUBLE_EQ(centre.labels[4], 0.5);
  EXPECT_DOUBLE_EQ(centre.labels[0], 0.5);   // building
  EXPECT_DOUBLE_EQ(centre.normals[2], 0.5);  // a wall facing the camera
  EXPECT_DOUBLE_EQ(bottom.labels[0], 1.0);
  EXPECT_DOUBLE_EQ(bottom.normals[2], 1.0);
  // In F: block c0 (component 0) at 9; H_top = 5 labels then 4 normals.
  const std::vector<float> f = AssembleFeatures(c, options_);
  ASSERT_EQ(f.size(), 90u);
  EXPECT_FLOAT_EQ(f[0], 0.5f);  // the score
  EXPECT_EQ(f[9 + 4], 1.f);
  EXPECT_EQ(f[9 + 9 + 0], 0.5f);
  EXPECT_EQ(f[9 + 9 + 4], 0.5f);
  EXPECT_EQ(f[9 + 9 + 5 + 2], 0.5f);
  EXPECT_EQ(f[9 + 18 + 0], 1.f);
  for (size_t k = 36; k < 90; ++k) EXPECT_EQ(f[k], 0.f) << k;
}

TEST_F(ContextFeatures, HistogramsOverTheWallFootAndThePlane) {
  // The pedestrian's thirds: rows 230..257 (28, wall: its foot is at v = 264.5), 258..286 (29: 7
  // of wall, 22 of plane), 287..314 (28, plane).
  const DetectionContext c = Context(kPedestrian);
  EXPECT_EQ(c.regions[0].pixels, 28 * 40);
  EXPECT_EQ(c.regions[1].pixels, 29 * 40);
  EXPECT_EQ(c.regions[2].pixels, 28 * 40);
  EXPECT_DOUBLE_EQ(c.regions[0].labels[0], 1.0);
  EXPECT_DOUBLE_EQ(c.regions[1].labels[0], 7.0 / 29);
  EXPECT_DOUBLE_EQ(c.regions[1].labels[2], 22.0 / 29);   // pavement
  EXPECT_DOUBLE_EQ(c.regions[1].normals[0], 22.0 / 29);  // up
  EXPECT_DOUBLE_EQ(c.regions[1].normals[2], 7.0 / 29);
  EXPECT_DOUBLE_EQ(c.regions[2].labels[2], 1.0);
  EXPECT_DOUBLE_EQ(c.regions[2].normals[0], 1.0);
}

TEST_F(ContextFeatures, WallsFacingLeftAndRightFallInTheirBins) {
  // The low wall's end face at x = -1 (normal +x) is seen from the camera at x = 0 to its left:
  // its normal points to the image's right. Its front face faces the camera.
  const Eigen::Matrix3d r = view_->cam_from_local.rotation.toRotationMatrix();
  EXPECT_GT((r * Eigen::Vector3d(1, 0, 0)).x(), 0);
  // The end face spans u = 320 - 500 / 4 = 195 to 320 - 500 / 4.2 = 200.95 and, at depth 4, rows
  // 302.5 (z = 1 m) to 427.5: a box over it sees it facing right.
  const DetectionContext c = Context({180, 320, 215, 380});
  double right = 0;
  for (const auto& region : c.regions) right += region.normals[3];
  EXPECT_GT(right, 0.0);
  double left = 0;
  for (const auto& region : c.regions) left += region.normals[1];
  EXPECT_EQ(left, 0.0);
}

TEST_F(ContextFeatures, ComponentsPlaceTheHistogramsInTheirBlockAndScaleTheHeight) {
  // An upper-body box (component 1) half as tall as the pedestrian: the full body reaches v = 315.
  const DetectionContext upper = Context({400, 230, 440, 272.5}, 1);
  const DetectionContext full = Context(kPedestrian, 0);
  EXPECT_DOUBLE_EQ(upper.image_height_px, 85);
  EXPECT_EQ(upper.full_body.y1, 315);
  EXPECT_NEAR(upper.foot.HeightM(), 1.7, 1e-5);
  const std::vector<float> fu = AssembleFeatures(upper, options_);
  const std::vector<float> ff = AssembleFeatures(full, options_);
  for (size_t k = 0; k < 27; ++k) {
    EXPECT_EQ(fu[9 + k], 0.f);
    EXPECT_EQ(fu[9 + 27 + k], ff[9 + k]) << k;
    EXPECT_EQ(fu[9 + 54 + k], 0.f);
  }
  EXPECT_THROW(Context(kPedestrian, 3), Error);
}

TEST(ContextFeatureNames, NameEveryValueInOrder) {
  const ContextOptions o;
  const std::vector<std::string> names = FeatureNames(o);
  ASSERT_EQ(names.size(), 90u);
  EXPECT_EQ(names[0], "score");
  EXPECT_EQ(names[1], "foot.height_sq_error_m2");
  EXPECT_EQ(names[4], "foot.missing");
  EXPECT_EQ(names[8], "prior.missing");
  EXPECT_EQ(names[9], "c0.top.label.building");
  EXPECT_EQ(names[13], "c0.top.label.sky");
  EXPECT_EQ(names[14], "c0.top.normal.up");
  EXPECT_EQ(names[9 + 27 + 9 + 8], "c1.centre.normal.wall_right");
  EXPECT_EQ(names[89], "c2.bottom.normal.wall_right");
  ContextOptions two;
  two.component_height_factors = {1, 2};
  EXPECT_EQ(two.Dimensions(), 63);
  ContextOptions bad;
  bad.prior_height_m = -1;
  EXPECT_THROW(bad.Check(), Error);
}

TEST_F(ContextFeatures, HeightErrorIsCappedUnlessAsked) {
  // The wall box's foot gives 3.6 m: (1.9)^2 = 3.61; with a cap of 1 m it is 1.
  ContextOptions capped = options_;
  capped.max_height_error_m = 1;
  const DetectionContext c =
      ComputeDetectionContext(*scene_, *view_, *maps_, {{300, 110, 340, 170}, 0.5, 0}, capped);
  EXPECT_FLOAT_EQ(AssembleFeatures(c, capped)[1], 1.f);
}

}  // namespace
}  // namespace geolift::detect
