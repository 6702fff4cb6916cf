// Refining an alignment against the lifted model: robust point-to-plane ICP of a reconstruction's
// points on the model's triangles, estimating a similarity (rotation, translation and scale).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/geometry.h"
#include "lift/model.h"

namespace geolift::lift {

struct IcpOptions {
  int max_iterations = 60;
  // Points farther than this from the model are left out; the distance shrinks as the fit
  // converges, to 3 robust standard deviations of the distances, but not below min_distance_m.
  double initial_distance_m = 10.0;
  double min_distance_m = 0.25;
  double huber_m = 0.1;         // residuals beyond this get Huber weights
  double convergence_m = 1e-5;  // stop when no point moves more than this in an iteration
  int min_points = 30;

  void Check() const;
};

struct IcpResult {
  Sim3d map_from_sfm;  // refined, x_map in project CRS coordinates
  int iterations = 0;
  bool converged = false;
  int64_t points = 0;          // points given
  int64_t used = 0;            // points near the model in the last iteration
  double median_before_m = 0;  // median distance of the points to the model, before and after
  double median_after_m = 0;
  double rms_before_m =
      0;  // RMS distance of the points within min_distance_m * 4, before and after
  double rms_after_m = 0;
};

// `model` in its local frame (vertices + model.origin = CRS coordinates); `points_sfm` in the
// reconstruction's frame; `initial` maps them into the CRS. Throws Error when too few points come
// near the model.
IcpResult RefineByIcp(const LiftedModel& model, const std::vector<Eigen::Vector3d>& points_sfm,
                      const Sim3d& initial, const IcpOptions& options = {});

}  // namespace geolift::lift
