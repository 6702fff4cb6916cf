// What a posed image sees, feature by feature, from its rendered maps (feature ids and depth), and
// its storage in image_visibility (migration 0011), tied to the current lift run and the image's
// pose.
#pragma once

#include <cstdint>
#include <vector>

#include "core/camera_file.h"
#include "query/context_maps.h"
#include "query/raycaster.h"
#include "sql/connection.h"

namespace geolift::query {

struct FeatureVisibility {
  int64_t feature_id = 0;
  int64_t pixels = 0;
  double share = 0;           // of the image's pixels
  float nearest_depth_m = 0;  // the smallest z-depth among its pixels
  float median_depth_m = 0;   // the median z-depth (the lower middle value for an even count)
};

struct ImageVisibility {
  int64_t pixels = 0;                       // of the image
  int64_t hit_pixels = 0;                   // that hit the model
  std::vector<FeatureVisibility> features;  // by feature id
};

// From maps rendered with depth and feature ids (an Error otherwise).
ImageVisibility VisibilityOf(const ContextMaps& maps);

// Replaces the stored visibility of posed image `image_id` by `v`, recorded as computed from the
// latest lift run and the image's present pose. Runs in the caller's transaction.
// What `camera` sees of `scene` (whose local frame has `origin_map`): its rays with depth and
// feature ids only, as `geolift index` casts them. An Error for an unusable camera.
ImageVisibility RenderVisibility(const RayScene& scene, const Eigen::Vector3d& origin_map,
                                 const PosedCamera& camera);

void StoreVisibility(sql::Connection& conn, int64_t image_id, const ImageVisibility& v);

}  // namespace geolift::query
