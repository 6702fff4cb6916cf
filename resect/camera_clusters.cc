#include "resect/camera_clusters.h"

#include <algorithm>
#include <opencv2/core.hpp>

#include "core/error.h"

namespace geolift::resect {

CameraClusters ClusterCameras(const std::vector<Eigen::Vector3d>& camera_centres, int k,
                              uint64_t seed) {
  if (k < 1) FailUsage("--clusters must be at least 1, not {}", k);
  if (camera_centres.empty()) Fail("the reconstruction has no cameras to cluster");
  const int n = static_cast<int>(camera_centres.size());
  k = std::min(k, n);
  // Centred, in float (OpenCV's k-means): the spread of a site fits float's precision.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& c : camera_centres) mean += c;
  mean /= n;
  cv::Mat data(n, 3, CV_32F);
  for (int i = 0; i < n; ++i)
    for (int d = 0; d < 3; ++d)
      data.at<float>(i, d) = static_cast<float>(camera_centres[i][d] - mean[d]);
  cv::Mat labels;
  cv::RNG& rng = cv::theRNG();
  const uint64 saved = rng.state;
  rng.state = seed;
  cv::kmeans(data, k, labels,
             cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4), 5,
             cv::KMEANS_PP_CENTERS);
  rng.state = saved;

  CameraClusters out;
  out.cluster_of_camera.resize(n);
  out.centres.assign(k, Eigen::Vector3d::Zero());
  out.cameras_of.assign(k, {});
  for (int i = 0; i < n; ++i) {
    const int c = labels.at<int>(i);
    out.cluster_of_camera[i] = c;
    out.cameras_of[c].push_back(i);
    out.centres[c] += camera_centres[i];
  }
  // An empty cluster (k-means can leave one when cameras coincide) is dropped and the rest
  // renumbered.
  std::vector<int> renumber(k, -1);
  CameraClusters kept;
  kept.cluster_of_camera.resize(n);
  for (int c = 0; c < k; ++c) {
    if (out.cameras_of[c].empty()) continue;
    renumber[c] = kept.Count();
    kept.centres.push_back(out.centres[c] / static_cast<double>(out.cameras_of[c].size()));
    kept.cameras_of.push_back(out.cameras_of[c]);
  }
  for (int i = 0; i < n; ++i) kept.cluster_of_camera[i] = renumber[out.cluster_of_camera[i]];
  return kept;
}

}  // namespace geolift::resect
