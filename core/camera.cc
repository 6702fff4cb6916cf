#include "core/camera.h"

#include <Eigen/LU>
#include <cmath>
#include <optional>

#include "core/error.h"

namespace geolift {

std::optional<CameraModel> CameraModelFromName(const std::string& name) {
  if (name == "SIMPLE_PINHOLE") return CameraModel::kSimplePinhole;
  if (name == "PINHOLE") return CameraModel::kPinhole;
  if (name == "SIMPLE_RADIAL") return CameraModel::kSimpleRadial;
  if (name == "RADIAL") return CameraModel::kRadial;
  if (name == "OPENCV") return CameraModel::kOpenCv;
  return std::nullopt;
}

const char* CameraModelName(CameraModel model) {
  switch (model) {
    case CameraModel::kSimplePinhole:
      return "SIMPLE_PINHOLE";
    case CameraModel::kPinhole:
      return "PINHOLE";
    case CameraModel::kSimpleRadial:
      return "SIMPLE_RADIAL";
    case CameraModel::kRadial:
      return "RADIAL";
    case CameraModel::kOpenCv:
      return "OPENCV";
  }
  return "?";
}

int CameraModelParamCount(CameraModel model) {
  switch (model) {
    case CameraModel::kSimplePinhole:
      return 3;
    case CameraModel::kPinhole:
      return 4;
    case CameraModel::kSimpleRadial:
      return 4;
    case CameraModel::kRadial:
      return 5;
    case CameraModel::kOpenCv:
      return 8;
  }
  return 0;
}

void Camera::Check() const {
  if (width <= 0 || height <= 0) Fail("camera size {} x {} is not positive", width, height);
  if (width > kMaxImageSidePx || height > kMaxImageSidePx)
    Fail("camera size {} x {} is past the limit of {} pixels a side", width, height,
         kMaxImageSidePx);
  if (int64_t{width} * height > kMaxImagePixels)
    Fail("camera size {} x {} is {} pixels, past the limit of {} (2^28)", width, height,
         int64_t{width} * height, kMaxImagePixels);
  const int expected = CameraModelParamCount(model);
  if (static_cast<int>(params.size()) != expected) {
    Fail("camera model {} takes {} parameters, got {}", CameraModelName(model), expected,
         params.size());
  }
  for (double p : params) {
    if (!std::isfinite(p)) Fail("camera parameters must be finite");
  }
  if (!(FocalX() > 0) || !(FocalY() > 0)) Fail("camera focal length must be positive");
}

double Camera::FocalX() const { return params.at(0); }
double Camera::FocalY() const {
  return (model == CameraModel::kPinhole || model == CameraModel::kOpenCv) ? params.at(1)
                                                                           : params.at(0);
}
Eigen::Vector2d Camera::PrincipalPoint() const {
  if (model == CameraModel::kPinhole || model == CameraModel::kOpenCv)
    return {params.at(2), params.at(3)};
  return {params.at(1), params.at(2)};
}

bool Camera::HasDistortion() const {
  switch (model) {
    case CameraModel::kSimplePinhole:
    case CameraModel::kPinhole:
      return false;
    case CameraModel::kSimpleRadial:
      return params[3] != 0;
    case CameraModel::kRadial:
      return params[3] != 0 || params[4] != 0;
    case CameraModel::kOpenCv:
      return params[4] != 0 || params[5] != 0 || params[6] != 0 || params[7] != 0;
  }
  return false;
}

Eigen::Vector2d Camera::Distortion(const Eigen::Vector2d& uv) const {
  const double u = uv.x(), v = uv.y();
  const double r2 = u * u + v * v;
  switch (model) {
    case CameraModel::kSimplePinhole:
    case CameraModel::kPinhole:
      return Eigen::Vector2d::Zero();
    case CameraModel::kSimpleRadial: {
      const double radial = params[3] * r2;
      return {u * radial, v * radial};
    }
    case CameraModel::kRadial: {
      const double radial = params[3] * r2 + params[4] * r2 * r2;
      return {u * radial, v * radial};
    }
    case CameraModel::kOpenCv: {
      const double k1 = params[4], k2 = params[5], p1 = params[6], p2 = params[7];
      const double radial = k1 * r2 + k2 * r2 * r2;
      return {u * radial + 2 * p1 * u * v + p2 * (r2 + 2 * u * u),
              v * radial + 2 * p2 * u * v + p1 * (r2 + 2 * v * v)};
    }
  }
  return Eigen::Vector2d::Zero();
}

Eigen::Vector2d Camera::ImgFromCam(const Eigen::Vector3d& x_cam) const {
  const Eigen::Vector2d uv(x_cam.x() / x_cam.z(), x_cam.y() / x_cam.z());
  const Eigen::Vector2d d = uv + Distortion(uv);
  const Eigen::Vector2d c = PrincipalPoint();
  return {FocalX() * d.x() + c.x(), FocalY() * d.y() + c.y()};
}

namespace {

// Radial distortion scales a point by 1 + k1 r^2 + k2 r^4 of its undistorted radius r, so undoing
// it is one equation in r: Newton's method with the exact derivative, a few multiplications a step
// (the renderers undistort every pixel of an image). nullopt where the solve leaves the monotonic
// part of the polynomial or does not converge: the general method takes over.
std::optional<Eigen::Vector2d> UndistortRadial(const Eigen::Vector2d& distorted, double k1,
                                               double k2) {
  const double rd = distorted.norm();
  if (rd == 0.0) return distorted;
  double r = rd;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const double r2 = r * r;
    const double slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2;
    if (!(slope > 0.0)) return std::nullopt;
    const double step = (r * (1.0 + k1 * r2 + k2 * r2 * r2) - rd) / slope;
    r -= step;
    if (!(r > 0.0)) return std::nullopt;
    if (std::abs(step) <= 4e-16 * r) return distorted * (r / rd);
  }
  return std::nullopt;
}

}  // namespace

Eigen::Vector2d Camera::CamFromImg(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d c = PrincipalPoint();
  const Eigen::Vector2d distorted((pixel.x() - c.x()) / FocalX(), (pixel.y() - c.y()) / FocalY());
  if (!HasDistortion()) return distorted;
  if (model == CameraModel::kSimpleRadial || model == CameraModel::kRadial) {
    const double k2 = model == CameraModel::kRadial ? params[4] : 0.0;
    if (auto u = UndistortRadial(distorted, params[3], k2)) return *u;
  }
  // Newton's method on f(u) = u + D(u) - distorted, with a numerical Jacobian (as COLMAP does);
  // converges to double precision in a few steps for any realistic distortion.
  Eigen::Vector2d u = distorted;
  for (int iteration = 0; iteration < 100; ++iteration) {
    const Eigen::Vector2d f = u + Distortion(u) - distorted;
    if (f.squaredNorm() < 1e-30) break;
    const double h = 1e-7 * std::max(1.0, u.norm());
    Eigen::Matrix2d j;
    for (int k = 0; k < 2; ++k) {
      Eigen::Vector2d step = Eigen::Vector2d::Zero();
      step[k] = h;
      j.col(k) = ((u + step + Distortion(u + step)) - (u - step + Distortion(u - step))) / (2 * h);
    }
    const Eigen::Vector2d delta = j.lu().solve(f);
    u -= delta;
    if (delta.squaredNorm() < 1e-32) break;
  }
  return u;
}

}  // namespace geolift
