// The pose of a calibrated camera from 2D-3D correspondences: RANSAC over OpenGV's P3P (Kneip),
// refined by OpenGV's nonlinear optimisation on the inliers, inliers re-collected after the
// refinement. Errors are measured as reprojection in pixels of the camera's own model (distortion
// included), so a threshold means the same for every lens.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"

namespace geolift::resect {

struct AbsolutePoseOptions {
  double max_error_px = 4.0;  // an inlier reprojects within this many pixels
  int max_iterations = 5000;  // RANSAC samples at most
  double confidence = 0.999;  // RANSAC stops once it is this sure of the best sample
  int min_inliers = 12;       // fewer: no pose
  int refine_rounds = 2;      // nonlinear refinement, then inliers again, this many times

  // Throws UsageError naming what is out of range.
  void Check() const;
};

struct AbsolutePoseResult {
  bool found = false;
  Rigid3d cam_from_world;    // x_cam = R x_world + t
  std::vector<int> inliers;  // indices into the correspondences
  double mean_error_px = 0;  // over the inliers
  int iterations = 0;        // RANSAC samples drawn
};

// `pixels[i]` (image coordinates, COLMAP's: the top-left pixel's centre at (0.5, 0.5)) observes
// `points_world[i]`. The world frame should be a local one (coordinates of tens to thousands of
// metres), not raw UTM / RD numbers. Deterministic: RANSAC's generator has a fixed seed.
AbsolutePoseResult EstimateAbsolutePose(const Camera& camera,
                                        const std::vector<Eigen::Vector2d>& pixels,
                                        const std::vector<Eigen::Vector3d>& points_world,
                                        const AbsolutePoseOptions& options = {});

// The reprojection error in pixels of one correspondence (infinity behind the camera).
double ReprojectionErrorPx(const Camera& camera, const Rigid3d& cam_from_world,
                           const Eigen::Vector2d& pixel, const Eigen::Vector3d& point_world);

}  // namespace geolift::resect
