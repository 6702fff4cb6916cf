// Guided matching of a photo against the reconstruction's points at a candidate pose, with the
// lifted model deciding which points the pose can see. The per-cluster matching that finds the
// candidates has to pass Lowe's ratio test against every point of the cluster, so where facades
// repeat it keeps the matches of whichever twin the cluster sees alone: a wrong pose before a twin
// can win on inliers. At a candidate pose the question is local instead: each keypoint against the
// few visible points that project near it. The true pose then also finds the photo's unique content
// (the ground, the ends of a row, the buildings beyond it), which the twin pose cannot.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "query/context_maps.h"
#include "resect/resection.h"

namespace geolift::resect {

struct GuidedMatchOptions {
  double radius_px = 6.0;        // a point is a candidate for keypoints this near its projection
  double ratio = 0.8;            // nearest / second nearest among the candidates of a keypoint
  double max_distance = 300.0;   // L2 of RootSIFT x 512 bytes (same keypoint ~50, unrelated ~450)
  double hidden_margin_m = 1.0;  // a point this far behind the rendered surface is hidden

  void Check() const;
};

// The model's depth as seen from the pose, at a scale of the photo (depth.width = s x photo).
struct ModelView {
  const query::ContextMaps* maps = nullptr;  // depth_m filled
  double scale = 1.0;

  // The map pixel under a photo pixel (image coordinates), or nullopt outside the image.
  std::optional<size_t> PixelOf(const Eigen::Vector2d& px) const;
  // Whether a point at depth z_m seen at photo pixel px lies further than margin_m behind the
  // model's surface there (outside the image, or where the model shows nothing: not hidden).
  bool Hides(const Eigen::Vector2d& px, double z_m, double margin_m) const;
};

struct GuidedMatches {
  std::vector<int> keypoints;  // index into the photo's keypoints
  std::vector<int> points;     // index into ResectionPoints, one per keypoint, each at most once
};

// Matches of the photo's keypoints to the points visible from cam_from_local (in front of the
// camera, inside the image, not hidden behind the model's surface).
GuidedMatches MatchGuided(const ResectionPoints& points, const Camera& camera,
                          const Rigid3d& cam_from_local, const PhotoFeatures& photo,
                          const ModelView& view, const GuidedMatchOptions& options);

}  // namespace geolift::resect
