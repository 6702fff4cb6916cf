#include "resect/absolute_pose.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "core/error.h"

namespace geolift::resect {
namespace {

Camera RadialCamera() {
  Camera c;
  c.model = CameraModel::kSimpleRadial;
  c.width = 1024;
  c.height = 768;
  c.params = {800, 512, 384, -0.08};
  return c;
}

struct Correspondences {
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  std::vector<bool> outlier;
};

// Points 5..60 m in front of the camera inside its image, projected through the lens with
// Gaussian pixel noise; a share of them replaced by points that belong elsewhere.
Correspondences Make(const Camera& camera, const Rigid3d& cam_from_world, int n,
                     double outlier_share, double noise_px, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, noise_px);
  Correspondences c;
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  while (static_cast<int>(c.pixels.size()) < n) {
    const Eigen::Vector2d pixel(u(rng) * camera.width, u(rng) * camera.height);
    const Eigen::Vector2d xy = camera.CamFromImg(pixel);
    const double depth = 5 + 55 * u(rng);
    const Eigen::Vector3d x_world =
        world_from_cam * Eigen::Vector3d(xy.x() * depth, xy.y() * depth, depth);
    const bool outlier = u(rng) < outlier_share;
    c.points.push_back(outlier ? x_world +
                                     Eigen::Vector3d(20 * u(rng) - 10, 20 * u(rng) - 10, 5 * u(rng))
                               : x_world);
    c.pixels.push_back(pixel + Eigen::Vector2d(noise(rng), noise(rng)));
    c.outlier.push_back(outlier);
  }
  return c;
}

double AngleDeg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b) * 180 / 3.14159265358979323846;
}

TEST(AbsolutePose, FindsThePoseThroughHalfOutliersAndANoisyLens) {
  const Camera camera = RadialCamera();
  const Rigid3d truth = CamFromWorldLookingAt({120, -40, 1.6}, {150, 10, 6});
  const Correspondences c = Make(camera, truth, 300, 0.5, 0.5, 7);
  const AbsolutePoseResult r = EstimateAbsolutePose(camera, c.pixels, c.points);
  ASSERT_TRUE(r.found);
  EXPECT_LT((r.cam_from_world.Origin() - truth.Origin()).norm(), 0.05);
  EXPECT_LT(AngleDeg(r.cam_from_world.rotation, truth.rotation), 0.1);
  EXPECT_LT(r.mean_error_px, 1.5);
  int true_inliers_found = 0, outliers_taken = 0;
  for (int i : r.inliers) (c.outlier[i] ? outliers_taken : true_inliers_found)++;
  int true_inliers = 0;
  for (bool o : c.outlier) true_inliers += !o;
  EXPECT_GE(true_inliers_found, true_inliers * 95 / 100);
  EXPECT_LE(outliers_taken, 5);  // an outlier may land near its pixel's ray by chance
}

TEST(AbsolutePose, ExactDataGivesTheExactPoseAndTheSameAnswerTwice) {
  const Camera camera = RadialCamera();
  const Rigid3d truth = CamFromWorldLookingAt({0, 0, 1.5}, {-30, 40, 3});
  const Correspondences c = Make(camera, truth, 60, 0.0, 0.0, 3);
  const AbsolutePoseResult a = EstimateAbsolutePose(camera, c.pixels, c.points);
  const AbsolutePoseResult b = EstimateAbsolutePose(camera, c.pixels, c.points);
  ASSERT_TRUE(a.found);
  EXPECT_LT((a.cam_from_world.Origin() - truth.Origin()).norm(), 1e-6);
  EXPECT_EQ(a.inliers.size(), 60u);
  EXPECT_EQ(a.cam_from_world.translation, b.cam_from_world.translation);
}

TEST(AbsolutePose, TooFewOrOnlyWrongCorrespondencesGiveNoPose) {
  const Camera camera = RadialCamera();
  const Rigid3d truth = CamFromWorldLookingAt({0, 0, 1.5}, {10, 40, 3});
  const Correspondences few = Make(camera, truth, 8, 0.0, 0.0, 1);
  EXPECT_FALSE(EstimateAbsolutePose(camera, few.pixels, few.points).found);
  Correspondences wrong = Make(camera, truth, 200, 0.0, 0.0, 2);
  std::mt19937 rng(5);
  std::shuffle(wrong.points.begin(), wrong.points.end(), rng);  // every point with another's pixel
  AbsolutePoseOptions o;
  o.min_inliers = 30;
  EXPECT_FALSE(EstimateAbsolutePose(camera, wrong.pixels, wrong.points, o).found);
  EXPECT_THROW(EstimateAbsolutePose(camera, few.pixels, {}), Error);
  o.max_error_px = 0;
  EXPECT_THROW(o.Check(), UsageError);
}

}  // namespace
}  // namespace geolift::resect
