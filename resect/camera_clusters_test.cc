#include "resect/camera_clusters.h"

#include <gtest/gtest.h>

#include <random>
#include <set>

#include "core/error.h"

namespace geolift::resect {
namespace {

TEST(CameraClusters, SeparateStreetsBecomeSeparateClusters) {
  std::mt19937 rng(4);
  std::normal_distribution<double> spread(0, 5);
  const std::vector<Eigen::Vector3d> streets = {{0, 0, 1.6}, {300, 0, 1.6}, {0, 300, 1.6}};
  std::vector<Eigen::Vector3d> cameras;
  for (int i = 0; i < 90; ++i)
    cameras.push_back(streets[i % 3] + Eigen::Vector3d(spread(rng), spread(rng), 0));
  const CameraClusters c = ClusterCameras(cameras, 3);
  ASSERT_EQ(c.Count(), 3);
  for (int s = 0; s < 3; ++s) {
    std::set<int> clusters;
    for (int i = s; i < 90; i += 3) clusters.insert(c.cluster_of_camera[i]);
    EXPECT_EQ(clusters.size(), 1u) << "street " << s << " split";
    EXPECT_LT((c.centres[*clusters.begin()] - streets[s]).norm(), 3.0);
    EXPECT_EQ(c.cameras_of[*clusters.begin()].size(), 30u);
  }
  const CameraClusters again = ClusterCameras(cameras, 3);
  EXPECT_EQ(again.cluster_of_camera, c.cluster_of_camera) << "deterministic";
}

TEST(CameraClusters, KIsCappedAndCoincidentCamerasLeaveNoEmptyCluster) {
  const std::vector<Eigen::Vector3d> same(4, Eigen::Vector3d(1, 2, 3));
  const CameraClusters c = ClusterCameras(same, 10);
  EXPECT_GE(c.Count(), 1);
  EXPECT_LE(c.Count(), 4);
  for (const auto& members : c.cameras_of) EXPECT_FALSE(members.empty());
  EXPECT_THROW(ClusterCameras({}, 3), Error);
  EXPECT_THROW(ClusterCameras(same, 0), UsageError);
}

}  // namespace
}  // namespace geolift::resect
