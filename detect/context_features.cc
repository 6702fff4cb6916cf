#include "detect/context_features.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/error.h"
#include "core/labels.h"

namespace geolift::detect {
namespace {

constexpr uint8_t kBuilding = 1, kPlants = 2, kPavement = 3, kWater = 4, kSky = 5;
constexpr const char* kLabelNames[] = {"building", "plants", "pavement", "water", "sky"};
constexpr const char* kNormalNames[] = {"up", "wall_left", "wall_facing", "wall_right"};
constexpr const char* kRegionNames[] = {"top", "centre", "bottom"};

double Radians(double deg) { return deg * std::numbers::pi / 180; }

int LabelBin(uint8_t label) {
  switch (label) {
    case kBuilding:
      return 0;
    case kPlants:
      return 1;
    case kPavement:
      return 2;
    case kWater:
      return 3;
    case kSky:
      return 4;
    default:
      return -1;  // unknown and labels a map adds count in no bin
  }
}

// The normal class of a map-frame normal facing the camera: up, or a wall by which way it faces
// in the image (its azimuth in the camera frame), or -1 (ceilings, slopes, no surface).
int NormalBin(const Eigen::Vector3d& n_local, const Eigen::Matrix3d& cam_from_local_r,
              const ContextOptions& o) {
  if (n_local.squaredNorm() < 0.5) return -1;
  if (n_local.z() >= std::cos(Radians(o.horizontal_max_tilt_deg))) return 0;
  if (std::abs(n_local.z()) > std::sin(Radians(o.wall_max_tilt_deg))) return -1;
  const Eigen::Vector3d n_cam = cam_from_local_r * n_local;
  // 0 when the wall faces the camera squarely; negative when its normal points to the image's
  // left.
  const double azimuth = std::atan2(n_cam.x(), -n_cam.z());
  const double half = Radians(o.frontal_half_angle_deg);
  return azimuth < -half ? 1 : azimuth <= half ? 2 : 3;
}

Eigen::Vector3d CameraRayLocal(const LocalView& view, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d xy = view.camera.CamFromImg(pixel);
  return view.cam_from_local.rotation.conjugate() * Eigen::Vector3d(xy.x(), xy.y(), 1.0);
}

double DepthOf(const LocalView& view, const Eigen::Vector3d& point_local) {
  return (view.cam_from_local * point_local).z();
}

FootEstimate EstimateFoot(const query::RayScene& scene, const LocalView& view, const Box& full_body,
                          double h_im, const ContextOptions& o) {
  FootEstimate foot;
  foot.pixel = {0.5 * (full_body.x0 + full_body.x1), full_body.y1};
  const Eigen::Vector3d centre = view.cam_from_local.Origin();
  foot.hits =
      CastThrough(scene, centre, CameraRayLocal(view, foot.pixel), o.max_foot_hits, o.max_ray_m);
  const double f = view.camera.FocalY();
  double best = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < foot.hits.size(); ++k) {
    SurfaceHit& hit = foot.hits[k];
    hit.depth_m = DepthOf(view, hit.point_local);
    const double h = hit.depth_m * h_im / f;
    foot.heights_m.push_back(h);
    const double err = (h - o.prior_height_m) * (h - o.prior_height_m);
    if (hit.depth_m > 0 && err < best) best = err, foot.chosen = static_cast<int>(k);
  }
  return foot;
}

PriorEstimate EstimatePrior(const query::RayScene& scene, const LocalView& view, const Box& box,
                            double h_im, const ContextOptions& o) {
  PriorEstimate p;
  const double f = view.camera.FocalY();
  p.depth_m = o.prior_height_m * f / h_im;
  p.depth_near_m = std::max(0.0, o.prior_height_m - o.prior_sds * o.prior_height_sd_m) * f / h_im;
  p.depth_far_m = (o.prior_height_m + o.prior_sds * o.prior_height_sd_m) * f / h_im;
  const Eigen::Vector3d centre = view.cam_from_local.Origin();
  // The ray through the top centre, scaled so that its camera z is 1: depth t puts it at t * ray.
  const Eigen::Vector3d ray = CameraRayLocal(view, {0.5 * (box.x0 + box.x1), box.y0});
  const std::vector<SurfaceHit> top = CastThrough(scene, centre, ray, 1, o.max_ray_m);
  if (!top.empty()) {
    p.top_ray_hit = top.front();
    p.top_ray_hit->depth_m = DepthOf(view, top.front().point_local);
    p.behind_model = p.top_ray_hit->depth_m < p.depth_near_m;
  }
  p.head_local = centre + p.depth_m * ray;
  const std::vector<SurfaceHit> below =
      CastThrough(scene, p.head_local, Eigen::Vector3d(0, 0, -1), 1, o.below_head_max_m);
  if (!below.empty()) {
    p.below_head = below.front();
    p.below_head->depth_m = DepthOf(view, below.front().point_local);
  }
  return p;
}

RegionHistogram Histogram(const query::ContextMaps& maps, const LocalView& view, double x0,
                          double y0, double x1, double y1, const ContextOptions& o) {
  RegionHistogram h;
  // Pixels whose centre (u + 0.5, v + 0.5) lies in [x0, x1) x [y0, y1), inside the image.
  const int u0 = std::max(0, static_cast<int>(std::ceil(x0 - 0.5)));
  const int u1 = std::min(maps.width, static_cast<int>(std::ceil(x1 - 0.5)));
  const int v0 = std::max(0, static_cast<int>(std::ceil(y0 - 0.5)));
  const int v1 = std::min(maps.height, static_cast<int>(std::ceil(y1 - 0.5)));
  if (u1 <= u0 || v1 <= v0) return h;
  const Eigen::Matrix3d r = view.cam_from_local.rotation.toRotationMatrix();
  for (int v = v0; v < v1; ++v) {
    for (int u = u0; u < u1; ++u) {
      const size_t i = static_cast<size_t>(v) * maps.width + u;
      ++h.pixels;
      const int lb = LabelBin(maps.labels[i]);
      if (lb >= 0) h.labels[lb] += 1;
      const Eigen::Vector3d n(maps.normals_map[3 * i], maps.normals_map[3 * i + 1],
                              maps.normals_map[3 * i + 2]);
      const int nb = NormalBin(n, r, o);
      if (nb >= 0) h.normals[nb] += 1;
    }
  }
  for (double& x : h.labels) x /= static_cast<double>(h.pixels);
  for (double& x : h.normals) x /= static_cast<double>(h.pixels);
  return h;
}

double CappedSquaredError(double h, const ContextOptions& o) {
  const double e = (h - o.prior_height_m) * (h - o.prior_height_m);
  return o.max_height_error_m > 0 ? std::min(e, o.max_height_error_m * o.max_height_error_m) : e;
}

// [v (h - h_mu)^2, w, n, 1 - v], zero but the last when the estimate is invalid.
void AppendEstimate(std::vector<float>& f, bool valid, double height_m, const SurfaceHit* hit,
                    const ContextOptions& o) {
  if (!valid) {
    f.insert(f.end(), {0.f, 0.f, 0.f, 1.f});
    return;
  }
  f.push_back(static_cast<float>(CappedSquaredError(height_m, o)));
  f.push_back(IsWalkableLabel(hit->label_id) ? 1.f : 0.f);
  f.push_back(IsHorizontal(hit->normal_local, o) ? 1.f : 0.f);
  f.push_back(0.f);
}

}  // namespace

void ContextOptions::Check() const {
  if (!(prior_height_m > 0 && prior_height_m < 1000))
    Fail("the prior height must be positive (metres), not {}", prior_height_m);
  if (!(prior_height_sd_m >= 0 && prior_height_sd_m < prior_height_m))
    Fail("the prior height's spread must be >= 0 and below the height, not {}", prior_height_sd_m);
  if (!(prior_sds >= 0 && prior_sds <= 10)) Fail("prior_sds must be in [0, 10], not {}", prior_sds);
  if (component_height_factors.empty() || component_height_factors.size() > 16)
    Fail("give 1 to 16 component height factors, not {}", component_height_factors.size());
  for (double k : component_height_factors)
    if (!(k >= 1 && k <= 100)) Fail("a component height factor must be in [1, 100], not {}", k);
  for (double a : {horizontal_max_tilt_deg, wall_max_tilt_deg, frontal_half_angle_deg})
    if (!(a > 0 && a < 90))
      Fail("the normal classes' angles must be in (0, 90) degrees, not {}", a);
  if (!(max_height_error_m >= 0))
    Fail("max_height_error_m must be >= 0, not {}", max_height_error_m);
  if (max_foot_hits < 1 || max_foot_hits > 1000)
    Fail("max_foot_hits must be in [1, 1000], not {}", max_foot_hits);
  if (!(max_ray_m > 0) || !(below_head_max_m > 0)) Fail("ray lengths must be positive");
}

bool IsWalkableLabel(uint8_t label_id) { return label_id == kPlants || label_id == kPavement; }

bool IsHorizontal(const Eigen::Vector3d& normal_local, const ContextOptions& options) {
  return normal_local.z() >= std::cos(Radians(options.horizontal_max_tilt_deg));
}

std::vector<SurfaceHit> CastThrough(const query::RayScene& scene,
                                    const Eigen::Vector3d& origin_local,
                                    const Eigen::Vector3d& direction_local, int max_hits,
                                    double max_distance_m) {
  std::vector<SurfaceHit> hits;
  const Eigen::Vector3d dir = direction_local.normalized();
  double travelled = 0;
  while (static_cast<int>(hits.size()) < max_hits && travelled < max_distance_m) {
    const Eigen::Vector3d from = origin_local + travelled * dir;
    const auto hit = scene.Cast(from, dir, max_distance_m - travelled);
    if (!hit) break;
    SurfaceHit s;
    s.range_m = travelled + hit->distance_m;
    s.point_local = origin_local + s.range_m * dir;
    s.normal_local = hit->normal_local.dot(dir) > 0 ? -hit->normal_local : hit->normal_local;
    s.label_id = hit->label_id;
    s.feature_id = hit->feature_id;
    hits.push_back(s);
    // Past the surface by more than float precision at this distance, so the next cast does not
    // meet the same triangle (or its neighbour along a shared edge) again.
    travelled = s.range_m + 1e-3 + 1e-5 * s.range_m;
  }
  return hits;
}

DetectionContext ComputeDetectionContext(const query::RayScene& scene, const LocalView& view,
                                         const query::ContextMaps& maps, const Detection& d,
                                         const ContextOptions& o) {
  if (d.component < 0 || d.component >= o.Components())
    Fail("component {} but only {} component height factors (components 0 .. {})", d.component,
         o.Components(), o.Components() - 1);
  if (maps.width != view.camera.width || maps.height != view.camera.height ||
      maps.labels.size() != maps.Pixels() || maps.normals_map.size() != 3 * maps.Pixels())
    Fail("the context maps must hold labels and normals at the camera's size");
  DetectionContext c;
  c.detection = d;
  c.image_height_px = o.component_height_factors[static_cast<size_t>(d.component)] * d.box.Height();
  c.full_body = {d.box.x0, d.box.y0, d.box.x1, d.box.y0 + c.image_height_px};
  c.foot = EstimateFoot(scene, view, c.full_body, c.image_height_px, o);
  c.prior = EstimatePrior(scene, view, d.box, c.image_height_px, o);
  const double third = c.image_height_px / 3;
  for (int r = 0; r < 3; ++r)
    c.regions[r] = Histogram(maps, view, c.full_body.x0, c.full_body.y0 + r * third, c.full_body.x1,
                             c.full_body.y0 + (r + 1) * third, o);
  return c;
}

std::vector<float> AssembleFeatures(const DetectionContext& c, const ContextOptions& o) {
  std::vector<float> f;
  f.reserve(static_cast<size_t>(o.Dimensions()));
  f.push_back(static_cast<float>(c.detection.score));
  AppendEstimate(f, c.foot.Valid(), c.foot.Valid() ? c.foot.HeightM() : 0,
                 c.foot.Valid() ? &c.foot.Contact() : nullptr, o);
  AppendEstimate(f, c.prior.Valid(), c.prior.HeightM(),
                 c.prior.below_head ? &*c.prior.below_head : nullptr, o);
  for (int m = 0; m < o.Components(); ++m) {
    for (const RegionHistogram& h : c.regions) {
      const bool mine = m == c.detection.component;
      for (double x : h.labels) f.push_back(mine ? static_cast<float>(x) : 0.f);
      for (double x : h.normals) f.push_back(mine ? static_cast<float>(x) : 0.f);
    }
  }
  return f;
}

std::vector<std::string> FeatureNames(const ContextOptions& o) {
  std::vector<std::string> names = {"score"};
  for (const char* e : {"foot", "prior"})
    for (const char* v : {"height_sq_error_m2", "walkable_label", "horizontal", "missing"})
      names.push_back(std::string(e) + "." + v);
  for (int m = 0; m < o.Components(); ++m) {
    for (const char* r : kRegionNames) {
      const std::string p = "c" + std::to_string(m) + "." + r + ".";
      for (const char* l : kLabelNames) names.push_back(p + "label." + l);
      for (const char* n : kNormalNames) names.push_back(p + "normal." + n);
    }
  }
  return names;
}

}  // namespace geolift::detect
