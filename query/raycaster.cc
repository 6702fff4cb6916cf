#include "query/raycaster.h"

#include <embree3/rtcore.h>
#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <string>

#include "core/error.h"

namespace geolift::query {

void SceneTriangles::Add(const std::vector<Eigen::Vector3d>& vertices,
                         const std::vector<std::array<int, 3>>& mesh_triangles, int64_t feature_id,
                         uint8_t label_id) {
  const auto base = static_cast<uint32_t>(vertices_local.size());
  vertices_local.insert(vertices_local.end(), vertices.begin(), vertices.end());
  for (const auto& t : mesh_triangles) {
    for (int k = 0; k < 3; ++k) {
      if (t[k] < 0 || static_cast<size_t>(t[k]) >= vertices.size())
        Fail("feature {}: triangle vertex index {} out of range (mesh of {} vertices)", feature_id,
             t[k], vertices.size());
    }
    triangles.push_back({base + static_cast<uint32_t>(t[0]), base + static_cast<uint32_t>(t[1]),
                         base + static_cast<uint32_t>(t[2])});
    feature_ids.push_back(feature_id);
    label_ids.push_back(label_id);
  }
}

PixelRays::PixelRays(const Camera& camera) : camera_(camera) {
  camera_.Check();
  const Eigen::Vector2d c = camera_.PrincipalPoint();
  cx_ = static_cast<float>(c.x());
  cy_ = static_cast<float>(c.y());
  inv_fx_ = static_cast<float>(1.0 / camera_.FocalX());
  inv_fy_ = static_cast<float>(1.0 / camera_.FocalY());
  if (!camera_.HasDistortion()) return;
  xy_.resize(2 * static_cast<size_t>(camera_.width) * camera_.height);
  tbb::parallel_for(0, camera_.height, [&](int v) {
    for (int u = 0; u < camera_.width; ++u) {
      const Eigen::Vector2d x = camera_.CamFromImg(Eigen::Vector2d(u + 0.5, v + 0.5));
      const size_t i = 2 * (static_cast<size_t>(v) * camera_.width + u);
      xy_[i] = static_cast<float>(x.x());
      xy_[i + 1] = static_cast<float>(x.y());
    }
  });
}

bool PixelRays::Matches(const Camera& camera) const {
  return camera.model == camera_.model && camera.width == camera_.width &&
         camera.height == camera_.height && camera.params == camera_.params;
}

void RenderOptions::Check() const {
  if (tile_px < 1 || tile_px > 256)
    FailUsage("the render tile size must be 1..256 pixels, not {}", tile_px);
}

Rigid3d CamFromLocal(const Rigid3d& cam_from_map, const Eigen::Vector3d& origin_map) {
  // x_cam = R x_map + t = R (x_local + origin) + t.
  Rigid3d out = cam_from_map;
  out.translation = cam_from_map.translation + cam_from_map.rotation * origin_map;
  return out;
}

namespace {

// Embree reports errors through a C callback: remember the first and throw after the call.
struct DeviceErrors {
  std::mutex mutex;
  std::string first;
};

void OnEmbreeError(void* user, RTCError code, const char* message) {
  auto* errors = static_cast<DeviceErrors*>(user);
  std::lock_guard<std::mutex> lock(errors->mutex);
  if (errors->first.empty())
    errors->first =
        fmt::format("Embree error {}: {}", static_cast<int>(code), message ? message : "");
}

struct DeviceDeleter {
  void operator()(RTCDevice d) const { rtcReleaseDevice(d); }
};
struct SceneDeleter {
  void operator()(RTCScene s) const { rtcReleaseScene(s); }
};
using DeviceHandle = std::unique_ptr<RTCDeviceTy, DeviceDeleter>;
using SceneHandle = std::unique_ptr<RTCSceneTy, SceneDeleter>;

// The camera's rays in the local frame: origin and, per pixel, R^T (x, y, 1).
struct CameraFrame {
  Eigen::Vector3f origin;
  Eigen::Matrix3f local_from_cam;
};

struct PixelHit {
  float t;  // along R^T (x, y, 1): the z-depth
  unsigned prim;
};

}  // namespace

struct RayScene::Impl {
  std::unique_ptr<DeviceErrors> errors = std::make_unique<DeviceErrors>();
  DeviceHandle device;
  SceneHandle scene;
  // The BVH's own frame: the local frame shifted by the centre of the scene's bounding box (in
  // doubles), so float precision does not depend on where the project origin happens to be.
  Eigen::Vector3d bvh_from_local_shift = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3f> normals;  // per triangle, unit, local frame
  std::vector<int64_t> feature_ids;
  std::vector<uint8_t> label_ids;
  double build_seconds = 0;

  void ThrowIfError(const char* what) const {
    std::lock_guard<std::mutex> lock(errors->mutex);
    if (!errors->first.empty()) Fail("{}: {}", what, errors->first);
  }
};

RayScene::RayScene(const SceneTriangles& input) : impl_(std::make_unique<Impl>()) {
  const auto start = std::chrono::steady_clock::now();
  if (input.feature_ids.size() != input.triangles.size() ||
      input.label_ids.size() != input.triangles.size())
    Fail("scene: {} triangles but {} feature ids and {} labels", input.triangles.size(),
         input.feature_ids.size(), input.label_ids.size());
  if (input.vertices_local.size() > std::numeric_limits<uint32_t>::max())
    Fail("scene: too many vertices for Embree");
  impl_->device.reset(rtcNewDevice(nullptr));
  if (!impl_->device)
    Fail("Embree: cannot create a device (error {})", static_cast<int>(rtcGetDeviceError(nullptr)));
  rtcSetDeviceErrorFunction(impl_->device.get(), OnEmbreeError, impl_->errors.get());
  impl_->scene.reset(rtcNewScene(impl_->device.get()));
  rtcSetSceneBuildQuality(impl_->scene.get(), RTC_BUILD_QUALITY_HIGH);
  rtcSetSceneFlags(impl_->scene.get(), RTC_SCENE_FLAG_NONE);

  const size_t nv = input.vertices_local.size();
  const size_t nt = input.triangles.size();
  impl_->normals.resize(nt);
  impl_->feature_ids = input.feature_ids;
  impl_->label_ids = input.label_ids;
  if (nv > 0) {
    Eigen::Vector3d lo = input.vertices_local[0], hi = lo;
    for (const auto& v : input.vertices_local) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    if (lo.allFinite() && hi.allFinite())
      impl_->bvh_from_local_shift = -((lo + hi) / 2).array().round().matrix();
  }
  const Eigen::Vector3d shift = impl_->bvh_from_local_shift;
  if (nt > 0) {
    RTCGeometry geometry = rtcNewGeometry(impl_->device.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
        geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), nv));
    auto* indices = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(
        geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), nt));
    if (!vertices || !indices) {
      rtcReleaseGeometry(geometry);
      impl_->ThrowIfError("Embree: cannot allocate the scene's buffers");
      Fail("Embree: cannot allocate the scene's buffers");
    }
    for (size_t i = 0; i < nv; ++i) {
      const Eigen::Vector3d v = input.vertices_local[i] + shift;
      if (!v.allFinite()) {
        rtcReleaseGeometry(geometry);
        Fail("scene: vertex {} is not finite", i);
      }
      vertices[3 * i] = static_cast<float>(v.x());
      vertices[3 * i + 1] = static_cast<float>(v.y());
      vertices[3 * i + 2] = static_cast<float>(v.z());
    }
    for (size_t i = 0; i < nt; ++i) {
      const auto& t = input.triangles[i];
      for (int k = 0; k < 3; ++k) {
        if (t[k] >= nv) {
          rtcReleaseGeometry(geometry);
          Fail("scene: triangle {} refers to vertex {} of {}", i, t[k], nv);
        }
        indices[3 * i + k] = t[k];
      }
      // The normal from the double-precision vertices (degenerate triangles keep a zero normal;
      // Embree never reports hits on them).
      const Eigen::Vector3d& a = input.vertices_local[t[0]];
      const Eigen::Vector3d n =
          (input.vertices_local[t[1]] - a).cross(input.vertices_local[t[2]] - a);
      const double norm = n.norm();
      impl_->normals[i] =
          norm > 0 ? Eigen::Vector3f((n / norm).cast<float>()) : Eigen::Vector3f::Zero();
    }
    rtcCommitGeometry(geometry);
    rtcAttachGeometry(impl_->scene.get(), geometry);
    rtcReleaseGeometry(geometry);
  }
  rtcCommitScene(impl_->scene.get());
  impl_->ThrowIfError("Embree: building the scene failed");
  impl_->build_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

RayScene::~RayScene() = default;
RayScene::RayScene(RayScene&&) noexcept = default;
RayScene& RayScene::operator=(RayScene&&) noexcept = default;

size_t RayScene::Triangles() const { return impl_->normals.size(); }
double RayScene::BuildSeconds() const { return impl_->build_seconds; }

RenderStats RayScene::Render(const PixelRays& rays, const Rigid3d& cam_from_local,
                             ContextMaps& maps, const RenderOptions& options) const {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const Camera& camera = rays.camera();
  const int width = camera.width, height = camera.height;
  maps.Allocate(width, height, options.depth, options.range, options.normals, options.labels,
                options.feature_ids);

  CameraFrame frame;
  const Eigen::Matrix3d local_from_cam = cam_from_local.rotation.conjugate().toRotationMatrix();
  const Eigen::Vector3d centre = cam_from_local.Origin();
  if (!centre.allFinite() || !local_from_cam.allFinite())
    Fail("render: the camera pose is not finite");
  frame.origin = (centre + impl_->bvh_from_local_shift).cast<float>();
  frame.local_from_cam = local_from_cam.cast<float>();
  const Impl& impl = *impl_;
  RTCScene scene = impl.scene.get();
  const bool empty = impl.normals.empty();

  auto direction = [&](int u, int v, Eigen::Vector2f* xy) {
    *xy = rays.At(u, v);
    return Eigen::Vector3f(frame.local_from_cam.col(0) * xy->x() +
                           frame.local_from_cam.col(1) * xy->y() + frame.local_from_cam.col(2));
  };
  // Writes one pixel's outputs from its hit (prim == RTC_INVALID_GEOMETRY_ID: none).
  auto store = [&](int u, int v, const Eigen::Vector2f& xy, const Eigen::Vector3f& d,
                   const PixelHit& hit, int64_t& hits) {
    const size_t i = static_cast<size_t>(v) * width + u;
    if (hit.prim == RTC_INVALID_GEOMETRY_ID) {
      if (options.labels) maps.labels[i] = d.z() > 0 ? options.sky_label : options.unknown_label;
      return;
    }
    ++hits;
    if (options.depth) maps.depth_m[i] = hit.t;
    if (options.range)
      maps.range_m[i] = hit.t * std::sqrt(xy.x() * xy.x() + xy.y() * xy.y() + 1.0f);
    if (options.normals) {
      Eigen::Vector3f n = impl.normals[hit.prim];
      if (n.dot(d) > 0) n = -n;
      maps.normals_map[3 * i] = n.x();
      maps.normals_map[3 * i + 1] = n.y();
      maps.normals_map[3 * i + 2] = n.z();
    }
    if (options.labels) maps.labels[i] = impl.label_ids[hit.prim];
    if (options.feature_ids) maps.feature_ids[i] = impl.feature_ids[hit.prim];
  };

  const int tile = options.tile_px;
  std::atomic<int64_t> total_hits{0};
  auto render_tile = [&](int u0, int u1, int v0, int v1) {
    int64_t hits = 0;
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    if (options.api == RayApi::kSingle || empty) {
      for (int v = v0; v < v1; ++v) {
        for (int u = u0; u < u1; ++u) {
          Eigen::Vector2f xy;
          const Eigen::Vector3f d = direction(u, v, &xy);
          PixelHit hit{0, RTC_INVALID_GEOMETRY_ID};
          if (!empty) {
            RTCRayHit rh;
            rh.ray.org_x = frame.origin.x();
            rh.ray.org_y = frame.origin.y();
            rh.ray.org_z = frame.origin.z();
            rh.ray.dir_x = d.x();
            rh.ray.dir_y = d.y();
            rh.ray.dir_z = d.z();
            rh.ray.tnear = 0;
            rh.ray.tfar = std::numeric_limits<float>::infinity();
            rh.ray.time = 0;
            rh.ray.mask = 0xFFFFFFFF;
            rh.ray.id = 0;
            rh.ray.flags = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(scene, &context, &rh);
            if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) hit = {rh.ray.tfar, rh.hit.primID};
          }
          store(u, v, xy, d, hit, hits);
        }
      }
    } else if (options.api == RayApi::kStream) {
      context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
      thread_local std::vector<RTCRayHit> stream;
      thread_local std::vector<Eigen::Vector2f> xys;
      const int n = (u1 - u0) * (v1 - v0);
      stream.resize(n);
      xys.resize(n);
      int k = 0;
      for (int v = v0; v < v1; ++v) {
        for (int u = u0; u < u1; ++u, ++k) {
          const Eigen::Vector3f d = direction(u, v, &xys[k]);
          RTCRayHit& rh = stream[k];
          rh.ray.org_x = frame.origin.x();
          rh.ray.org_y = frame.origin.y();
          rh.ray.org_z = frame.origin.z();
          rh.ray.dir_x = d.x();
          rh.ray.dir_y = d.y();
          rh.ray.dir_z = d.z();
          rh.ray.tnear = 0;
          rh.ray.tfar = std::numeric_limits<float>::infinity();
          rh.ray.time = 0;
          rh.ray.mask = 0xFFFFFFFF;
          rh.ray.id = static_cast<unsigned>(k);
          rh.ray.flags = 0;
          rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
          rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
        }
      }
      rtcIntersect1M(scene, &context, stream.data(), static_cast<unsigned>(n), sizeof(RTCRayHit));
      k = 0;
      for (int v = v0; v < v1; ++v) {
        for (int u = u0; u < u1; ++u, ++k) {
          const RTCRayHit& rh = stream[k];
          const Eigen::Vector3f d(rh.ray.dir_x, rh.ray.dir_y, rh.ray.dir_z);
          const PixelHit hit = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID
                                   ? PixelHit{rh.ray.tfar, rh.hit.primID}
                                   : PixelHit{0, RTC_INVALID_GEOMETRY_ID};
          store(u, v, xys[k], d, hit, hits);
        }
      }
    } else {  // packets of 16 rays: rows of the tile in runs of 16
      context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
      for (int v = v0; v < v1; ++v) {
        for (int ub = u0; ub < u1; ub += 16) {
          alignas(64) RTCRayHit16 packet;
          alignas(64) int valid[16];
          Eigen::Vector2f xys[16];
          Eigen::Vector3f ds[16];
          const int count = std::min(16, u1 - ub);
          for (int j = 0; j < 16; ++j) {
            valid[j] = j < count ? -1 : 0;
            const int u = std::min(ub + j, u1 - 1);
            ds[j] = direction(u, v, &xys[j]);
            packet.ray.org_x[j] = frame.origin.x();
            packet.ray.org_y[j] = frame.origin.y();
            packet.ray.org_z[j] = frame.origin.z();
            packet.ray.dir_x[j] = ds[j].x();
            packet.ray.dir_y[j] = ds[j].y();
            packet.ray.dir_z[j] = ds[j].z();
            packet.ray.tnear[j] = 0;
            packet.ray.tfar[j] = std::numeric_limits<float>::infinity();
            packet.ray.time[j] = 0;
            packet.ray.mask[j] = 0xFFFFFFFF;
            packet.ray.id[j] = static_cast<unsigned>(j);
            packet.ray.flags[j] = 0;
            packet.hit.geomID[j] = RTC_INVALID_GEOMETRY_ID;
            packet.hit.primID[j] = RTC_INVALID_GEOMETRY_ID;
          }
          rtcIntersect16(valid, scene, &context, &packet);
          for (int j = 0; j < count; ++j) {
            const PixelHit hit = packet.hit.geomID[j] != RTC_INVALID_GEOMETRY_ID
                                     ? PixelHit{packet.ray.tfar[j], packet.hit.primID[j]}
                                     : PixelHit{0, RTC_INVALID_GEOMETRY_ID};
            store(ub + j, v, xys[j], ds[j], hit, hits);
          }
        }
      }
    }
    total_hits += hits;
  };

  const int tiles_u = (width + tile - 1) / tile, tiles_v = (height + tile - 1) / tile;
  auto run = [&](int tu, int tv) {
    const int u0 = tu * tile, v0 = tv * tile;
    render_tile(u0, std::min(width, u0 + tile), v0, std::min(height, v0 + tile));
  };
  if (options.parallel) {
    tbb::parallel_for(tbb::blocked_range2d<int>(0, tiles_v, 0, tiles_u),
                      [&](const tbb::blocked_range2d<int>& r) {
                        for (int tv = r.rows().begin(); tv < r.rows().end(); ++tv)
                          for (int tu = r.cols().begin(); tu < r.cols().end(); ++tu) run(tu, tv);
                      });
  } else {
    for (int tv = 0; tv < tiles_v; ++tv)
      for (int tu = 0; tu < tiles_u; ++tu) run(tu, tv);
  }
  impl.ThrowIfError("Embree: ray casting failed");
  RenderStats stats;
  stats.rays = static_cast<int64_t>(width) * height;
  stats.hits = total_hits;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace geolift::query
