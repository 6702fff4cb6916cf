#include "core/geometry.h"

#include <gtest/gtest.h>

#include <random>

namespace geolift {
namespace {

Eigen::Matrix3d RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

TEST(Geometry, Sim3RecoversAKnownSimilarityAtMapCoordinates) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-50, 50);
  for (int trial = 0; trial < 20; ++trial) {
    Sim3d truth;
    truth.scale =
        std::exp(std::uniform_real_distribution<double>(std::log(0.1), std::log(10))(rng));
    truth.rotation = RandomRotation(rng);
    truth.translation = {400000 + u(rng), 3700000 + u(rng), u(rng)};
    std::vector<Eigen::Vector3d> src, dst;
    for (int i = 0; i < 10; ++i) {
      src.emplace_back(u(rng), u(rng), u(rng));
      dst.push_back(truth * src.back());
    }
    const Sim3d est = EstimateSim3(src, dst);
    // The targets carry rounding of ~5e-10 m (an ulp at 3.7e6 m) over a ~100 m spread: 1e-10
    // relative is what double precision allows here.
    EXPECT_NEAR(est.scale, truth.scale, 1e-10 * truth.scale);
    EXPECT_LT((est.rotation - truth.rotation).norm(), 1e-10);
    EXPECT_LT((est.translation - truth.translation).norm(), 1e-7) << "3e-14 relative to 3.7e6 m";
    EXPECT_NEAR(est.rotation.determinant(), 1.0, 1e-12);
  }
}

TEST(Geometry, Sim2RecoversAKnownSimilarity) {
  const double angle = 2.5;
  Sim2d truth;
  truth.scale = 3.5;
  truth.rotation << std::cos(angle), -std::sin(angle), std::sin(angle), std::cos(angle);
  truth.translation = {85000, 447000};
  std::vector<Eigen::Vector2d> src = {{0, 0}, {10, 0}, {3, 7}, {-4, 2}}, dst;
  for (const auto& p : src) dst.push_back(truth * p);
  const Sim2d est = EstimateSim2(src, dst);
  EXPECT_NEAR(est.scale, 3.5, 1e-12);
  EXPECT_LT((est.rotation - truth.rotation).norm(), 1e-12);
  EXPECT_LT((est.translation - truth.translation).norm(), 1e-8);
}

TEST(Geometry, InverseAndComposition) {
  std::mt19937_64 rng(5);
  Sim3d a;
  a.scale = 2.0;
  a.rotation = RandomRotation(rng);
  a.translation = {1, 2, 3};
  Sim3d b;
  b.scale = 0.3;
  b.rotation = RandomRotation(rng);
  b.translation = {-5, 0, 8};
  const Eigen::Vector3d x(0.7, -1.1, 2.3);
  EXPECT_LT(((a * b) * x - a * (b * x)).norm(), 1e-12);
  EXPECT_LT((a.Inverse() * (a * x) - x).norm(), 1e-12);
  Rigid3d r;
  r.rotation = Eigen::Quaterniond(RandomRotation(rng));
  r.translation = {4, 5, 6};
  EXPECT_LT((r.Inverse() * (r * x) - x).norm(), 1e-12);
  EXPECT_LT((r * r.Origin()).norm(), 1e-12) << "the origin of the target frame maps to zero";
}

TEST(Geometry, TransformPoseKeepsProjectionsAndMakesTheCameraMetric) {
  std::mt19937_64 rng(9);
  Rigid3d cam_from_sfm;
  cam_from_sfm.rotation = Eigen::Quaterniond(RandomRotation(rng));
  cam_from_sfm.translation = {0.3, -0.2, 1.5};
  Sim3d map_from_sfm;
  map_from_sfm.scale = 7.5;
  map_from_sfm.rotation = RandomRotation(rng);
  map_from_sfm.translation = {85000, 447000, 2};
  const Rigid3d cam_from_map = TransformPose(cam_from_sfm, map_from_sfm);
  for (const Eigen::Vector3d& x_sfm : {Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(-2, 0.5, 4)}) {
    const Eigen::Vector3d in_old = cam_from_sfm * x_sfm;
    const Eigen::Vector3d in_new = cam_from_map * (map_from_sfm * x_sfm);
    EXPECT_LT((in_new - map_from_sfm.scale * in_old).norm(), 1e-8);
  }
  EXPECT_LT((cam_from_map.Origin() - map_from_sfm * cam_from_sfm.Origin()).norm(), 1e-8);
}

TEST(Geometry, SpreadTellsCollinearFromPlanar) {
  const Eigen::Vector3d line = SpreadSingularValues({{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {5, 5, 5}});
  EXPECT_GT(line[0], 1);
  EXPECT_LT(line[1], 1e-12);
  const Eigen::Vector3d plane = SpreadSingularValues({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}});
  EXPECT_GT(plane[1], 0.5);
  EXPECT_LT(plane[2], 1e-12);
}

}  // namespace
}  // namespace geolift
