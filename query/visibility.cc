#include "query/visibility.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "core/error.h"

namespace geolift::query {

ImageVisibility VisibilityOf(const ContextMaps& maps) {
  const size_t n = maps.Pixels();
  if (maps.feature_ids.size() != n || maps.depth_m.size() != n)
    Fail("visibility needs the depth and feature id maps of the image");
  ImageVisibility out;
  out.pixels = static_cast<int64_t>(n);
  std::unordered_map<int64_t, std::vector<float>> depths;
  for (size_t i = 0; i < n; ++i) {
    const int64_t id = maps.feature_ids[i];
    if (id < 0 || !std::isfinite(maps.depth_m[i])) continue;
    ++out.hit_pixels;
    depths[id].push_back(maps.depth_m[i]);
  }
  for (auto& [id, d] : depths) {
    FeatureVisibility f;
    f.feature_id = id;
    f.pixels = static_cast<int64_t>(d.size());
    f.share = static_cast<double>(d.size()) / static_cast<double>(n);
    f.nearest_depth_m = *std::min_element(d.begin(), d.end());
    const size_t mid = (d.size() - 1) / 2;
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(mid), d.end());
    f.median_depth_m = d[mid];
    out.features.push_back(f);
  }
  std::sort(out.features.begin(), out.features.end(),
            [](const FeatureVisibility& a, const FeatureVisibility& b) {
              return a.feature_id < b.feature_id;
            });
  return out;
}

ImageVisibility RenderVisibility(const RayScene& scene, const Eigen::Vector3d& origin_map,
                                 const PosedCamera& camera) {
  camera.camera.Check();
  RenderOptions render;
  render.range = render.normals = render.labels = false;  // depth and feature ids only
  const PixelRays rays(camera.camera);
  ContextMaps maps;
  scene.Render(rays, CamFromLocal(camera.cam_from_map, origin_map), maps, render);
  return VisibilityOf(maps);
}

void StoreVisibility(sql::Connection& conn, int64_t image_id, const ImageVisibility& v) {
  conn.Query("DELETE FROM image_visibility_runs WHERE image_id = $1", image_id);
  sql::Result run = conn.Query(
      "INSERT INTO image_visibility_runs (image_id, lift_run_id, pose_key, pixels, hit_pixels) "
      "SELECT p.id, (SELECT max(id) FROM lift_runs), pose_key(p), $2, $3 FROM posed_images p "
      "WHERE p.id = $1 AND EXISTS (SELECT 1 FROM lift_runs) RETURNING image_id",
      image_id, v.pixels, v.hit_pixels);
  if (run.Rows() == 0) Fail("posed image {} or the lift run is gone", image_id);
  if (v.features.empty()) return;
  sql::BinaryCopyWriter copy(conn,
                             "COPY image_visibility (image_id, feature_id, pixels, share, "
                             "nearest_depth_m, median_depth_m) FROM STDIN (FORMAT binary)");
  for (const FeatureVisibility& f : v.features) {
    copy.BeginRow(6);
    copy.Int32(static_cast<int32_t>(image_id));
    copy.Int64(f.feature_id);
    copy.Int32(static_cast<int32_t>(f.pixels));
    copy.Float8(f.share);
    copy.Float4(f.nearest_depth_m);
    copy.Float4(f.median_depth_m);
  }
  copy.Finish();
}

}  // namespace geolift::query
