#include "tests/synth/synthetic_photos.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>

#include "core/error.h"
#include "core/labels.h"
#include "lift/triangulate.h"
#include "query/raycaster.h"
#include "tests/synth/synthetic_textures.h"

namespace geolift::synth {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

// The feature id of the ground plane's triangles: its surface is looked up by place.
constexpr int64_t kGroundPlaneId = -2;
constexpr double kGroundCellM = 4.0;  // the ground lookup's grid
constexpr uint8_t kSkyLabelId = 5;    // core/labels.h

uint8_t ToByte(double v) {
  return static_cast<uint8_t>(std::clamp(std::lround(v * 255.0), 0L, 255L));
}

// Every ring of a polygon: the exterior, then the holes.
std::vector<const std::vector<Vector2d>*> RingsOf(const MapPolygon& polygon) {
  std::vector<const std::vector<Vector2d>*> rings = {&polygon.exterior};
  for (const auto& hole : polygon.holes) rings.push_back(&hole);
  return rings;
}

}  // namespace

Eigen::Vector3d FigurePart::FaceNormal(size_t i) const {
  const std::vector<int>& face = faces.at(i);
  Vector3d n = Vector3d::Zero();
  for (size_t k = 0; k < face.size(); ++k) {
    const Vector3d& a = vertices_map.at(face[k]);
    const Vector3d& b = vertices_map.at(face[(k + 1) % face.size()]);
    n += a.cross(b);
  }
  return n.normalized();
}

FigureSolid::FigureSolid(const Figure& figure) {
  for (const FigurePart& part : figure.parts) {
    auto& planes = parts_.emplace_back();
    for (size_t i = 0; i < part.faces.size(); ++i) {
      const Vector3d n = part.FaceNormal(i);
      planes.emplace_back(n.x(), n.y(), n.z(), n.dot(part.vertices_map.at(part.faces[i][0])));
    }
  }
}

std::optional<double> FigureSolid::RayEntry(const Eigen::Vector3d& origin_map,
                                            const Eigen::Vector3d& direction_map) const {
  std::optional<double> nearest;
  for (const auto& planes : parts_) {
    // The entry is the last plane the ray crosses inwards, the exit the first it crosses outwards.
    double t_in = 0.0, t_out = std::numeric_limits<double>::infinity();
    bool miss = false;
    for (const Eigen::Vector4d& plane : planes) {
      const Vector3d n = plane.head<3>();
      const double denom = n.dot(direction_map);
      const double outside = n.dot(origin_map) - plane.w();  // > 0: the origin is outside
      if (denom == 0.0) {
        miss = outside > 0.0;
      } else if (denom < 0.0) {
        t_in = std::max(t_in, -outside / denom);
      } else {
        t_out = std::min(t_out, -outside / denom);
      }
      if (miss || t_in > t_out) {
        miss = true;
        break;
      }
    }
    if (!miss && (!nearest || t_in < *nearest)) nearest = t_in;
  }
  return nearest;
}

void PhotoOptions::Check() const {
  if (supersample < 1 || supersample > 8)
    FailUsage("photo supersampling must be 1..8 rays per pixel side, not {}", supersample);
}

Camera ToCamera(const Intrinsics& intrinsics, int factor) {
  Camera camera;
  camera.width = intrinsics.width_px * factor;
  camera.height = intrinsics.height_px * factor;
  camera.params = intrinsics.params;
  const double f = factor;
  if (intrinsics.model == CameraModel::kPinhole) {
    camera.model = geolift::CameraModel::kPinhole;
    for (double& p : camera.params) p *= f;
  } else {
    camera.model = geolift::CameraModel::kSimpleRadial;
    for (int i = 0; i < 3; ++i) camera.params.at(i) *= f;  // k is unitless
  }
  camera.Check();
  return camera;
}

Rigid3d CamFromMap(const SynthCamera& camera) {
  Rigid3d pose;
  pose.rotation = camera.cam_from_map.rotation;
  pose.translation = camera.cam_from_map.translation;
  return pose;
}

struct PhotoScene::Impl {
  const SynthScene* scene = nullptr;
  Vector3d origin = Vector3d::Zero();
  std::vector<SurfacePatch> patches;
  std::vector<FacadeStyle> styles;       // per patch (walls and roofs)
  std::vector<uint32_t> seeds;           // per patch: the facade's or the roof's
  std::vector<GroundKind> ground_kinds;  // per patch (ground)
  std::vector<uint8_t> labels;           // per patch
  std::vector<Vector3d> figure_rgb;      // per patch (figures: the face's albedo)
  std::vector<Figure> figures;
  std::vector<int> ground_patch_of_polygon;  // by polygon id; -1 none
  // The ground lookup: per cell, the patches of the ground polygons at height 0 whose box meets
  // it, highest label priority first (the later polygon first on a tie).
  int cells_x = 0, cells_y = 0;
  std::vector<std::vector<int>> cells;
  std::unique_ptr<query::RayScene> bvh;

  int AddPatch(const SurfacePatch& patch, const MapPolygon& polygon) {
    patches.push_back(patch);
    styles.push_back(MakeFacadeStyle(polygon.facade_style));
    seeds.push_back(TextureHash(patch.ring_index, patch.edge_index,
                                patch.kind == PatchKind::kRoof ? 0x726f6f66U : 0x77616c6cU));
    ground_kinds.push_back(GroundKindOf(polygon.class_name));
    labels.push_back(TruthLabelId(polygon.label));
    figure_rgb.push_back(Vector3d::Zero());
    return static_cast<int>(patches.size()) - 1;
  }

  // One patch per face of every part of figure f, its triangles a fan over the face.
  void AddFigure(int f, query::SceneTriangles& triangles) {
    const Figure& figure = figures[f];
    for (size_t k = 0; k < figure.parts.size(); ++k) {
      const FigurePart& part = figure.parts[k];
      std::vector<Vector3d> vertices;
      for (const Vector3d& v : part.vertices_map) vertices.push_back(v - origin);
      for (size_t i = 0; i < part.faces.size(); ++i) {
        const std::vector<int>& face = part.faces[i];
        SurfacePatch patch;
        patch.kind = PatchKind::kFigure;
        patch.figure = f;
        patch.part = static_cast<int>(k);
        patch.normal = part.FaceNormal(i);
        patch.offset = patch.normal.dot(vertices.at(face[0]));
        patches.push_back(patch);
        styles.emplace_back();
        seeds.push_back(figure.texture_seed);
        ground_kinds.push_back(GroundKind::kOther);
        labels.push_back(kUnknownLabelId);
        figure_rgb.push_back(part.face_rgb.at(i));
        std::vector<std::array<int, 3>> fan;
        for (size_t j = 1; j + 1 < face.size(); ++j) fan.push_back({face[0], face[j], face[j + 1]});
        triangles.Add(vertices, fan, static_cast<int64_t>(patches.size()) - 1, kUnknownLabelId);
      }
    }
  }

  // One patch per ring edge, from z0 to z1.
  void AddWalls(const MapPolygon& polygon, PatchKind kind, double z0, double z1,
                query::SceneTriangles& triangles) {
    const auto rings = RingsOf(polygon);
    for (size_t r = 0; r < rings.size(); ++r) {
      const auto& ring = *rings[r];
      for (size_t i = 0; i < ring.size(); ++i) {
        const Vector2d a = ring[i] - origin.head<2>();
        const Vector2d b = ring[(i + 1) % ring.size()] - origin.head<2>();
        const Vector2d e = b - a;
        if (e.norm() == 0.0) continue;
        SurfacePatch patch;
        patch.kind = kind;
        patch.polygon_id = polygon.id;
        patch.ring_index = static_cast<int>(r);
        patch.edge_index = static_cast<int>(i);
        // Material is on the left of every ring edge, so the outward normal is on the right.
        patch.normal = Vector3d(e.y(), -e.x(), 0.0).normalized();
        patch.offset = patch.normal.head<2>().dot(a);
        patch.edge_start = a;
        patch.edge_direction = e.normalized();
        patch.edge_length_m = e.norm();
        patch.z_min_m = z0;
        patch.z_max_m = z1;
        const int index = AddPatch(patch, polygon);
        triangles.Add({Vector3d(a.x(), a.y(), z0), Vector3d(b.x(), b.y(), z0),
                       Vector3d(b.x(), b.y(), z1), Vector3d(a.x(), a.y(), z1)},
                      {{0, 1, 2}, {0, 2, 3}}, index, TruthLabelId(polygon.label));
      }
    }
  }

  // A horizontal patch covering the polygon at height z (roofs, raised ground).
  int AddCap(const MapPolygon& polygon, PatchKind kind, double z,
             query::SceneTriangles& triangles) {
    std::vector<Vector2d> points;
    std::vector<std::vector<int>> rings;
    for (const auto* ring : RingsOf(polygon)) {
      auto& indices = rings.emplace_back();
      for (const Vector2d& p : *ring) {
        indices.push_back(static_cast<int>(points.size()));
        points.push_back(p - origin.head<2>());
      }
    }
    SurfacePatch patch;
    patch.kind = kind;
    patch.polygon_id = polygon.id;
    patch.normal = Vector3d::UnitZ();
    patch.offset = z;
    patch.z_min_m = patch.z_max_m = z;
    const int index = AddPatch(patch, polygon);
    std::vector<Vector3d> vertices;
    for (const Vector2d& p : points) vertices.emplace_back(p.x(), p.y(), z);
    triangles.Add(vertices, lift::TriangulatePolygon(points, rings), index,
                  TruthLabelId(polygon.label));
    return index;
  }

  void AddGroundPlane(query::SceneTriangles& triangles) const {
    const Vector2d size = scene->site_max_map - scene->site_min_map;
    triangles.Add({Vector3d(0, 0, 0), Vector3d(size.x(), 0, 0), Vector3d(size.x(), size.y(), 0),
                   Vector3d(0, size.y(), 0)},
                  {{0, 1, 2}, {0, 2, 3}}, kGroundPlaneId, 0);
  }

  void BuildGroundLookup() {
    const Vector2d size = scene->site_max_map - scene->site_min_map;
    cells_x = std::max(1, static_cast<int>(std::ceil(size.x() / kGroundCellM)));
    cells_y = std::max(1, static_cast<int>(std::ceil(size.y() / kGroundCellM)));
    cells.assign(static_cast<size_t>(cells_x) * cells_y, {});
    for (const MapPolygon& polygon : scene->polygons) {
      const int patch = ground_patch_of_polygon[polygon.id];
      if (patch < 0 || polygon.base_height_m != 0.0) continue;
      Eigen::AlignedBox2d box;
      for (const Vector2d& p : polygon.exterior) box.extend(p - origin.head<2>());
      const int x0 = std::clamp(static_cast<int>(box.min().x() / kGroundCellM), 0, cells_x - 1);
      const int x1 = std::clamp(static_cast<int>(box.max().x() / kGroundCellM), 0, cells_x - 1);
      const int y0 = std::clamp(static_cast<int>(box.min().y() / kGroundCellM), 0, cells_y - 1);
      const int y1 = std::clamp(static_cast<int>(box.max().y() / kGroundCellM), 0, cells_y - 1);
      for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) cells[static_cast<size_t>(y) * cells_x + x].push_back(patch);
      }
    }
    for (auto& list : cells) {
      std::stable_sort(list.begin(), list.end(), [&](int a, int b) {
        const int pa = LabelPriority(scene->Polygon(patches[a].polygon_id).label);
        const int pb = LabelPriority(scene->Polygon(patches[b].polygon_id).label);
        return pa != pb ? pa > pb : patches[a].polygon_id > patches[b].polygon_id;
      });
    }
  }

  void NumberPlanes() {
    std::map<std::array<int64_t, 4>, int> ids;
    for (SurfacePatch& patch : patches) {
      const std::array<int64_t, 4> key = {
          std::llround(patch.normal.x() * 1e9), std::llround(patch.normal.y() * 1e9),
          std::llround(patch.normal.z() * 1e9), std::llround(patch.offset * 1e6)};
      patch.plane = ids.emplace(key, static_cast<int>(ids.size())).first->second;
    }
  }

  void Build() {
    query::SceneTriangles triangles;
    ground_patch_of_polygon.assign(scene->polygons.size() + 1, -1);
    for (const MapPolygon& polygon : scene->polygons) {
      if (polygon.IsBuilding()) {
        const double top = polygon.base_height_m + *polygon.height_m;
        AddWalls(polygon, PatchKind::kWall, polygon.base_height_m, top, triangles);
        AddCap(polygon, PatchKind::kRoof, top, triangles);
      } else if (polygon.base_height_m > 0.0) {
        AddWalls(polygon, PatchKind::kPlinth, 0.0, polygon.base_height_m, triangles);
        ground_patch_of_polygon[polygon.id] =
            AddCap(polygon, PatchKind::kGround, polygon.base_height_m, triangles);
      } else {
        SurfacePatch patch;  // reached through the ground plane and the lookup
        patch.polygon_id = polygon.id;
        ground_patch_of_polygon[polygon.id] = AddPatch(patch, polygon);
      }
    }
    AddGroundPlane(triangles);
    for (size_t f = 0; f < figures.size(); ++f) AddFigure(static_cast<int>(f), triangles);
    BuildGroundLookup();
    NumberPlanes();
    bvh = std::make_unique<query::RayScene>(triangles);
  }
};

PhotoScene::PhotoScene(const SynthScene& scene, std::vector<Figure> figures)
    : impl_(std::make_unique<Impl>()) {
  impl_->scene = &scene;
  impl_->figures = std::move(figures);
  impl_->origin = Vector3d(scene.site_min_map.x(), scene.site_min_map.y(), 0.0);
  impl_->Build();
}
PhotoScene::~PhotoScene() = default;
PhotoScene::PhotoScene(PhotoScene&&) noexcept = default;
PhotoScene& PhotoScene::operator=(PhotoScene&&) noexcept = default;

const SynthScene& PhotoScene::scene() const { return *impl_->scene; }
const Eigen::Vector3d& PhotoScene::origin_map() const { return impl_->origin; }
const std::vector<SurfacePatch>& PhotoScene::patches() const { return impl_->patches; }
const std::vector<Figure>& PhotoScene::figures() const { return impl_->figures; }
uint8_t PhotoScene::PatchLabel(int patch) const { return impl_->labels.at(patch); }

std::optional<int> PhotoScene::GroundPatchAt(const Eigen::Vector2d& p_local) const {
  const Impl& s = *impl_;
  const int x = static_cast<int>(std::floor(p_local.x() / kGroundCellM));
  const int y = static_cast<int>(std::floor(p_local.y() / kGroundCellM));
  if (x < 0 || y < 0 || x >= s.cells_x || y >= s.cells_y) return std::nullopt;
  const Vector2d p_map = p_local + s.origin.head<2>();
  for (int patch : s.cells[static_cast<size_t>(y) * s.cells_x + x]) {
    if (PolygonContains(s.scene->Polygon(s.patches[patch].polygon_id), p_map)) return patch;
  }
  return std::nullopt;
}

Eigen::Vector3d PhotoScene::SurfaceColour(int patch_index, const Eigen::Vector3d& p,
                                          double footprint_m) const {
  const Impl& s = *impl_;
  const SurfacePatch& patch = s.patches.at(patch_index);
  const double u = (p.head<2>() - patch.edge_start).dot(patch.edge_direction);
  const double v = p.z() - patch.z_min_m;
  Vector3d albedo = Vector3d::Zero();
  switch (patch.kind) {
    case PatchKind::kWall:
      albedo = FacadeAlbedo(s.styles[patch_index], s.seeds[patch_index], u, v, patch.edge_length_m,
                            patch.z_max_m - patch.z_min_m, footprint_m);
      break;
    case PatchKind::kRoof:
      albedo = RoofAlbedo(s.styles[patch_index].seed, p.x(), p.y(), footprint_m);
      break;
    case PatchKind::kGround:
      albedo = GroundAlbedo(s.ground_kinds[patch_index], p.x(), p.y(), footprint_m);
      break;
    case PatchKind::kPlinth:
      albedo = PlinthAlbedo(u, v, footprint_m);
      break;
    case PatchKind::kFigure:  // cloth: the face's colour, faintly mottled
      albedo = s.figure_rgb[patch_index] *
               (1.0 + 0.08 * FractalNoise(p.x() + p.y(), p.z(), s.seeds[patch_index], 0.15, 2,
                                          footprint_m));
      break;
  }
  return albedo * ShadeFactor(patch.normal);
}

std::optional<Eigen::Vector3d> PhotoScene::IntersectPatch(const SynthCamera& camera,
                                                          const Eigen::Vector2d& pixel,
                                                          int patch_index) const {
  const SurfacePatch& patch = impl_->patches.at(patch_index);
  const Vector2d xy = ToCamera(camera.intrinsics).CamFromImg(pixel);
  const Vector3d direction =
      camera.cam_from_map.RotationMatrix().transpose() * Vector3d(xy.x(), xy.y(), 1.0);
  const Vector3d center = camera.center_map - impl_->origin;
  const double denom = patch.normal.dot(direction);
  if (denom == 0.0) return std::nullopt;
  const double t = (patch.offset - patch.normal.dot(center)) / denom;
  if (!(t > 0.0)) return std::nullopt;
  return center + t * direction;
}

namespace {

// Where one ray went: the patch it hit (-1: none; then `void_hit` tells a ray that hit the ground
// plane outside every ground polygon from one that hit nothing), its direction (local frame, (x, y,
// 1) in the camera) and the ray parameter of the hit.
struct RayHit {
  int patch = -1;
  bool void_hit = false;
  Vector3d direction = Vector3d::Zero();
  double t = 0.0;
};

// One camera's render in progress: the rays, Embree's hits, and their shading.
class SampleShader {
 public:
  SampleShader(const PhotoScene& scene, const SynthCamera& camera, int supersample)
      : scene_(scene),
        camera_(ToCamera(camera.intrinsics, supersample)),
        rays_(camera_),
        local_from_cam_(camera.cam_from_map.RotationMatrix().transpose()),
        center_(camera.center_map - scene.origin_map()),
        focal_px_(std::sqrt(camera_.FocalX() * camera_.FocalY())) {}

  const query::PixelRays& rays() const { return rays_; }

  RayHit Hit(const query::ContextMaps& maps, int u, int v) const {
    const size_t i = static_cast<size_t>(v) * maps.width + u;
    const Eigen::Vector2f xy = rays_.At(u, v);
    RayHit hit;
    hit.direction = local_from_cam_ * Vector3d(xy.x(), xy.y(), 1.0);
    const int64_t feature = maps.feature_ids[i];
    if (feature == -1) return hit;
    hit.t = maps.depth_m[i];  // the z-depth is the ray parameter for (x, y, 1)
    if (feature != kGroundPlaneId) {
      hit.patch = static_cast<int>(feature);
      return hit;
    }
    const std::optional<int> ground =
        scene_.GroundPatchAt((center_ + hit.t * hit.direction).head<2>());
    hit.void_hit = !ground;
    hit.patch = ground.value_or(-1);
    return hit;
  }

  // The colour of a ray in `direction` on `patch` (or sky, or void): the hit refined on the
  // patch's plane in double precision, the texture filtered over the ray's footprint.
  Vector3d Colour(const RayHit& hit) const {
    const Vector3d& direction = hit.direction;
    if (hit.patch < 0) {
      if (hit.void_hit || direction.z() <= 0.0) return VoidColour();
      return SkyColour(direction);
    }
    const SurfacePatch& p = scene_.patches()[hit.patch];
    const double denom = p.normal.dot(direction);
    const double t = std::abs(denom) > 1e-6 * direction.norm()
                         ? (p.offset - p.normal.dot(center_)) / denom
                         : hit.t;  // grazing: Embree's float hit
    const double cos_incidence = std::abs(denom) / direction.norm();
    const double footprint_m =
        t * direction.norm() / (focal_px_ * std::sqrt(std::max(cos_incidence, 0.05)));
    return scene_.SurfaceColour(hit.patch, center_ + t * direction, footprint_m);
  }

  // The colour of one output pixel: the mean of its rays' colours. (Shading once through the
  // pixel's centre where all its rays hit one patch halves the time but blurs or aliases the
  // texture and costs SIFT a third of its stable tracks.)
  Vector3d Pixel(const RayHit* hits, int n) const {
    Vector3d sum = Vector3d::Zero();
    for (int k = 0; k < n; ++k) sum += Colour(hits[k]);
    return sum / n;
  }

 private:
  const PhotoScene& scene_;
  Camera camera_;
  query::PixelRays rays_;
  Matrix3d local_from_cam_;
  Vector3d center_;
  double focal_px_;
};

uint8_t SampleLabel(const PhotoScene& scene, const RayHit& hit) {
  if (hit.patch >= 0) return scene.PatchLabel(hit.patch);
  return !hit.void_hit && hit.direction.z() > 0.0 ? kSkyLabelId : kUnknownLabelId;
}

void StorePixel(const Vector3d& rgb, bool colour, cv::Mat& image, int u, int v) {
  if (colour) {
    image.at<cv::Vec3b>(v, u) = cv::Vec3b(ToByte(rgb.z()), ToByte(rgb.y()), ToByte(rgb.x()));
  } else {
    image.at<uint8_t>(v, u) = ToByte(0.299 * rgb.x() + 0.587 * rgb.y() + 0.114 * rgb.z());
  }
}

}  // namespace

Photo PhotoScene::Render(const SynthCamera& camera, const PhotoOptions& options) const {
  options.Check();
  const int ss = options.supersample;
  const SampleShader shader(*this, camera, ss);
  query::RenderOptions render;
  render.range = render.normals = render.labels = false;
  query::ContextMaps maps;
  impl_->bvh->Render(shader.rays(), query::CamFromLocal(CamFromMap(camera), impl_->origin), maps,
                     render);

  Photo photo;
  photo.supersample = ss;
  const int width = camera.intrinsics.width_px, height = camera.intrinsics.height_px;
  photo.image = cv::Mat(height, width, options.colour ? CV_8UC3 : CV_8UC1);
  photo.patch_ids.assign(maps.Pixels(), -1);
  photo.sample_labels.assign(maps.Pixels(), kUnknownLabelId);
  tbb::parallel_for(0, height, [&](int v) {
    std::vector<RayHit> hits(static_cast<size_t>(ss) * ss);
    for (int u = 0; u < width; ++u) {
      for (int dv = 0, k = 0; dv < ss; ++dv) {
        for (int du = 0; du < ss; ++du, ++k) {
          const int su = u * ss + du, sv = v * ss + dv;
          hits[k] = shader.Hit(maps, su, sv);
          const size_t i = static_cast<size_t>(sv) * maps.width + su;
          photo.patch_ids[i] = hits[k].patch;
          photo.sample_labels[i] = SampleLabel(*this, hits[k]);
        }
      }
      StorePixel(shader.Pixel(hits.data(), ss * ss), options.colour, photo.image, u, v);
    }
  });
  return photo;
}

}  // namespace geolift::synth
