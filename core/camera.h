// Camera intrinsics with COLMAP's models and parameter order, projection and exact (iterative)
// undistortion. Pixel convention: the centre of the top-left pixel is (0.5, 0.5).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace geolift {

enum class CameraModel { kSimplePinhole, kPinhole, kSimpleRadial, kRadial, kOpenCv };

// "PINHOLE" -> kPinhole, ...; nullopt for a model geolift does not project with.
std::optional<CameraModel> CameraModelFromName(const std::string& name);
const char* CameraModelName(CameraModel model);
// SIMPLE_PINHOLE 3 (f, cx, cy), PINHOLE 4 (fx, fy, cx, cy), SIMPLE_RADIAL 4 (f, cx, cy, k),
// RADIAL 5 (f, cx, cy, k1, k2), OPENCV 8 (fx, fy, cx, cy, k1, k2, p1, p2).
int CameraModelParamCount(CameraModel model);

// The largest image geolift renders or stores: 65,535 pixels a side and 2^28 (268 million) pixels
// in all (a 16384 x 16384 image; the largest photogrammetric sensors have about 150 million). The
// maps of one image take about 40 bytes a pixel, so the limit keeps one image near 10 GB.
inline constexpr int kMaxImageSidePx = 65535;
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 28;

struct Camera {
  CameraModel model = CameraModel::kPinhole;
  int width = 0;
  int height = 0;
  std::vector<double> params;

  // Throws Error saying what is wrong: size (positive, within the limits above), parameter count,
  // non-finite or non-positive focal.
  void Check() const;

  double FocalX() const;
  double FocalY() const;
  Eigen::Vector2d PrincipalPoint() const;

  // The pixel of a point in camera coordinates (z > 0), distortion applied.
  Eigen::Vector2d ImgFromCam(const Eigen::Vector3d& x_cam) const;
  // The undistorted normalised coordinates (x/z, y/z) of the ray through a pixel.
  Eigen::Vector2d CamFromImg(const Eigen::Vector2d& pixel) const;

  // Distortion in normalised coordinates: distorted = undistorted + Distortion(undistorted).
  Eigen::Vector2d Distortion(const Eigen::Vector2d& undistorted) const;
  bool HasDistortion() const;
};

}  // namespace geolift
