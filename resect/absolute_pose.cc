#include "resect/absolute_pose.h"

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <memory>
#include <opengv/absolute_pose/CentralAbsoluteAdapter.hpp>
#include <opengv/absolute_pose/methods.hpp>
#include <opengv/sac/Ransac.hpp>
#include <opengv/sac_problems/absolute_pose/AbsolutePoseSacProblem.hpp>

#include "core/error.h"

namespace geolift::resect {
namespace {

using opengv::sac_problems::absolute_pose::AbsolutePoseSacProblem;

// OpenGV's transformation_t [R | t] maps the camera frame into the world: x_world = R x_cam + t.
Rigid3d CamFromWorld(const opengv::transformation_t& world_from_cam) {
  const Eigen::Matrix3d r = world_from_cam.leftCols<3>();
  Rigid3d pose;
  pose.rotation = Eigen::Quaterniond(r.transpose()).normalized();
  pose.translation = -(r.transpose() * world_from_cam.col(3));
  return pose;
}

std::vector<int> InliersOf(const Camera& camera, const Rigid3d& cam_from_world,
                           const std::vector<Eigen::Vector2d>& pixels,
                           const std::vector<Eigen::Vector3d>& points, double max_error_px,
                           double* mean_error_px) {
  std::vector<int> inliers;
  double sum = 0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    const double e = ReprojectionErrorPx(camera, cam_from_world, pixels[i], points[i]);
    if (e <= max_error_px) {
      inliers.push_back(static_cast<int>(i));
      sum += e;
    }
  }
  *mean_error_px = inliers.empty() ? 0 : sum / static_cast<double>(inliers.size());
  return inliers;
}

// The pose refined on `inliers` (OpenGV's Levenberg-Marquardt on the bearing vectors).
Rigid3d Refine(const opengv::bearingVectors_t& bearings, const opengv::points_t& points,
               const std::vector<int>& inliers, const Rigid3d& cam_from_world) {
  opengv::bearingVectors_t b;
  opengv::points_t p;
  for (int i : inliers) {
    b.push_back(bearings[static_cast<size_t>(i)]);
    p.push_back(points[static_cast<size_t>(i)]);
  }
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  opengv::absolute_pose::CentralAbsoluteAdapter adapter(b, p, world_from_cam.translation,
                                                        world_from_cam.rotation.toRotationMatrix());
  return CamFromWorld(opengv::absolute_pose::optimize_nonlinear(adapter));
}

}  // namespace

void AbsolutePoseOptions::Check() const {
  if (!(max_error_px > 0) || !std::isfinite(max_error_px))
    FailUsage("the inlier threshold must be a positive number of pixels");
  if (max_iterations < 1) FailUsage("RANSAC needs at least one iteration");
  if (!(confidence > 0 && confidence < 1)) FailUsage("RANSAC's confidence must be in (0, 1)");
  if (min_inliers < 4) FailUsage("a pose needs at least 4 inliers (got {})", min_inliers);
  if (refine_rounds < 0) FailUsage("refine rounds must be 0 or more");
}

double ReprojectionErrorPx(const Camera& camera, const Rigid3d& cam_from_world,
                           const Eigen::Vector2d& pixel, const Eigen::Vector3d& point_world) {
  const Eigen::Vector3d x_cam = cam_from_world * point_world;
  if (!(x_cam.z() > 1e-9)) return std::numeric_limits<double>::infinity();
  return (camera.ImgFromCam(x_cam) - pixel).norm();
}

AbsolutePoseResult EstimateAbsolutePose(const Camera& camera,
                                        const std::vector<Eigen::Vector2d>& pixels,
                                        const std::vector<Eigen::Vector3d>& points_world,
                                        const AbsolutePoseOptions& options) {
  options.Check();
  camera.Check();
  if (pixels.size() != points_world.size())
    Fail("absolute pose: {} pixels but {} points", pixels.size(), points_world.size());
  AbsolutePoseResult result;
  if (pixels.size() < static_cast<size_t>(std::max(options.min_inliers, 4))) return result;

  opengv::bearingVectors_t bearings;
  opengv::points_t points;
  bearings.reserve(pixels.size());
  points.reserve(pixels.size());
  for (size_t i = 0; i < pixels.size(); ++i) {
    const Eigen::Vector2d xy = camera.CamFromImg(pixels[i]);
    bearings.push_back(Eigen::Vector3d(xy.x(), xy.y(), 1.0).normalized());
    points.push_back(points_world[i]);
  }
  opengv::absolute_pose::CentralAbsoluteAdapter adapter(bearings, points);
  auto problem = std::make_shared<AbsolutePoseSacProblem>(adapter, AbsolutePoseSacProblem::KNEIP,
                                                          /*randomSeed=*/false);
  opengv::sac::Ransac<AbsolutePoseSacProblem> ransac;
  ransac.sac_model_ = problem;
  // OpenGV scores 1 - cos(angle between bearings); the pixel threshold as an angle at the focal.
  const double focal = 0.5 * (camera.FocalX() + camera.FocalY());
  ransac.threshold_ = 1.0 - std::cos(std::atan(options.max_error_px / focal));
  ransac.max_iterations_ = options.max_iterations;
  ransac.probability_ = options.confidence;
  if (!ransac.computeModel(0)) return result;
  result.iterations = ransac.iterations_;

  Rigid3d pose = CamFromWorld(ransac.model_coefficients_);
  double mean_error = 0;
  std::vector<int> inliers =
      InliersOf(camera, pose, pixels, points_world, options.max_error_px, &mean_error);
  for (int round = 0; round < options.refine_rounds && inliers.size() >= 6; ++round) {
    const Rigid3d refined = Refine(bearings, points, inliers, pose);
    double refined_error = 0;
    std::vector<int> refined_inliers =
        InliersOf(camera, refined, pixels, points_world, options.max_error_px, &refined_error);
    if (refined_inliers.size() < inliers.size()) break;  // the refinement made it worse
    pose = refined;
    inliers = std::move(refined_inliers);
    mean_error = refined_error;
  }
  if (inliers.size() < static_cast<size_t>(options.min_inliers)) return result;
  result.found = true;
  result.cam_from_world = pose;
  result.inliers = std::move(inliers);
  result.mean_error_px = mean_error;
  return result;
}

}  // namespace geolift::resect
