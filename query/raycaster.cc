#include "query/raycaster.h"

#include <embree3/rtcore.h>
#include <sys/mman.h>
#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <atomic>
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

namespace {

// Embree takes only finite rays (an assertion aborts the process on others): the normalised
// coordinates of every pixel must be finite and well inside float's range. 1e6 is a field of view
// of 179.9999 degrees; a principal point 1e300 px away, or a distortion whose inverse diverges,
// gives rays past it, and the camera is refused instead.
constexpr double kMaxNormalisedCoordinate = 1e6;

bool UsableRay(double x, double y) {
  return std::abs(x) <= kMaxNormalisedCoordinate && std::abs(y) <= kMaxNormalisedCoordinate;
}

// A distortion the renderer can undo: on a grid over the image (borders included), undistorting
// a pixel and distorting it back lands within 0.01 px. Checked before the rays of every pixel are
// computed, since Newton's method spends its iterations on each pixel of a distortion that cannot
// be inverted (seconds of CPU for one camera), and may end on rays that are not finite.
void CheckDistortionInvertible(const Camera& camera) {
  constexpr int kSteps = 16;
  for (int i = 0; i <= kSteps; ++i) {
    for (int j = 0; j <= kSteps; ++j) {
      const Eigen::Vector2d pixel(camera.width * static_cast<double>(i) / kSteps,
                                  camera.height * static_cast<double>(j) / kSteps);
      const Eigen::Vector2d x = camera.CamFromImg(pixel);
      if (!UsableRay(x.x(), x.y()) || (camera.ImgFromCam(x.homogeneous()) - pixel).norm() > 0.01) {
        Fail(
            "the camera's distortion cannot be undone at pixel ({:.0f}, {:.0f}): its "
            "coefficients are out of any real lens's range",
            pixel.x(), pixel.y());
      }
    }
  }
}

}  // namespace

PixelRays::PixelRays(const Camera& camera) : camera_(camera) {
  camera_.Check();
  if (camera_.HasDistortion()) CheckDistortionInvertible(camera_);
  // Without distortion the rays are linear in the pixel: the corners bound them all.
  const Eigen::Vector2d pp = camera_.PrincipalPoint();
  for (const double u : {0.0, static_cast<double>(camera_.width)}) {
    for (const double v : {0.0, static_cast<double>(camera_.height)}) {
      if (!UsableRay((u - pp.x()) / camera_.FocalX(), (v - pp.y()) / camera_.FocalY())) {
        Fail(
            "the camera's pixel ({:.0f}, {:.0f}) has no usable ray: the focal length or "
            "principal point is out of any real camera's range",
            u, v);
      }
    }
  }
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
  for (size_t i = 0; i < xy_.size(); i += 2) {
    if (!UsableRay(xy_[i], xy_[i + 1])) {
      const size_t pixel = i / 2;
      Fail(
          "the camera's pixel ({}, {}) has no usable ray: its distortion is out of any real "
          "lens's range",
          pixel % camera_.width, pixel / camera_.width);
    }
  }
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

}  // namespace

struct RayScene::Impl {
  std::unique_ptr<DeviceErrors> errors = std::make_unique<DeviceErrors>();
  DeviceHandle device;
  SceneHandle scene;
  // The BVH's own frame: the local frame shifted by the centre of the scene's bounding box (in
  // doubles), so float precision does not depend on where the project origin happens to be.
  Eigen::Vector3d bvh_from_local_shift = Eigen::Vector3d::Zero();
  // Per triangle, unit, local frame; (x, y, z, 0) so that the renderer moves one in one 16-byte
  // load and store.
  std::vector<Eigen::Vector4f> normals;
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
      impl_->normals[i] = Eigen::Vector4f::Zero();
      if (norm > 0) impl_->normals[i].head<3>() = (n / norm).cast<float>();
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

namespace {

// New memory for a map: backed by transparent huge pages where the kernel allows them (a 1080p
// frame's maps are 15,000 pages of 4 KiB, and the first touch of each is a page fault: 0.15 s per
// frame on the virtual machine of bench/RESULTS.md, "Render and context", 0.03 s with huge pages),
// and faulted in by the kernel (MADV_POPULATE_WRITE, two halves in parallel) rather than page by
// page by the memset that sizes the vector. Both are advice: a kernel without them changes nothing.
void PrepareMemory(void* data, size_t bytes) {
#if defined(__linux__)
  const uintptr_t page = 4096, huge = uintptr_t{2} << 20;
  const uintptr_t begin = reinterpret_cast<uintptr_t>(data), end = begin + bytes;
  const uintptr_t hb = (begin + huge - 1) & ~(huge - 1), he = end & ~(huge - 1);
  if (he > hb) ::madvise(reinterpret_cast<void*>(hb), he - hb, MADV_HUGEPAGE);
#if defined(MADV_POPULATE_WRITE)
  const uintptr_t pb = (begin + page - 1) & ~(page - 1), pe = end & ~(page - 1);
  if (pe > pb) {
    const uintptr_t mid = (pb + (pe - pb) / 2) & ~(page - 1);
    tbb::parallel_invoke(
        [&] { ::madvise(reinterpret_cast<void*>(pb), mid - pb, MADV_POPULATE_WRITE); },
        [&] { ::madvise(reinterpret_cast<void*>(mid), pe - mid, MADV_POPULATE_WRITE); });
  }
#endif
#else
  (void)data;
  (void)bytes;
#endif
}

// Sizes `v` to n elements (their values are all overwritten by the render) or empties it.
template <typename T>
void SizeMap(std::vector<T>& v, bool wanted, size_t n) {
  if (!wanted) {
    v.clear();
  } else if (v.size() != n) {
    v.clear();
    if (v.capacity() < n) {
      v.reserve(n);
      PrepareMemory(v.data(), n * sizeof(T));
    }
    v.resize(n);
  }
}

// One ray for rtcIntersect1, from tnear 0 to tfar, no hit yet.
RTCRayHit SingleRay(float ox, float oy, float oz, float dx, float dy, float dz, float tfar) {
  RTCRayHit rh;
  rh.ray.org_x = ox;
  rh.ray.org_y = oy;
  rh.ray.org_z = oz;
  rh.ray.tnear = 0;
  rh.ray.dir_x = dx;
  rh.ray.dir_y = dy;
  rh.ray.dir_z = dz;
  rh.ray.time = 0;
  rh.ray.tfar = tfar;
  rh.ray.mask = 0xFFFFFFFF;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  return rh;
}

// rtcIntersectNp wants every ray component array aligned to 16 bytes: std::vector's are.
static_assert(__STDCPP_DEFAULT_NEW_ALIGNMENT__ >= 16);

// One thread's rays for one tile, in structure-of-arrays form (what rtcIntersectNp reads, and
// what the output loops read without strides), kept across tiles and frames. The fields Embree
// never writes and that do not change (tnear, time, mask, id, flags) are set once; the origin
// once per camera.
struct TileScratch {
  size_t capacity = 0;
  std::vector<float> org_x, org_y, org_z, tnear, dir_x, dir_y, dir_z, time, tfar;
  std::vector<unsigned> mask, id, flags;
  std::vector<float> ng_x, ng_y, ng_z, hit_u, hit_v;
  std::vector<unsigned> prim, geom, inst;
  std::vector<float> length;  // |(x, y, 1)| of each ray, for the range
  Eigen::Vector3f origin = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());

  void Reserve(size_t n) {
    if (n <= capacity) return;
    for (auto* v : {&org_x, &org_y, &org_z, &dir_x, &dir_y, &dir_z, &tfar, &ng_x, &ng_y, &ng_z,
                    &hit_u, &hit_v, &length})
      v->resize(n);
    tnear.assign(n, 0.0f);
    time.assign(n, 0.0f);
    mask.assign(n, 0xFFFFFFFFu);
    flags.assign(n, 0u);
    id.resize(n);
    for (size_t k = 0; k < n; ++k) id[k] = static_cast<unsigned>(k);
    prim.resize(n);
    geom.resize(n);
    inst.resize(n);
    capacity = n;
    origin = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
  }
  RTCRayHitNp Pointers() {
    RTCRayHitNp p;
    p.ray = {org_x.data(), org_y.data(), org_z.data(), tnear.data(), dir_x.data(), dir_y.data(),
             dir_z.data(), time.data(),  tfar.data(),  mask.data(),  id.data(),    flags.data()};
    p.hit.Ng_x = ng_x.data();
    p.hit.Ng_y = ng_y.data();
    p.hit.Ng_z = ng_z.data();
    p.hit.u = hit_u.data();
    p.hit.v = hit_v.data();
    p.hit.primID = prim.data();
    p.hit.geomID = geom.data();
    for (int l = 0; l < RTC_MAX_INSTANCE_LEVEL_COUNT; ++l) p.hit.instID[l] = inst.data();
    return p;
  }
};

}  // namespace

std::optional<RayHit> RayScene::Cast(const Eigen::Vector3d& origin_local,
                                     const Eigen::Vector3d& direction,
                                     double max_distance_m) const {
  const double length = direction.norm();
  if (!(length > 0) || !std::isfinite(length) || !(max_distance_m > 0))
    Fail("a ray needs a non-zero finite direction and a positive length");
  const Eigen::Vector3f org = (origin_local + impl_->bvh_from_local_shift).cast<float>();
  const Eigen::Vector3f dir = (direction / length).cast<float>();
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh = SingleRay(org.x(), org.y(), org.z(), dir.x(), dir.y(), dir.z(),
                           static_cast<float>(std::min(max_distance_m, 1e30)));
  rtcIntersect1(impl_->scene.get(), &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::nullopt;
  const uint32_t prim = rh.hit.primID;
  RayHit hit;
  hit.distance_m = rh.ray.tfar;
  hit.normal_local = impl_->normals[prim].head<3>().cast<double>();
  hit.feature_id = impl_->feature_ids[prim];
  hit.label_id = impl_->label_ids[prim];
  return hit;
}

namespace {

// Everything a tile reads, by value: the hot loops keep it in registers (their byte stores into
// the label map may alias anything reached through a reference).
struct TileInputs {
  RTCScene scene;
  bool empty;
  RayApi api;
  size_t width;
  int block;  // the order of the rays in a tile: block x block squares, each row by row
  Eigen::Vector3f origin;
  float r00, r01, r02, r10, r11, r12, r20, r21, r22;  // local_from_cam
  const PixelRays* rays;
  const Eigen::Vector4f* normals;
  const uint8_t* label_ids;
  const int64_t* feature_ids;
  float* depth_out;
  float* range_out;
  float* normal_out;
  uint8_t* label_out;
  int64_t* feature_out;
  uint8_t sky_label, unknown_label;
};

// A tile's rays in runs of neighbouring pixels of one row: run (v, ua, ub, k) holds rays
// k .. k + ub - ua. Blocks of `block` x `block` pixels, each row by row.
struct TileRuns {
  int u0, u1, v0, v1, block;

  size_t Rays() const { return static_cast<size_t>(u1 - u0) * static_cast<size_t>(v1 - v0); }
  template <typename F>
  void ForEach(F&& f) const {
    size_t k = 0;
    for (int bv = v0; bv < v1; bv += block) {
      for (int bu = u0; bu < u1; bu += block) {
        const int ue = std::min(u1, bu + block), ve = std::min(v1, bv + block);
        for (int v = bv; v < ve; ++v) {
          f(v, bu, ue, k);
          k += static_cast<size_t>(ue - bu);
        }
      }
    }
  }
};

// 1. The rays: the origin (once per camera), and per pixel the direction R (x, y, 1), with
// |(x, y, 1)| when the range is wanted.
void MakeRays(const TileInputs in, const TileRuns& runs, TileScratch& s) {
  if (s.origin != in.origin) {
    std::fill(s.org_x.begin(), s.org_x.end(), in.origin.x());
    std::fill(s.org_y.begin(), s.org_y.end(), in.origin.y());
    std::fill(s.org_z.begin(), s.org_z.end(), in.origin.z());
    s.origin = in.origin;
  }
  float* const dx = s.dir_x.data();
  float* const dy = s.dir_y.data();
  float* const dz = s.dir_z.data();
  float* const tfar = s.tfar.data();
  unsigned* const geom = s.geom.data();
  float* const length = s.length.data();
  const bool with_length = in.range_out != nullptr;
  const float inf = std::numeric_limits<float>::infinity();
  // x and y of the run first (into dx, dy), then the directions in place.
  runs.ForEach([&](int v, int ua, int ub, size_t k) {
    in.rays->Row(v, ua, ub, dx + k, dy + k);
    const size_t e = k + static_cast<size_t>(ub - ua);
    for (size_t j = k; j < e; ++j) {
      const float x = dx[j], y = dy[j];
      if (with_length) length[j] = std::sqrt(x * x + y * y + 1.0f);
      dx[j] = in.r00 * x + in.r01 * y + in.r02;
      dy[j] = in.r10 * x + in.r11 * y + in.r12;
      dz[j] = in.r20 * x + in.r21 * y + in.r22;
      tfar[j] = inf;
      geom[j] = RTC_INVALID_GEOMETRY_ID;
    }
  });
}

// The cache lines of the tile's outputs, fetched while Embree traces (the stores of the outputs
// then find them in the cache instead of each waiting for memory).
void PrefetchOutputs(const TileInputs in, const TileRuns& runs) {
  auto prefetch = [](const void* begin, size_t bytes) {
    const char* p = static_cast<const char*>(begin);
    const char* end = p + bytes;
    for (p = reinterpret_cast<const char*>(reinterpret_cast<uintptr_t>(p) & ~uintptr_t{63});
         p < end; p += 64)
      __builtin_prefetch(p, 1, 3);
  };
  runs.ForEach([&](int v, int ua, int ub, size_t) {
    const size_t i = static_cast<size_t>(v) * in.width + ua, len = ub - ua;
    if (in.depth_out) prefetch(in.depth_out + i, len * sizeof(float));
    if (in.range_out) prefetch(in.range_out + i, len * sizeof(float));
    if (in.normal_out) prefetch(in.normal_out + 3 * i, 3 * len * sizeof(float));
    if (in.label_out) prefetch(in.label_out + i, len);
    if (in.feature_out) prefetch(in.feature_out + i, len * sizeof(int64_t));
  });
}

void TraceSingleRays(RTCScene scene, RTCIntersectContext& context, TileScratch& s, size_t n) {
  for (size_t j = 0; j < n; ++j) {
    RTCRayHit rh = SingleRay(s.org_x[j], s.org_y[j], s.org_z[j], s.dir_x[j], s.dir_y[j], s.dir_z[j],
                             s.tfar[j]);
    rtcIntersect1(scene, &context, &rh);
    s.tfar[j] = rh.ray.tfar;
    s.geom[j] = rh.hit.geomID;
    s.prim[j] = rh.hit.primID;
  }
}

// Packets of 16 consecutive rays: the 4 x 4 blocks (partial ones at the edges).
void TracePackets16(RTCScene scene, RTCIntersectContext& context, TileScratch& s, size_t n) {
  for (size_t b = 0; b < n; b += 16) {
    alignas(64) RTCRayHit16 packet;
    alignas(64) int valid[16];
    const size_t count = std::min<size_t>(16, n - b);
    for (size_t j = 0; j < 16; ++j) {
      const size_t r = b + std::min(j, count - 1);
      valid[j] = j < count ? -1 : 0;
      packet.ray.org_x[j] = s.org_x[r];
      packet.ray.org_y[j] = s.org_y[r];
      packet.ray.org_z[j] = s.org_z[r];
      packet.ray.dir_x[j] = s.dir_x[r];
      packet.ray.dir_y[j] = s.dir_y[r];
      packet.ray.dir_z[j] = s.dir_z[r];
      packet.ray.tnear[j] = 0;
      packet.ray.tfar[j] = s.tfar[r];
      packet.ray.time[j] = 0;
      packet.ray.mask[j] = 0xFFFFFFFF;
      packet.ray.id[j] = static_cast<unsigned>(j);
      packet.ray.flags[j] = 0;
      packet.hit.geomID[j] = RTC_INVALID_GEOMETRY_ID;
      packet.hit.primID[j] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect16(valid, scene, &context, &packet);
    for (size_t j = 0; j < count; ++j) {
      s.tfar[b + j] = packet.ray.tfar[j];
      s.geom[b + j] = packet.hit.geomID[j];
      s.prim[b + j] = packet.hit.primID[j];
    }
  }
}

// 2. Embree: tfar, geom and prim of every ray.
void Trace(const TileInputs in, TileScratch& s, size_t n) {
  if (in.empty) return;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  if (in.api == RayApi::kSingle) {
    TraceSingleRays(in.scene, context, s, n);
    return;
  }
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  if (in.api == RayApi::kPacket16) {
    TracePackets16(in.scene, context, s, n);
  } else {
    const RTCRayHitNp p = s.Pointers();
    rtcIntersectNp(in.scene, &context, &p, static_cast<unsigned>(n));
  }
}

// 3. The outputs, one map at a time, run by run; every pixel is written, misses too (NaN, 0, -1,
// sky or unknown).
constexpr float kNoHit = std::numeric_limits<float>::quiet_NaN();

void WriteDepth(float* const out, const size_t width, const TileRuns& runs, const TileScratch& s) {
  const float* const tfar = s.tfar.data();
  const unsigned* const geom = s.geom.data();
  runs.ForEach([&](int v, int ua, int ub, size_t k) {
    float* const o = out + static_cast<size_t>(v) * width + ua - k;
    for (size_t j = k, e = k + (ub - ua); j < e; ++j)
      o[j] = geom[j] != RTC_INVALID_GEOMETRY_ID ? tfar[j] : kNoHit;
  });
}

void WriteRange(float* const out, const size_t width, const TileRuns& runs, const TileScratch& s) {
  const float* const tfar = s.tfar.data();
  const unsigned* const geom = s.geom.data();
  const float* const length = s.length.data();
  runs.ForEach([&](int v, int ua, int ub, size_t k) {
    float* const o = out + static_cast<size_t>(v) * width + ua - k;
    for (size_t j = k, e = k + (ub - ua); j < e; ++j)
      o[j] = geom[j] != RTC_INVALID_GEOMETRY_ID ? tfar[j] * length[j] : kNoHit;
  });
}

// The hit triangle's normal, turned to face the camera.
void WriteNormals(float* const out, const size_t width, const Eigen::Vector4f* const normals,
                  const TileRuns& runs, const TileScratch& s) {
  const unsigned* const geom = s.geom.data();
  const unsigned* const prim = s.prim.data();
  const float* const dx = s.dir_x.data();
  const float* const dy = s.dir_y.data();
  const float* const dz = s.dir_z.data();
  runs.ForEach([&](int v, int ua, int ub, size_t k) {
    float* o = out + 3 * (static_cast<size_t>(v) * width + ua);
    const size_t e = k + static_cast<size_t>(ub - ua);
    for (size_t j = k; j < e; ++j, o += 3) {
      const Eigen::Vector4f* nrm = nullptr;
      bool flip = false;
      if (geom[j] != RTC_INVALID_GEOMETRY_ID) {
        nrm = &normals[prim[j]];
        flip = nrm->x() * dx[j] + nrm->y() * dy[j] + nrm->z() * dz[j] > 0;
      }
#if defined(__SSE2__)
      // One 16-byte store per pixel; its 4th float is the next pixel's first, which the next
      // iteration writes. The run's last pixel is written float by float.
      if (j + 1 < e) {
        __m128 n4 = nrm ? _mm_load_ps(nrm->data()) : _mm_setzero_ps();
        if (flip) n4 = _mm_xor_ps(n4, _mm_set1_ps(-0.0f));
        _mm_storeu_ps(o, n4);
        continue;
      }
#endif
      if (!nrm) {
        o[0] = o[1] = o[2] = 0;
      } else {
        o[0] = flip ? -nrm->x() : nrm->x();
        o[1] = flip ? -nrm->y() : nrm->y();
        o[2] = flip ? -nrm->z() : nrm->z();
      }
    }
  });
}

// A miss is sky above the horizon, unknown below it.
void WriteLabels(uint8_t* const out, const size_t width, const uint8_t* const label_ids,
                 const uint8_t sky_label, const uint8_t unknown_label, const TileRuns& runs,
                 const TileScratch& s) {
  const unsigned* const geom = s.geom.data();
  const unsigned* const prim = s.prim.data();
  const float* const dz = s.dir_z.data();
  runs.ForEach([&](int v, int ua, int ub, size_t k) {
    uint8_t* const o = out + static_cast<size_t>(v) * width + ua - k;
    for (size_t j = k, e = k + (ub - ua); j < e; ++j)
      o[j] = geom[j] != RTC_INVALID_GEOMETRY_ID ? label_ids[prim[j]]
             : dz[j] > 0                        ? sky_label
                                                : unknown_label;
  });
}

void WriteFeatureIds(int64_t* const out, const size_t width, const int64_t* const feature_ids,
                     const TileRuns& runs, const TileScratch& s) {
  const unsigned* const geom = s.geom.data();
  const unsigned* const prim = s.prim.data();
  runs.ForEach([&](int v, int ua, int ub, size_t k) {
    int64_t* const o = out + static_cast<size_t>(v) * width + ua - k;
    for (size_t j = k, e = k + (ub - ua); j < e; ++j)
      o[j] = geom[j] != RTC_INVALID_GEOMETRY_ID ? feature_ids[prim[j]] : -1;
  });
}

// One tile: its rays, Embree, every requested map; returns the hits.
int64_t RenderTile(const TileInputs in, const TileRuns runs, TileScratch& s) {
  const size_t n = runs.Rays();
  s.Reserve(n);
  MakeRays(in, runs, s);
  PrefetchOutputs(in, runs);
  Trace(in, s, n);
  int64_t hits = 0;
  for (size_t j = 0; j < n; ++j) hits += s.geom[j] != RTC_INVALID_GEOMETRY_ID;
  if (in.depth_out) WriteDepth(in.depth_out, in.width, runs, s);
  if (in.range_out) WriteRange(in.range_out, in.width, runs, s);
  if (in.normal_out) WriteNormals(in.normal_out, in.width, in.normals, runs, s);
  if (in.label_out)
    WriteLabels(in.label_out, in.width, in.label_ids, in.sky_label, in.unknown_label, runs, s);
  if (in.feature_out) WriteFeatureIds(in.feature_out, in.width, in.feature_ids, runs, s);
  return hits;
}

}  // namespace

RenderStats RayScene::Render(const PixelRays& rays, const Rigid3d& cam_from_local,
                             ContextMaps& maps, const RenderOptions& options) const {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const Camera& camera = rays.camera();
  const int width = camera.width, height = camera.height;
  const size_t pixels = static_cast<size_t>(width) * static_cast<size_t>(height);

  CameraFrame frame;
  const Eigen::Matrix3d local_from_cam = cam_from_local.rotation.conjugate().toRotationMatrix();
  const Eigen::Vector3d centre = cam_from_local.Origin();
  if (!centre.allFinite() || !local_from_cam.allFinite())
    Fail("render: the camera pose is not finite");
  frame.origin = (centre + impl_->bvh_from_local_shift).cast<float>();
  frame.local_from_cam = local_from_cam.cast<float>();

  // The maps: sized, not filled. Every pixel of every requested map is written by the tiles
  // below (hit or not), so a ContextMaps reused frame after frame (as RenderContextBatch does)
  // costs no allocation and no pass over its memory before the render.
  maps.width = width;
  maps.height = height;
  SizeMap(maps.depth_m, options.depth, pixels);
  SizeMap(maps.range_m, options.range, pixels);
  SizeMap(maps.normals_map, options.normals, 3 * pixels);
  SizeMap(maps.labels, options.labels, pixels);
  SizeMap(maps.feature_ids, options.feature_ids, pixels);

  const Impl& impl = *impl_;
  const Eigen::Matrix3f& m = frame.local_from_cam;
  const TileInputs inputs{
      impl.scene.get(), impl.normals.empty(), options.api, static_cast<size_t>(width),
      // Rows of the tile for streams and single rays, 4 x 4 blocks for packets of 16.
      options.api == RayApi::kPacket16 ? 4 : options.tile_px, frame.origin, m(0, 0), m(0, 1),
      m(0, 2), m(1, 0), m(1, 1), m(1, 2), m(2, 0), m(2, 1), m(2, 2), &rays, impl.normals.data(),
      impl.label_ids.data(), impl.feature_ids.data(), options.depth ? maps.depth_m.data() : nullptr,
      options.range ? maps.range_m.data() : nullptr,
      options.normals ? maps.normals_map.data() : nullptr,
      options.labels ? maps.labels.data() : nullptr,
      options.feature_ids ? maps.feature_ids.data() : nullptr, options.sky_label,
      options.unknown_label};

  const int tile = options.tile_px;
  const int tiles_u = (width + tile - 1) / tile, tiles_v = (height + tile - 1) / tile;
  std::atomic<int64_t> total_hits{0};
  auto run = [&](int tv0, int tv1, int tu0, int tu1) {
    thread_local TileScratch scratch;
    int64_t hits = 0;
    for (int tv = tv0; tv < tv1; ++tv) {
      for (int tu = tu0; tu < tu1; ++tu) {
        const int u0 = tu * tile, v0 = tv * tile;
        const TileRuns runs{u0, std::min(width, u0 + tile), v0, std::min(height, v0 + tile),
                            inputs.block};
        hits += RenderTile(inputs, runs, scratch);
      }
    }
    total_hits += hits;
  };
  if (options.parallel) {
    tbb::parallel_for(tbb::blocked_range2d<int>(0, tiles_v, 0, tiles_u),
                      [&](const tbb::blocked_range2d<int>& r) {
                        run(r.rows().begin(), r.rows().end(), r.cols().begin(), r.cols().end());
                      });
  } else {
    run(0, tiles_v, 0, tiles_u);
  }
  impl.ThrowIfError("Embree: ray casting failed");
  RenderStats stats;
  stats.rays = static_cast<int64_t>(pixels);
  stats.hits = total_hits;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace geolift::query
