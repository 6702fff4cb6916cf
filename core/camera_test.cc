#include "core/camera.h"

#include <gtest/gtest.h>

#include <utility>
#include <vector>

#include "core/error.h"

namespace geolift {
namespace {

Camera Make(CameraModel model, std::vector<double> params) {
  Camera c;
  c.model = model;
  c.width = 1920;
  c.height = 1080;
  c.params = std::move(params);
  c.Check();
  return c;
}

TEST(Camera, PinholeProjectsAsExpected) {
  const Camera c = Make(CameraModel::kPinhole, {1000, 1100, 960, 540});
  const Eigen::Vector2d p = c.ImgFromCam({1, 2, 10});
  EXPECT_DOUBLE_EQ(p.x(), 960 + 100);
  EXPECT_DOUBLE_EQ(p.y(), 540 + 220);
  EXPECT_LT((c.CamFromImg(p) - Eigen::Vector2d(0.1, 0.2)).norm(), 1e-15);
}

TEST(Camera, DistortionRoundTripsForEveryModel) {
  const std::vector<Camera> cameras = {
      Make(CameraModel::kSimplePinhole, {1200, 960, 540}),
      Make(CameraModel::kSimpleRadial, {1200, 960.5, 539.5, -0.08}),
      Make(CameraModel::kRadial, {1200, 960, 540, -0.1, 0.02}),
      Make(CameraModel::kOpenCv, {1210, 1190, 955, 545, -0.12, 0.03, 0.001, -0.0008}),
  };
  for (const Camera& c : cameras) {
    double worst = 0;
    for (double x = 0.5; x < c.width; x += 97.3) {
      for (double y = 0.5; y < c.height; y += 61.1) {
        const Eigen::Vector2d uv = c.CamFromImg({x, y});
        const Eigen::Vector2d back = c.ImgFromCam({uv.x(), uv.y(), 1.0});
        worst = std::max(worst, (back - Eigen::Vector2d(x, y)).norm());
      }
    }
    EXPECT_LT(worst, 1e-9) << CameraModelName(c.model);
  }
}

// The radial models' own solver gives what the general one (OPENCV with only k1, k2) gives, also
// where it hands over to it (a pixel beyond the largest radius the polynomial reaches).
TEST(Camera, RadialUndistortionAgreesWithTheGeneralSolver) {
  for (const auto& [k1, k2] : std::vector<std::pair<double, double>>{
           {-0.08, 0.0}, {0.03, 0.0}, {-0.1, 0.02}, {0.2, -0.05}, {-0.5, 0.0}}) {
    const Camera radial = Make(CameraModel::kRadial, {1000, 960, 540, k1, k2});
    const Camera general = Make(CameraModel::kOpenCv, {1000, 1000, 960, 540, k1, k2, 0, 0});
    double worst = 0;
    for (double x = 0.5; x < 1920; x += 37.7) {
      for (double y = 0.5; y < 1080; y += 41.3) {
        worst = std::max(worst, (radial.CamFromImg({x, y}) - general.CamFromImg({x, y})).norm());
      }
    }
    EXPECT_LT(worst, 1e-12) << k1 << ", " << k2;
  }
  // k1 = -0.5 reaches at most radius 0.544: farther pixels have no undistorted point, and both
  // solvers end where the general one does.
  const Camera strong = Make(CameraModel::kSimpleRadial, {1000, 960, 540, -0.5});
  const Camera general = Make(CameraModel::kOpenCv, {1000, 1000, 960, 540, -0.5, 0, 0, 0});
  const Eigen::Vector2d far(960 + 700, 540 + 300);
  EXPECT_EQ(strong.CamFromImg(far), general.CamFromImg(far));
}

TEST(Camera, DistortionMovesPixels) {
  const Camera c = Make(CameraModel::kRadial, {1000, 960, 540, -0.2, 0.05});
  const Eigen::Vector2d uv(0.5, 0.3);
  const double r2 = 0.34, radial = -0.2 * r2 + 0.05 * r2 * r2;
  const Eigen::Vector2d p = c.ImgFromCam({uv.x(), uv.y(), 1});
  EXPECT_NEAR(p.x(), 960 + 1000 * 0.5 * (1 + radial), 1e-9);
  EXPECT_NEAR(p.y(), 540 + 1000 * 0.3 * (1 + radial), 1e-9);
}

TEST(Camera, ChecksRefuseNonsense) {
  Camera c;
  c.model = CameraModel::kPinhole;
  c.width = 0;
  c.height = 10;
  c.params = {1, 1, 1, 1};
  EXPECT_THROW(c.Check(), Error);
  c.width = 10;
  c.params = {1, 1, 1};
  EXPECT_THROW(c.Check(), Error);
  c.params = {-1, 1, 1, 1};
  EXPECT_THROW(c.Check(), Error);
  c.params = {std::nan(""), 1, 1, 1};
  EXPECT_THROW(c.Check(), Error);
  EXPECT_EQ(CameraModelFromName("RADIAL"), CameraModel::kRadial);
  EXPECT_FALSE(CameraModelFromName("FOV").has_value());
}

}  // namespace
}  // namespace geolift
