// Resection of one photo against a reconstruction, with the map's veto (the paper's section 3):
// the photo's SIFT matched, cluster by cluster, to the points seen from that cluster's cameras; a
// pose per cluster by RANSAC P3P; each candidate tested against the lifted model (plausibility.h)
// and, beyond the paper, by rendering the model into the pose: a pose whose inlier points lie far
// behind the walls it would see, or in its sky, is contradicted by its own matches. The plausible
// candidate with the most guided matches at its pose (the photo's keypoints matched to the points
// the model lets the pose see) wins, else the one with most inliers; every candidate is reported
// with why it lost.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "query/raycaster.h"
#include "resect/absolute_pose.h"
#include "resect/camera_clusters.h"
#include "resect/descriptor_match.h"
#include "resect/plausibility.h"
#include "resect/twin_shifts.h"

namespace geolift::resect {

// What a resection needs of a reconstruction, in the project's local frame.
struct ResectionPoints {
  std::vector<Eigen::Vector3d> points_local;          // per 3D point
  std::vector<uint8_t> descriptors;                   // per point, kSiftDims uint8 RootSIFT
  std::vector<std::vector<int>> cameras_of_point;     // per point, the cameras observing it
  std::vector<Eigen::Vector3d> camera_centres_local;  // per camera

  // Throws Error when the sizes disagree or a camera index is out of range.
  void Check() const;
};

// The points and their descriptor indexes per camera cluster, built once for many photos.
class ResectionModel {
 public:
  ResectionModel(ResectionPoints points, int clusters, const MatchOptions& match = {});

  const ResectionPoints& points() const { return points_; }
  const CameraClusters& clusters() const { return clusters_; }
  int ClusterCount() const { return clusters_.Count(); }
  // The points seen from cluster c, and the index of their descriptors.
  const std::vector<int>& PointsOf(int c) const { return points_of_[c]; }
  const DescriptorIndex& IndexOf(int c) const { return indexes_[c]; }
  // The offsets between repeated facades (twin_shifts.h: RepeatOffsets), none where nothing
  // repeats.
  const std::vector<Eigen::Vector3d>& Repeats() const { return repeats_; }

 private:
  ResectionPoints points_;
  std::vector<Eigen::Vector3d> repeats_;
  CameraClusters clusters_;
  std::vector<std::vector<int>> points_of_;
  std::vector<DescriptorIndex> indexes_;
};

// A photo's keypoints (COLMAP's image coordinates) and their descriptors (uint8 RootSIFT).
struct PhotoFeatures {
  std::vector<Eigen::Vector2d> keypoints_px;
  std::vector<uint8_t> descriptors;
};

struct ResectionOptions {
  AbsolutePoseOptions pose;
  GisCheckOptions gis;
  bool use_gis = true;       // --no-gis: the plausibility test and the render check are off
  bool render_check = true;  // reject poses whose inliers contradict the rendered model
  double max_contradicted_share = 0.25;  // of inliers behind walls or in the sky
  double behind_wall_margin_m = 1.0;     // a point this far behind the rendered surface is hidden
  int render_width_px = 256;             // the check renders at this width (height by aspect)
  // Beyond the render check: each plausible pose is scored by guided matching against the points
  // the model lets it see (guided_matching.h), and the best score wins instead of the most
  // inliers; repeated facades no longer decide by which twin a cluster happens to see alone.
  bool guided_verification = true;
  double guided_radius_px = 6.0;
  // With the map on: each candidate is also tried moved by each of the model's repeat offsets
  // either way (twin_shifts.h), poses the photo cannot tell from it, and the map's tests choose
  // among all of them. (Without the map there is nothing to choose them by: none are tried.)
  bool twin_shifts = true;
  // A prior on where the photo was taken (EXIF GPS, in the local frame): clusters whose centre is
  // further than prior_radius_m from it are not tried.
  std::optional<Eigen::Vector2d> prior_local;
  double prior_radius_m = 150;

  void Check() const;
};

struct ClusterCandidate {
  int cluster = 0;
  int matches = 0;
  bool pose_found = false;
  int inliers = 0;
  double mean_error_px = 0;
  Rigid3d cam_from_local;
  std::optional<GisCheck> gis;
  double contradicted_share = 0;        // of its inliers, from the render check
  std::optional<int> verified_matches;  // guided matches at the pose, when verified
  // A twin-shifted candidate: the cluster's own candidate moved by this offset (local frame).
  std::optional<Eigen::Vector3d> twin_shift_local;
  std::string verdict;  // "chosen", "plausible", "no pose", "too far from the prior",
                        // a GisCheck verdict name, "contradicted by the model"
  std::string reason;
};

struct ResectionResult {
  bool posed = false;
  int cluster = -1;
  Rigid3d cam_from_local;
  int inliers = 0;
  double mean_error_px = 0;
  int keypoints = 0;
  std::vector<ClusterCandidate> candidates;  // one per cluster tried
  std::string reason;                        // why no pose, when none
};

// `scene` and `building_labels` are the lifted model; with use_gis, scene must not be null.
ResectionResult Resect(const ResectionModel& model, const Camera& camera,
                       const PhotoFeatures& photo, const query::RayScene* scene,
                       const std::set<int>& building_labels, const ResectionOptions& options);

}  // namespace geolift::resect
