// The reconstruction's cameras grouped by where they stand (k-means of their centres, the paper's
// section 3): a photo is resectioned against the points seen from each group in turn, so that
// matching happens among the points of one part of the site, where a repeated facade elsewhere
// cannot outvote the right one. Groups overlap through the points they share.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace geolift::resect {

struct CameraClusters {
  std::vector<int> cluster_of_camera;        // one per camera, 0 .. k-1
  std::vector<Eigen::Vector3d> centres;      // per cluster, the mean camera centre
  std::vector<std::vector<int>> cameras_of;  // per cluster, its cameras

  int Count() const { return static_cast<int>(centres.size()); }
};

// k-means (k-means++ seeding, the best of a few attempts) of the camera centres; k is capped at
// the number of cameras. Deterministic for a seed.
CameraClusters ClusterCameras(const std::vector<Eigen::Vector3d>& camera_centres, int k,
                              uint64_t seed = 1);

}  // namespace geolift::resect
