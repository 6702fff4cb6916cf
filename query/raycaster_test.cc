// The ray caster against scenes whose every pixel is known analytically: boxes on a ground plane, a
// courtyard building, a raised plaza, scenes at UTM-sized and 1,000 km coordinates, distorted
// lenses, an empty scene and a camera inside a building.
#include "query/raycaster.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

#include "core/error.h"
#include "core/labels.h"

namespace geolift::query {
namespace {

constexpr uint8_t kBuilding = 1, kPavement = 3, kSky = 5, kUnknown = 0;

// An axis-aligned box (a building or a raised plaza) or, with min.z == max.z, a horizontal
// rectangle (the ground), in map coordinates.
struct Box {
  Eigen::Vector3d min, max;
  int64_t feature_id;
  uint8_t label;
};

struct AnalyticHit {
  double t = std::numeric_limits<double>::infinity();  // along the ray direction as given
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();    // facing the ray's origin
  int64_t feature_id = -1;
  uint8_t label = 0;
};

// The first surface of the boxes a ray meets (slabs; from inside a box, its far side).
AnalyticHit CastAnalytic(const std::vector<Box>& boxes, const Eigen::Vector3d& o,
                         const Eigen::Vector3d& d) {
  AnalyticHit best;
  for (const Box& b : boxes) {
    if (b.min.z() == b.max.z()) {  // a rectangle
      if (d.z() == 0) continue;
      const double t = (b.min.z() - o.z()) / d.z();
      const Eigen::Vector3d p = o + t * d;
      if (t > 0 && t < best.t && p.x() >= b.min.x() && p.x() <= b.max.x() && p.y() >= b.min.y() &&
          p.y() <= b.max.y()) {
        best = {t, Eigen::Vector3d(0, 0, d.z() < 0 ? 1 : -1), b.feature_id, b.label};
      }
      continue;
    }
    double t_enter = -std::numeric_limits<double>::infinity(),
           t_exit = std::numeric_limits<double>::infinity();
    int axis_enter = -1, axis_exit = -1;
    for (int k = 0; k < 3; ++k) {
      if (d[k] == 0) {
        if (o[k] < b.min[k] || o[k] > b.max[k]) t_enter = std::numeric_limits<double>::infinity();
        continue;
      }
      double t0 = (b.min[k] - o[k]) / d[k], t1 = (b.max[k] - o[k]) / d[k];
      if (t0 > t1) std::swap(t0, t1);
      if (t0 > t_enter) t_enter = t0, axis_enter = k;
      if (t1 < t_exit) t_exit = t1, axis_exit = k;
    }
    if (t_enter > t_exit) continue;
    const bool inside = t_enter <= 0;
    const double t = inside ? t_exit : t_enter;
    const int axis = inside ? axis_exit : axis_enter;
    if (t <= 0 || t >= best.t || axis < 0) continue;
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    n[axis] = d[axis] > 0 ? -1 : 1;
    best = {t, n, b.feature_id, b.label};
  }
  return best;
}

// The boxes as triangles in the local frame (x_local = x_map - origin), outward.
SceneTriangles Triangulate(const std::vector<Box>& boxes, const Eigen::Vector3d& origin) {
  SceneTriangles scene;
  for (const Box& b : boxes) {
    std::vector<Eigen::Vector3d> v;
    for (int i = 0; i < 8; ++i) {
      v.emplace_back((i & 1 ? b.max.x() : b.min.x()) - origin.x(),
                     (i & 2 ? b.max.y() : b.min.y()) - origin.y(),
                     (i & 4 ? b.max.z() : b.min.z()) - origin.z());
    }
    std::vector<std::array<int, 3>> t;
    if (b.min.z() == b.max.z()) {
      t = {{0, 1, 3}, {0, 3, 2}};
    } else {
      t = {{0, 2, 1}, {1, 2, 3},   // bottom (down)
           {4, 5, 6}, {5, 7, 6},   // top
           {0, 1, 4}, {1, 5, 4},   // south
           {2, 6, 3}, {3, 6, 7},   // north
           {0, 4, 2}, {2, 4, 6},   // west
           {1, 3, 5}, {3, 7, 5}};  // east
    }
    scene.Add(v, t, b.feature_id, b.label);
  }
  return scene;
}

Camera Pinhole(int width, int height, double focal) {
  Camera c;
  c.model = CameraModel::kPinhole;
  c.width = width;
  c.height = height;
  c.params = {focal, focal, width / 2.0, height / 2.0};
  return c;
}

struct Comparison {
  int pixels = 0, compared = 0, label_mismatches = 0, boundary = 0;
  double worst_depth_rel = 0, worst_range_rel = 0, worst_normal = 0;
};

// Renders and compares every pixel with the analytic caster (in doubles, map frame). Pixels whose
// 4-neighbours see another feature are boundary pixels: labels and ids may differ there.
Comparison RenderAndCompare(const std::vector<Box>& boxes, const Eigen::Vector3d& origin,
                            const Camera& camera, const Rigid3d& cam_from_map,
                            RenderOptions options = {}, ContextMaps* out = nullptr) {
  const RayScene scene(Triangulate(boxes, origin));
  const PixelRays rays(camera);
  ContextMaps maps;
  scene.Render(rays, CamFromLocal(cam_from_map, origin), maps, options);
  const Eigen::Matrix3d map_from_cam = cam_from_map.rotation.conjugate().toRotationMatrix();
  const Eigen::Vector3d centre = cam_from_map.Origin();
  std::vector<AnalyticHit> truth(maps.Pixels());
  std::vector<Eigen::Vector3d> dirs(maps.Pixels());
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector2d xy = camera.CamFromImg(Eigen::Vector2d(u + 0.5, v + 0.5));
      const size_t i = static_cast<size_t>(v) * camera.width + u;
      dirs[i] = map_from_cam * Eigen::Vector3d(xy.x(), xy.y(), 1.0);
      truth[i] = CastAnalytic(boxes, centre, dirs[i]);
    }
  }
  Comparison c;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const size_t i = static_cast<size_t>(v) * camera.width + u;
      ++c.pixels;
      bool boundary = false;
      for (auto [du, dv] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const int uu = u + du, vv = v + dv;
        if (uu < 0 || vv < 0 || uu >= camera.width || vv >= camera.height) continue;
        const size_t j = static_cast<size_t>(vv) * camera.width + uu;
        if (truth[j].feature_id != truth[i].feature_id || truth[j].normal != truth[i].normal)
          boundary = true;
      }
      if (boundary) {
        ++c.boundary;
        continue;
      }
      const AnalyticHit& t = truth[i];
      const uint8_t expected_label =
          t.feature_id >= 0 ? t.label : (dirs[i].z() > 0 ? kSky : kUnknown);
      if (maps.labels[i] != expected_label || maps.feature_ids[i] != t.feature_id) {
        ++c.label_mismatches;
        continue;
      }
      ++c.compared;
      if (t.feature_id < 0) {
        EXPECT_TRUE(std::isnan(maps.depth_m[i]) && std::isnan(maps.range_m[i])) << u << "," << v;
        EXPECT_EQ(maps.normals_map[3 * i] * maps.normals_map[3 * i] +
                      maps.normals_map[3 * i + 2] * maps.normals_map[3 * i + 2],
                  0.0f);
        continue;
      }
      c.worst_depth_rel = std::max(c.worst_depth_rel, std::abs(maps.depth_m[i] - t.t) / t.t);
      const double range = t.t * dirs[i].norm();
      c.worst_range_rel = std::max(c.worst_range_rel, std::abs(maps.range_m[i] - range) / range);
      const Eigen::Vector3d n(maps.normals_map[3 * i], maps.normals_map[3 * i + 1],
                              maps.normals_map[3 * i + 2]);
      c.worst_normal = std::max(c.worst_normal, (n - t.normal).norm());
    }
  }
  if (out) *out = std::move(maps);
  return c;
}

// A street scene: ground, three buildings, a courtyard building (four wings round a yard) and a
// raised plaza, around `o` (map coordinates of the site's south-west corner).
std::vector<Box> StreetScene(const Eigen::Vector3d& o) {
  auto at = [&](double x, double y, double z) {
    return Eigen::Vector3d(o.x() + x, o.y() + y, o.z() + z);
  };
  return {
      {at(-200, -200, 0), at(200, 200, 0), 1, kPavement},
      {at(-15, 20, 0), at(-5, 35, 12), 2, kBuilding},
      {at(5, 30, 0), at(20, 45, 25), 3, kBuilding},
      {at(-40, 60, 0), at(40, 70, 8), 4, kBuilding},
      // Courtyard building: the yard (x 32..48, y 12..28) is open.
      {at(30, 10, 0), at(50, 12, 10), 5, kBuilding},
      {at(30, 28, 0), at(50, 30, 10), 6, kBuilding},
      {at(30, 12, 0), at(32, 28, 10), 7, kBuilding},
      {at(48, 12, 0), at(50, 28, 10), 8, kBuilding},
      {at(-30, 5, 0), at(-18, 15, 1), 9, kPavement},  // raised plaza
  };
}

TEST(RayCaster, StreetSceneMatchesTheAnalyticDepthRangeNormalsAndLabels) {
  const Eigen::Vector3d origin(0, 0, 0);
  const auto boxes = StreetScene(origin);
  const Camera camera = Pinhole(320, 240, 260);
  const Rigid3d pose = CamFromWorldLookingAt({0, 0, 1.6}, {2, 40, 4});
  const Comparison c = RenderAndCompare(boxes, origin, camera, pose);
  EXPECT_EQ(c.label_mismatches, 0);
  EXPECT_GT(c.compared, c.pixels * 9 / 10);
  EXPECT_LT(c.worst_depth_rel, 1e-4);
  EXPECT_LT(c.worst_range_rel, 1e-4);
  EXPECT_LT(c.worst_normal, 1e-3);
}

// RayScene::Cast, one ray at a time, agrees with the analytic boxes: down from above onto roofs,
// the plaza and the pavement, sideways into a wall, from inside a building onto its inside, and up
// into the sky (no hit); far from the CRS origin too.
TEST(RayCaster, SingleRaysHitWhatTheAnalyticBoxesSay) {
  const Eigen::Vector3d origin(85000, 447000, 0);
  const auto boxes = StreetScene(origin);
  const RayScene scene(Triangulate(boxes, origin));
  struct Probe {
    Eigen::Vector3d from_local, direction;
  };
  const std::vector<Probe> probes = {
      {{-10, 30, 100}, {0, 0, -1}},  // roof of building 2 (12 m)
      {{40, 20, 100}, {0, 0, -1}},   // courtyard: the pavement
      {{-25, 10, 100}, {0, 0, -1}},  // the raised plaza (1 m)
      {{0, 0, 1.6}, {0, 1, 0}},      // north into building 4's wall (y 60)
      {{-10, 30, 5}, {0, 0, -1}},    // inside building 2: its floor
      {{-10, 30, 5}, {1, 0, 0}},     // inside building 2: its east wall from inside
      {{0, 0, 1.6}, {0, 0, 1}},      // up: nothing
  };
  for (const Probe& p : probes) {
    const Eigen::Vector3d from_map = p.from_local + origin;
    const AnalyticHit want = CastAnalytic(boxes, from_map, p.direction);
    const std::optional<RayHit> got = scene.Cast(p.from_local, p.direction, 1000);
    SCOPED_TRACE(testing::Message()
                 << "from " << p.from_local.transpose() << " along " << p.direction.transpose());
    if (!std::isfinite(want.t)) {
      EXPECT_FALSE(got.has_value());
      continue;
    }
    ASSERT_TRUE(got.has_value());
    EXPECT_NEAR(got->distance_m, want.t, 1e-4);
    EXPECT_EQ(got->feature_id, want.feature_id);
    EXPECT_EQ(got->label_id, want.label);
    EXPECT_NEAR(std::abs(got->normal_local.dot(want.normal)), 1.0, 1e-6);
  }
  EXPECT_FALSE(scene.Cast({-10, 30, 100}, {0, 0, -1}, 50).has_value()) << "beyond max distance";
  EXPECT_THROW(scene.Cast({0, 0, 0}, {0, 0, 0}, 10), Error);
}

TEST(RayCaster, CourtyardAndPlazaSeenFromAbove) {
  const Eigen::Vector3d origin(0, 0, 0);
  const auto boxes = StreetScene(origin);
  const Camera camera = Pinhole(300, 300, 200);
  ContextMaps maps;
  const Comparison c = RenderAndCompare(
      boxes, origin, camera, CamFromWorldLookingAt({10, -30, 60}, {15, 25, 0}), {}, &maps);
  EXPECT_EQ(c.label_mismatches, 0);
  EXPECT_LT(c.worst_depth_rel, 1e-4);
  EXPECT_LT(c.worst_normal, 1e-3);
  // The yard's ground and the plaza's top are both visible.
  std::set<int64_t> seen(maps.feature_ids.begin(), maps.feature_ids.end());
  for (int64_t id : {1, 2, 3, 5, 6, 7, 8, 9}) EXPECT_TRUE(seen.count(id)) << id;
}

TEST(RayCaster, AllRayApisAgreeExactly) {
  const auto boxes = StreetScene({0, 0, 0});
  const RayScene scene(Triangulate(boxes, {0, 0, 0}));
  const PixelRays rays(Pinhole(97, 61, 80));  // not a multiple of the tiles or packets
  const Rigid3d pose = CamFromWorldLookingAt({0, 0, 1.6}, {2, 40, 4});
  ContextMaps reference;
  RenderOptions o;
  o.api = RayApi::kSingle;
  o.parallel = false;
  scene.Render(rays, pose, reference, o);
  for (RayApi api : {RayApi::kPacket16, RayApi::kStream}) {
    for (int tile : {1, 7, 16, 64}) {
      ContextMaps maps;
      o.api = api;
      o.tile_px = tile;
      o.parallel = true;
      scene.Render(rays, pose, maps, o);
      EXPECT_EQ(maps.labels, reference.labels);
      EXPECT_EQ(maps.feature_ids, reference.feature_ids);
      for (size_t i = 0; i < maps.Pixels(); ++i) {
        ASSERT_TRUE(maps.depth_m[i] == reference.depth_m[i] ||
                    (std::isnan(maps.depth_m[i]) && std::isnan(reference.depth_m[i])));
      }
    }
  }
}

// UTM- and 1,000 km-sized coordinates: geometry shifted into the local frame, the camera moved in
// doubles; depth within 1 mm at 100 m.
TEST(RayCaster, FarFromTheCrsOriginDepthIsExactToAMillimetreAt100m) {
  for (const Eigen::Vector3d site :
       {Eigen::Vector3d(400000, 3700000, 20), Eigen::Vector3d(1400000, 4700000, 1000)}) {
    const Eigen::Vector3d origin(std::round(site.x() / 100) * 100, std::round(site.y() / 100) * 100,
                                 0);
    // A wall 100 m ahead and a ground plane.
    const std::vector<Box> boxes = {
        {site + Eigen::Vector3d(-500, -500, 0), site + Eigen::Vector3d(500, 500, 0), 1, kPavement},
        {site + Eigen::Vector3d(-50, 100, 0), site + Eigen::Vector3d(50, 110, 30), 2, kBuilding}};
    const Camera camera = Pinhole(200, 150, 180);
    const Rigid3d pose = CamFromWorldLookingAt(site + Eigen::Vector3d(0.37, 0.21, 1.6),
                                               site + Eigen::Vector3d(0.37, 100, 1.6));
    ContextMaps maps;
    const Comparison c = RenderAndCompare(boxes, origin, camera, pose, {}, &maps);
    EXPECT_EQ(c.label_mismatches, 0);
    EXPECT_LT(c.worst_depth_rel * 100, 1e-3) << site.transpose();
    // The centre pixel hits the wall 99.79 m ahead (the camera stands 0.21 m north of the site).
    const size_t centre = static_cast<size_t>(75) * 200 + 100;
    EXPECT_NEAR(maps.depth_m[centre], 99.79, 1e-3);
  }
}

TEST(RayCaster, DistortedLensesHitPointsProjectBackOntoTheirPixels) {
  const auto boxes = StreetScene({0, 0, 0});
  const Rigid3d pose = CamFromWorldLookingAt({0, 0, 1.6}, {2, 40, 4});
  for (auto [model, params] : std::vector<std::pair<CameraModel, std::vector<double>>>{
           {CameraModel::kSimpleRadial, {250, 160, 120, -0.08}},
           {CameraModel::kRadial, {250, 161, 119, 0.05, -0.02}},
           {CameraModel::kOpenCv, {250, 255, 158, 121, -0.1, 0.02, 0.001, -0.0005}}}) {
    Camera camera;
    camera.model = model;
    camera.width = 320;
    camera.height = 240;
    camera.params = params;
    ContextMaps maps;
    const Comparison c = RenderAndCompare(boxes, {0, 0, 0}, camera, pose, {}, &maps);
    EXPECT_EQ(c.label_mismatches, 0) << CameraModelName(model);
    EXPECT_LT(c.worst_depth_rel, 1e-4) << CameraModelName(model);
    const Eigen::Matrix3d map_from_cam = pose.rotation.conjugate().toRotationMatrix();
    double worst_px = 0;
    int hits = 0;
    for (int v = 0; v < camera.height; ++v) {
      for (int u = 0; u < camera.width; ++u) {
        const size_t i = static_cast<size_t>(v) * camera.width + u;
        if (std::isnan(maps.range_m[i])) continue;
        // The hit point along the pixel's ray, at its range.
        const Eigen::Vector2d xy = camera.CamFromImg(Eigen::Vector2d(u + 0.5, v + 0.5));
        const Eigen::Vector3d dir =
            (map_from_cam * Eigen::Vector3d(xy.x(), xy.y(), 1)).normalized();
        const Eigen::Vector3d hit = pose.Origin() + static_cast<double>(maps.range_m[i]) * dir;
        const Eigen::Vector2d back = camera.ImgFromCam(pose * hit);
        worst_px = std::max(worst_px, (back - Eigen::Vector2d(u + 0.5, v + 0.5)).norm());
        ++hits;
      }
    }
    EXPECT_GT(hits, 1000);
    EXPECT_LT(worst_px, 1e-3) << CameraModelName(model);
  }
}

TEST(RayCaster, EmptySceneIsSkyAboveAndUnknownBelowTheHorizon) {
  const RayScene scene(SceneTriangles{});
  const Camera camera = Pinhole(64, 48, 40);
  ContextMaps maps;
  const RenderStats stats =
      scene.Render(PixelRays(camera), CamFromWorldLookingAt({0, 0, 1.6}, {0, 10, 1.6}), maps);
  EXPECT_EQ(stats.hits, 0);
  for (int v = 0; v < 48; ++v) {
    for (int u = 0; u < 64; ++u) {
      const size_t i = static_cast<size_t>(v) * 64 + u;
      EXPECT_EQ(maps.labels[i], v < 24 ? kSky : kUnknown) << u << "," << v;
      EXPECT_EQ(maps.feature_ids[i], -1);
      EXPECT_TRUE(std::isnan(maps.depth_m[i]));
    }
  }
}

TEST(RayCaster, CameraInsideABuildingSeesItsInsideWithNormalsFacingIt) {
  const std::vector<Box> boxes = {{{-10, -10, 0}, {10, 10, 8}, 7, kBuilding}};
  const Camera camera = Pinhole(120, 90, 60);
  ContextMaps maps;
  const Comparison c = RenderAndCompare(boxes, {0, 0, 0}, camera,
                                        CamFromWorldLookingAt({1, -2, 1.6}, {3, 10, 3}), {}, &maps);
  EXPECT_EQ(c.label_mismatches, 0);
  EXPECT_LT(c.worst_depth_rel, 1e-4);
  EXPECT_LT(c.worst_normal, 1e-3);
  for (size_t i = 0; i < maps.Pixels(); ++i) {
    EXPECT_EQ(maps.feature_ids[i], 7);
    EXPECT_EQ(maps.labels[i], kBuilding);
  }
}

TEST(RayCaster, OnlyTheRequestedOutputsAreAllocated) {
  const RayScene scene(Triangulate(StreetScene({0, 0, 0}), {0, 0, 0}));
  RenderOptions o;
  o.range = o.normals = o.feature_ids = false;
  ContextMaps maps;
  scene.Render(PixelRays(Pinhole(40, 30, 30)), CamFromWorldLookingAt({0, 0, 1.6}, {2, 40, 4}), maps,
               o);
  EXPECT_EQ(maps.depth_m.size(), 1200u);
  EXPECT_EQ(maps.labels.size(), 1200u);
  EXPECT_TRUE(maps.range_m.empty() && maps.normals_map.empty() && maps.feature_ids.empty());
}

TEST(RayCaster, BadInputIsRefused) {
  SceneTriangles bad;
  EXPECT_THROW(bad.Add({{0, 0, 0}, {1, 0, 0}}, {{0, 1, 2}}, 1, 1), Error);
  SceneTriangles nan;
  nan.Add({{0, 0, 0}, {1, 0, 0}, {0, std::nan(""), 0}}, {{0, 1, 2}}, 1, 1);
  EXPECT_THROW(RayScene{nan}, Error);
  Camera zero = Pinhole(0, 10, 10);
  EXPECT_THROW(PixelRays{zero}, Error);
}

}  // namespace
}  // namespace geolift::query
