// Ray casting the lifted model into posed images with Embree: per pixel depth, range, normal, label
// and feature id (ContextMaps).
//
// Embree works in float, so the scene lives in the project's local frame (CRS coordinates minus the
// project origin, metres) and a camera is moved into that frame in double precision before its
// rays are made: UTM- or RD-sized coordinates never reach the BVH.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "query/context_maps.h"

namespace geolift::query {

// Triangles to cast rays against, in the local frame, each with its feature and label.
struct SceneTriangles {
  std::vector<Eigen::Vector3d> vertices_local;
  std::vector<std::array<uint32_t, 3>> triangles;
  std::vector<int64_t> feature_ids;  // one per triangle
  std::vector<uint8_t> label_ids;    // one per triangle

  // Appends a mesh whose vertices are in the local frame.
  void Add(const std::vector<Eigen::Vector3d>& vertices,
           const std::vector<std::array<int, 3>>& mesh_triangles, int64_t feature_id,
           uint8_t label_id);
  size_t Triangles() const { return triangles.size(); }
};

// The undistorted ray direction of every pixel of one camera's intrinsics: (x, y, 1) in camera
// coordinates for pixel (u, v) through the image point (u + 0.5, v + 0.5), lens distortion undone
// exactly (Camera::CamFromImg). Computed once per intrinsics and reused for every pose.
class PixelRays {
 public:
  explicit PixelRays(const Camera& camera);
  const Camera& camera() const { return camera_; }
  // Normalised undistorted coordinates (x, y) of the pixel.
  Eigen::Vector2f At(int u, int v) const {
    if (xy_.empty())
      return {(static_cast<float>(u) + 0.5f - cx_) * inv_fx_,
              (static_cast<float>(v) + 0.5f - cy_) * inv_fy_};
    const size_t i = 2 * (static_cast<size_t>(v) * camera_.width + u);
    return {xy_[i], xy_[i + 1]};
  }
  // The normalised coordinates of pixels u0 .. u1-1 of row v into x[0 ..] and y[0 ..]: the
  // values At() gives, for the renderer's inner loop.
  void Row(int v, int u0, int u1, float* x, float* y) const {
    if (xy_.empty()) {
      const float cx = cx_, inv_fx = inv_fx_;
      const float yv = (static_cast<float>(v) + 0.5f - cy_) * inv_fy_;
      for (int u = u0; u < u1; ++u) {
        x[u - u0] = (static_cast<float>(u) + 0.5f - cx) * inv_fx;
        y[u - u0] = yv;
      }
      return;
    }
    const float* p = xy_.data() + 2 * (static_cast<size_t>(v) * camera_.width + u0);
    for (int u = u0; u < u1; ++u, p += 2) {
      x[u - u0] = p[0];
      y[u - u0] = p[1];
    }
  }
  // True when this object was built for the same intrinsics.
  bool Matches(const Camera& camera) const;

 private:
  Camera camera_;
  float cx_ = 0, cy_ = 0, inv_fx_ = 0, inv_fy_ = 0;
  std::vector<float> xy_;  // empty without distortion
};

// How rays are handed to Embree: one at a time (rtcIntersect1), in packets of 16 (rtcIntersect16,
// 4 x 4 pixel blocks), or as one stream of coherent rays per tile (rtcIntersectNp, structure of
// arrays: the default and the fastest; bench/RESULTS_render.md has the figures).
enum class RayApi { kSingle, kPacket16, kStream };

struct RenderOptions {
  bool depth = true;
  bool range = true;
  bool normals = true;
  bool labels = true;
  bool feature_ids = true;
  RayApi api = RayApi::kStream;
  int tile_px = 16;           // square tiles of rays traced together
  bool parallel = true;       // over tiles with TBB (bounded by the caller's tbb::global_control)
  uint8_t sky_label = 5;      // a ray that hits nothing and points above the horizon
  uint8_t unknown_label = 0;  // a ray that hits nothing below the horizon

  void Check() const;
};

struct RenderStats {
  int64_t rays = 0;
  int64_t hits = 0;
  double seconds = 0;
};

// The first surface one ray meets.
struct RayHit {
  double distance_m = 0;                                   // along the (unit) direction
  Eigen::Vector3d normal_local = Eigen::Vector3d::Zero();  // unit, as stored (not flipped)
  int64_t feature_id = -1;
  uint8_t label_id = 0;
};

// The scene's BVH (Embree, high build quality, static). Move-only.
class RayScene {
 public:
  explicit RayScene(const SceneTriangles& scene);
  ~RayScene();
  RayScene(RayScene&&) noexcept;
  RayScene& operator=(RayScene&&) noexcept;

  size_t Triangles() const;
  double BuildSeconds() const;

  // Renders the image of a camera whose pose maps local-frame points into it (x_cam = R x_local +
  // t). Normals are unit, in the local (= map) frame, and face the camera. The maps `options` asks
  // for are sized and every pixel of them written (reusing `maps` from frame to frame saves the
  // allocation); the others are emptied.
  RenderStats Render(const PixelRays& rays, const Rigid3d& cam_from_local, ContextMaps& maps,
                     const RenderOptions& options = {}) const;

  // One ray from a local-frame point along `direction` (normalised here), up to max_distance_m:
  // the first hit, or nullopt. For probes such as "what is under this camera".
  std::optional<RayHit> Cast(const Eigen::Vector3d& origin_local, const Eigen::Vector3d& direction,
                             double max_distance_m) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// cam_from_local for a camera posed in CRS coordinates: x_local = x_map - origin, all in doubles.
Rigid3d CamFromLocal(const Rigid3d& cam_from_map, const Eigen::Vector3d& origin_map);

}  // namespace geolift::query
