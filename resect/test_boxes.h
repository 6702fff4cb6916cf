// Closed boxes and a camera for the resect tests' scenes (plausibility_test.cc, resection_test.cc,
// guided_matching_test.cc).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "core/camera.h"
#include "query/raycaster.h"

namespace geolift::resect::test_scenes {

// A closed box as 12 triangles.
inline void AddBox(query::SceneTriangles& scene, const Eigen::Vector3d& lo,
                   const Eigen::Vector3d& hi, int64_t feature, uint8_t label) {
  std::vector<Eigen::Vector3d> v;
  for (int i = 0; i < 8; ++i)
    v.emplace_back(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
  const std::vector<std::array<int, 3>> t = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6},
                                             {0, 1, 4}, {1, 5, 4}, {2, 6, 3}, {3, 6, 7},
                                             {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  scene.Add(v, t, feature, label);
}

// 640 x 480, f = 500 px, the principal point in the middle.
inline Camera Pinhole() {
  Camera c;
  c.model = CameraModel::kPinhole;
  c.width = 640;
  c.height = 480;
  c.params = {500, 500, 320, 240};
  return c;
}

}  // namespace geolift::resect::test_scenes
