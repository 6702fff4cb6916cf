#include "tests/synth/synthetic_campus.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <thread>
#include <utility>

#include "core/camera.h"
#include "core/error.h"
#include "tests/synth/synth_rng.h"

namespace geolift::synth {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector2d;
using Eigen::Vector3d;
using Ring = std::vector<Vector2d>;

constexpr double kPi = 3.14159265358979323846;
constexpr double kGridPerMetre = 64.0;  // polygon vertices lie on a 1/64 m grid
constexpr double kPassageWidthM = 6.0;  // row_across: the passages before the twins

double DegToRad(double deg) { return deg * kPi / 180.0; }
// tan(deg / 2): the parameter of the rational (exactly computable) rotation by deg.
double HalfTan(double deg) { return std::tan(DegToRad(deg) / 2.0); }

double Snap(double v) { return std::round(v * kGridPerMetre) / kGridPerMetre; }
Vector2d Snap(const Vector2d& v) { return {Snap(v.x()), Snap(v.y())}; }

// (cos a, sin a) for t = tan(a / 2), with arithmetic only.
Vector2d RationalTurn(double t) {
  const double d = 1.0 + t * t;
  return {(1.0 - t * t) / d, 2.0 * t / d};
}
Vector2d Turn(const Vector2d& v, const Vector2d& cos_sin) {
  return {cos_sin.x() * v.x() - cos_sin.y() * v.y(), cos_sin.y() * v.x() + cos_sin.x() * v.y()};
}

// ---- Plane geometry (floating point; the exact checks live in the tests).

double Cross(const Vector2d& a, const Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

double SignedArea(const Ring& ring) {
  double sum = 0.0;
  for (size_t i = 1; i + 1 < ring.size(); ++i)
    sum += Cross(ring[i] - ring[0], ring[i + 1] - ring[0]);
  return 0.5 * sum;
}

Ring Reversed(const Ring& ring) { return Ring(ring.rbegin(), ring.rend()); }

// Crossing-number test; points on the boundary may go either way.
bool InRing(const Vector2d& p, const Ring& ring) {
  bool inside = false;
  for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const Vector2d& a = ring[j];
    const Vector2d& b = ring[i];
    if ((a.y() > p.y()) != (b.y() > p.y())) {
      const double x = a.x() + (p.y() - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      if (p.x() < x) inside = !inside;
    }
  }
  return inside;
}

struct Shape {
  Ring exterior;
  std::vector<Ring> holes;
};

bool InShape(const Vector2d& p, const Shape& shape) {
  if (!InRing(p, shape.exterior)) return false;
  for (const Ring& hole : shape.holes) {
    if (InRing(p, hole)) return false;
  }
  return true;
}

double SegmentDistance(const Vector2d& p, const Vector2d& a, const Vector2d& b) {
  const Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

double RingDistance(const Vector2d& p, const Ring& ring) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    best = std::min(best, SegmentDistance(p, ring[j], ring[i]));
  }
  return best;
}

double BoundaryDistance(const Vector2d& p, const Shape& shape) {
  double best = RingDistance(p, shape.exterior);
  for (const Ring& hole : shape.holes) best = std::min(best, RingDistance(p, hole));
  return best;
}

int Orientation(const Vector2d& a, const Vector2d& b, const Vector2d& c) {
  const double o = Cross(b - a, c - a);
  return (o > 0.0) - (o < 0.0);
}

bool OnSegment(const Vector2d& p, const Vector2d& a, const Vector2d& b) {
  return std::min(a.x(), b.x()) <= p.x() && p.x() <= std::max(a.x(), b.x()) &&
         std::min(a.y(), b.y()) <= p.y() && p.y() <= std::max(a.y(), b.y());
}

// Whether the closed segments ab and cd share a point.
bool SegmentsTouch(const Vector2d& a, const Vector2d& b, const Vector2d& c, const Vector2d& d) {
  const int o1 = Orientation(a, b, c), o2 = Orientation(a, b, d);
  const int o3 = Orientation(c, d, a), o4 = Orientation(c, d, b);
  if (o1 != o2 && o3 != o4) return true;
  return (o1 == 0 && OnSegment(c, a, b)) || (o2 == 0 && OnSegment(d, a, b)) ||
         (o3 == 0 && OnSegment(a, c, d)) || (o4 == 0 && OnSegment(b, c, d));
}

// Distance between the regions bounded by two exterior rings: 0 when they meet or nest.
double RingsDistance(const Ring& a, const Ring& b) {
  for (size_t i = 0, j = a.size() - 1; i < a.size(); j = i++) {
    for (size_t k = 0, l = b.size() - 1; k < b.size(); l = k++) {
      if (SegmentsTouch(a[j], a[i], b[l], b[k])) return 0.0;
    }
  }
  if (InRing(a[0], b) || InRing(b[0], a)) return 0.0;
  double best = std::numeric_limits<double>::infinity();
  for (const Vector2d& p : a) best = std::min(best, RingDistance(p, b));
  for (const Vector2d& p : b) best = std::min(best, RingDistance(p, a));
  return best;
}

Eigen::AlignedBox2d RingBox(const Ring& ring) {
  Eigen::AlignedBox2d box;
  for (const Vector2d& p : ring) box.extend(p);
  return box;
}

Ring BoxRing(const Eigen::AlignedBox2d& box) {  // counter-clockwise
  return {box.min(), {box.max().x(), box.min().y()}, box.max(), {box.min().x(), box.max().y()}};
}

Vector2d RingCentroid(const Ring& ring) {
  Vector2d sum = Vector2d::Zero();
  for (const Vector2d& p : ring) sum += p;
  return sum / static_cast<double>(ring.size());
}

// ---- Occlusion.

struct Prism {
  Shape footprint;
  double z_min_m = 0.0;
  double z_max_m = 0.0;
  Eigen::AlignedBox2d box;
};

// Whether a + t (b - a), 0 <= t <= t_end, passes through the prism's interior. The part of the
// segment within the prism's height range is cut at every crossing with a footprint edge, and each
// piece is tested at its midpoint: a proper test for any footprint, also when the segment touches
// an edge.
bool SegmentEntersPrism(const Prism& prism, const Vector3d& a, const Vector3d& b, double t_end) {
  double t0 = 0.0, t1 = t_end;
  const double dz = b.z() - a.z();
  if (dz == 0.0) {
    if (!(a.z() > prism.z_min_m && a.z() < prism.z_max_m)) return false;
  } else {
    double ta = (prism.z_min_m - a.z()) / dz, tb = (prism.z_max_m - a.z()) / dz;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  if (!(t1 > t0)) return false;
  const Vector2d a2 = a.head<2>();
  const Vector2d d2 = b.head<2>() - a2;
  Eigen::AlignedBox2d segment_box(a2 + t0 * d2);
  segment_box.extend(a2 + t1 * d2);
  if (!segment_box.intersects(prism.box)) return false;

  std::vector<double> cuts = {t0, t1};
  auto cut_ring = [&](const Ring& ring) {
    for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
      const Vector2d& c = ring[j];
      const Vector2d e = ring[i] - c;
      const double denom = Cross(d2, e);
      if (denom == 0.0) continue;  // parallel: the midpoints decide
      const double t = Cross(c - a2, e) / denom;
      const double u = Cross(c - a2, d2) / denom;
      if (u >= 0.0 && u <= 1.0 && t > t0 && t < t1) cuts.push_back(t);
    }
  };
  cut_ring(prism.footprint.exterior);
  for (const Ring& hole : prism.footprint.holes) cut_ring(hole);
  std::sort(cuts.begin(), cuts.end());
  for (size_t i = 0; i + 1 < cuts.size(); ++i) {
    if (!(cuts[i + 1] > cuts[i])) continue;
    const double mid = 0.5 * (cuts[i] + cuts[i + 1]);
    if (InShape(a2 + mid * d2, prism.footprint)) return true;
  }
  return false;
}

bool Blocked(const std::vector<Prism>& prisms, const Vector3d& from, const Vector3d& to) {
  const double distance = (to - from).norm();
  if (distance <= 2e-3) return false;
  const double t_end = 1.0 - 1e-3 / distance;  // stop 1 mm short of the surface point
  for (const Prism& prism : prisms) {
    if (SegmentEntersPrism(prism, from, to, t_end)) return true;
  }
  return false;
}

// Prisms of the occluding polygons, with `reference` subtracted from their coordinates.
std::vector<Prism> PrismsOf(const std::vector<MapPolygon>& polygons, const Vector2d& reference) {
  std::vector<Prism> prisms;
  for (const MapPolygon& polygon : polygons) {
    if (!polygon.height_m && polygon.base_height_m <= 0.0) continue;
    Prism prism;
    for (const Vector2d& p : polygon.exterior) prism.footprint.exterior.push_back(p - reference);
    for (const auto& hole : polygon.holes) {
      Ring& ring = prism.footprint.holes.emplace_back();
      for (const Vector2d& p : hole) ring.push_back(p - reference);
    }
    if (polygon.height_m) {
      prism.z_min_m = polygon.base_height_m;
      prism.z_max_m = polygon.base_height_m + *polygon.height_m;
    } else {
      prism.z_min_m = 0.0;
      prism.z_max_m = polygon.base_height_m;
    }
    prism.box = RingBox(prism.footprint.exterior);
    prisms.push_back(std::move(prism));
  }
  return prisms;
}

// The focal lengths and principal point of a camera.
struct PinholePart {
  double fx, fy, cx, cy;
};
PinholePart PinholeOf(const Intrinsics& intrinsics) {
  const auto& p = intrinsics.params;
  if (intrinsics.model == CameraModel::kPinhole) return {p[0], p[1], p[2], p[3]};
  return {p[0], p[0], p[1], p[2]};
}

// The pixel at which a camera (rotation cam_from_frame, centre in the same frame) sees x, a surface
// point with outward normal `normal`; every vector in one frame.
std::optional<Vector2d> ObserveInFrame(const Intrinsics& intrinsics, const Matrix3d& cam_from_frame,
                                       const Vector3d& center, const Vector3d& x,
                                       const Vector3d& normal, Surface surface,
                                       const std::vector<Prism>& prisms, const ViewLimits& limits) {
  const Vector3d ray = x - center;
  const double distance = ray.norm();
  if (!(distance > 0.0 && distance <= limits.max_distance_m)) return std::nullopt;
  const double max_incidence_deg = surface == Surface::kGround ? limits.max_ground_incidence_deg
                                                               : limits.max_facade_incidence_deg;
  if (-ray.dot(normal) / distance < std::cos(DegToRad(max_incidence_deg))) return std::nullopt;
  const Vector3d x_cam = cam_from_frame * ray;
  if (x_cam.z() < limits.min_depth_m) return std::nullopt;
  // Far outside the field of view a distortion polynomial can fold points back into the image.
  const PinholePart pin = PinholeOf(intrinsics);
  const double bound_x = 1.25 * std::max(pin.cx, intrinsics.width_px - pin.cx) / std::abs(pin.fx);
  const double bound_y = 1.25 * std::max(pin.cy, intrinsics.height_px - pin.cy) / std::abs(pin.fy);
  if (std::abs(x_cam.x()) > bound_x * x_cam.z() || std::abs(x_cam.y()) > bound_y * x_cam.z()) {
    return std::nullopt;
  }
  const std::optional<Vector2d> pixel = intrinsics.Project(x_cam);
  if (!pixel || !intrinsics.Contains(*pixel)) return std::nullopt;
  if (Blocked(prisms, center, x)) return std::nullopt;
  return pixel;
}

// A camera rotation from its optical axis (unit, not vertical) and the roll's (cos, sin).
Quaterniond RotationFromForward(const Vector3d& forward, const Vector2d& roll_cos_sin) {
  const Vector3d right = forward.cross(Vector3d::UnitZ()).normalized();
  const Vector3d down = forward.cross(right);
  const double c = roll_cos_sin.x(), s = roll_cos_sin.y();
  Matrix3d cam_from_world;
  cam_from_world.row(0) = (c * right + s * down).transpose();
  cam_from_world.row(1) = (-s * right + c * down).transpose();
  cam_from_world.row(2) = forward.transpose();
  Quaterniond q(cam_from_world);
  q.normalize();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  return q;
}

Quaterniond CanonicalQuaternion(Quaterniond q) {
  q.normalize();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  return q;
}

// ---- The campus builder.

struct PolygonDraft {
  std::string label;
  std::string class_name;
  Shape shape;  // local frame: metres east and north of the site's south-west corner
  std::optional<double> height_m;
  double base_height_m = 0.0;
  std::optional<int> levels;
  bool height_in_map = true;
  std::array<uint8_t, 3> rgb{};  // facade colour of buildings
  bool repeated = false;         // in the row of repeated facades
};

struct Block {
  Eigen::AlignedBox2d outer;     // between road edges and the site's edge
  Eigen::AlignedBox2d interior;  // inside the sidewalk ring
  Eigen::AlignedBox2d lawn;      // the interior less the plaza strip
  std::vector<int> cutouts;      // drafts (buildings, the pond) that are holes in the lawn
  int load = 0;
};

struct PointDraft {
  Surface surface = Surface::kGround;
  int draft = 0;
  std::optional<int> ring_index;
  std::optional<int> edge_index;
  Vector3d x_local = Vector3d::Zero();
  Vector3d normal = Vector3d::UnitZ();
  std::array<uint8_t, 3> rgb{};
  std::vector<std::pair<int, Vector2d>> observations;  // camera index, pixel
};

struct CameraDraft {
  Intrinsics intrinsics;
  Quaterniond cam_from_local = Quaterniond::Identity();
  Vector3d center_local = Vector3d::Zero();
  bool aerial = false;
  int ground_draft = 0;
  int target_draft = -1;  // ground cameras: the building they look at
};

enum class BuildingKind { kCourtyard, kLShape, kRectangle };

uint8_t Channel(double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); }

class CampusBuilder {
 public:
  explicit CampusBuilder(const SynthOptions& options)
      : options_(options),
        rng_(options.seed),
        test_rng_(options.seed ^ 0x746573745f63616dULL),
        sfm_error_rng_(options.seed ^ 0x73666d5f6572726fULL) {}

  SynthScene Build() {
    origin_ = Snap(options_.site_origin_m);
    size_ = Snap(options_.site_size_m);
    LayOutBlocks();
    PlaceBuildings();
    ChooseBuildingsWithoutHeights();
    if (options_.osm_overlaps) {
      AddBlockLawns();
      AddFootways();
    } else {
      AddLawns();
    }
    CheckOrientations();
    MakePrisms();
    SampleBuildingPoints();
    ChooseSfmFrame();
    for (int i = 0; i < options_.cameras; ++i) PlaceGroundCamera(i);
    for (int i = 0; i < options_.aerial_cameras; ++i) PlaceAerialCamera(i);
    SampleGroundPoints();
    for (int i = 0; i < options_.test_cameras; ++i) PlaceTestCamera(i);
    return Assemble();
  }

 private:
  int AddDraft(PolygonDraft draft) {
    drafts_.push_back(std::move(draft));
    return static_cast<int>(drafts_.size()) - 1;
  }

  int AddBoxDraft(const std::string& label, const std::string& class_name,
                  const Eigen::AlignedBox2d& box) {
    PolygonDraft draft;
    draft.label = label;
    draft.class_name = class_name;
    draft.shape.exterior = BoxRing(box);
    return AddDraft(std::move(draft));
  }

  // Road centre lines across a side of `length_m`: about one per 100 m, jittered.
  std::vector<double> RoadCentres(double length_m) {
    const int count = std::max(1, static_cast<int>(std::lround(length_m / 100.0)) - 1);
    const double spacing = length_m / (count + 1);
    const double jitter = std::min(8.0, 0.08 * spacing);
    std::vector<double> centres;
    for (int i = 0; i < count; ++i) {
      centres.push_back(Snap(spacing * (i + 1) + rng_.Uniform(-jitter, jitter)));
    }
    return centres;
  }

  // The intervals between roads (and the site's edges) along one axis.
  std::vector<std::pair<double, double>> BlockIntervals(const std::vector<double>& centres,
                                                        double length_m) {
    std::vector<std::pair<double, double>> intervals;
    double start = 0.0;
    for (double c : centres) {
      intervals.emplace_back(start, Snap(c - options_.road_width_m / 2));
      start = Snap(c + options_.road_width_m / 2);
    }
    intervals.emplace_back(start, length_m);
    return intervals;
  }

  void LayOutBlocks() {
    const double width = size_.x(), height = size_.y();
    const std::vector<double> xs = RoadCentres(width), ys = RoadCentres(height);
    const auto x_blocks = BlockIntervals(xs, width), y_blocks = BlockIntervals(ys, height);
    blocks_x_ = static_cast<int>(x_blocks.size());
    // Roads: east-west ones across the whole site, north-south ones between them.
    for (size_t j = 0; j + 1 < y_blocks.size(); ++j) {
      AddBoxDraft("pavement", "road",
                  Eigen::AlignedBox2d(Vector2d(0.0, y_blocks[j].second),
                                      Vector2d(width, y_blocks[j + 1].first)));
    }
    for (size_t i = 0; i + 1 < x_blocks.size(); ++i) {
      for (const auto& [y0, y1] : y_blocks) {
        AddBoxDraft("pavement", "road",
                    Eigen::AlignedBox2d(Vector2d(x_blocks[i].second, y0),
                                        Vector2d(x_blocks[i + 1].first, y1)));
      }
    }
    // Blocks, each with a sidewalk ring.
    const Vector2d inset(options_.sidewalk_width_m, options_.sidewalk_width_m);
    for (const auto& [y0, y1] : y_blocks) {
      for (const auto& [x0, x1] : x_blocks) {
        Block block;
        block.outer = Eigen::AlignedBox2d(Vector2d(x0, y0), Vector2d(x1, y1));
        block.interior =
            Eigen::AlignedBox2d(Snap(block.outer.min() + inset), Snap(block.outer.max() - inset));
        block.lawn = block.interior;
        PolygonDraft sidewalk;
        sidewalk.label = "pavement";
        sidewalk.class_name = "sidewalk";
        sidewalk.shape.exterior = BoxRing(block.outer);
        sidewalk.shape.holes.push_back(Reversed(BoxRing(block.interior)));
        AddDraft(std::move(sidewalk));
        blocks_.push_back(block);
      }
    }
    std::optional<int> plaza_block;
    if (options_.raised_plaza) {
      // A raised plaza along the south side of one block's interior.
      plaza_block = rng_.Index(static_cast<int>(blocks_.size()));
      Block& block = blocks_[*plaza_block];
      const double depth = Snap(std::min(25.0, 0.3 * block.interior.sizes().y()));
      const double split = block.interior.min().y() + depth;
      PolygonDraft plaza;
      plaza.label = "pavement";
      plaza.class_name = "plaza";
      plaza.base_height_m = options_.plaza_height_m;
      plaza.shape.exterior = BoxRing(
          Eigen::AlignedBox2d(block.interior.min(), Vector2d(block.interior.max().x(), split)));
      AddDraft(std::move(plaza));
      block.lawn =
          Eigen::AlignedBox2d(Vector2d(block.interior.min().x(), split), block.interior.max());
    }
    if (options_.pond) {
      int index = rng_.Index(static_cast<int>(blocks_.size()) - (plaza_block ? 1 : 0));
      if (plaza_block && index >= *plaza_block) ++index;
      Block& block = blocks_[index];
      const Vector2d lawn_size = block.lawn.sizes();
      const double radius = std::min(14.0, 0.22 * lawn_size.minCoeff()) * rng_.Uniform(0.75, 1.0);
      const double margin = radius + 6.0;
      const Vector2d centre(
          rng_.Uniform(block.lawn.min().x() + margin, block.lawn.max().x() - margin),
          rng_.Uniform(block.lawn.min().y() + margin, block.lawn.max().y() - margin));
      // 16 directions 22.5 degrees apart, from square roots only.
      const double c1 = std::sqrt(2.0 + std::sqrt(2.0)) / 2.0,
                   s1 = std::sqrt(2.0 - std::sqrt(2.0)) / 2.0;
      const double c2 = std::sqrt(2.0) / 2.0;
      const Vector2d first_quadrant[4] = {{1.0, 0.0}, {c1, s1}, {c2, c2}, {s1, c1}};
      PolygonDraft pond;
      pond.label = "water";
      pond.class_name = "pond";
      for (int quadrant = 0; quadrant < 4; ++quadrant) {
        for (const Vector2d& d : first_quadrant) {
          Vector2d dir = d;
          for (int q = 0; q < quadrant; ++q) dir = Vector2d(-dir.y(), dir.x());
          pond.shape.exterior.push_back(Snap(centre + radius * rng_.Uniform(0.7, 1.0) * dir));
        }
      }
      block.cutouts.push_back(AddDraft(std::move(pond)));
      block.load += 1;
    }
  }

  // A building footprint centred near the local origin, or nullopt when the sizes do not work out.
  std::optional<Shape> BuildingShape(BuildingKind kind, double shrink) {
    Shape shape;
    switch (kind) {
      case BuildingKind::kCourtyard: {
        const double w = rng_.Uniform(38.0, 52.0) * shrink, d = rng_.Uniform(38.0, 52.0) * shrink;
        const double wall = std::min(rng_.Uniform(10.0, 13.0), (std::min(w, d) - 10.0) / 2.0);
        if (wall < 6.0) return std::nullopt;
        shape.exterior =
            BoxRing(Eigen::AlignedBox2d(Vector2d(-w / 2, -d / 2), Vector2d(w / 2, d / 2)));
        shape.holes.push_back(Reversed(BoxRing(Eigen::AlignedBox2d(
            Vector2d(-w / 2 + wall, -d / 2 + wall), Vector2d(w / 2 - wall, d / 2 - wall)))));
        break;
      }
      case BuildingKind::kLShape: {
        const double w = rng_.Uniform(26.0, 42.0) * shrink, d = rng_.Uniform(26.0, 42.0) * shrink;
        const double cut_w = w * rng_.Uniform(0.4, 0.6), cut_d = d * rng_.Uniform(0.4, 0.6);
        if (w - cut_w < 8.0 || d - cut_d < 8.0) return std::nullopt;
        shape.exterior = {{-w / 2, -d / 2},       {w / 2, -d / 2},
                          {w / 2, d / 2 - cut_d}, {w / 2 - cut_w, d / 2 - cut_d},
                          {w / 2 - cut_w, d / 2}, {-w / 2, d / 2}};
        break;
      }
      case BuildingKind::kRectangle: {
        const double w = rng_.Uniform(16.0, 40.0) * shrink, d = rng_.Uniform(12.0, 24.0) * shrink;
        if (std::min(w, d) < 6.0) return std::nullopt;
        shape.exterior =
            BoxRing(Eigen::AlignedBox2d(Vector2d(-w / 2, -d / 2), Vector2d(w / 2, d / 2)));
        break;
      }
    }
    if (rng_.Chance(0.5)) {  // half of the buildings are turned by up to about 22.6 degrees
      const Vector2d cos_sin = RationalTurn(rng_.Uniform(-0.2, 0.2));
      for (Vector2d& p : shape.exterior) p = Turn(p, cos_sin);
      for (Ring& hole : shape.holes) {
        for (Vector2d& p : hole) p = Turn(p, cos_sin);
      }
    }
    return shape;
  }

  // Tries to put a building of this kind into the block; true when it fits.
  bool TryPlace(int block_index, BuildingKind kind, double shrink) {
    constexpr double kLawnMargin = 4.0, kBuildingGap = 8.0, kPondGap = 5.0;
    Block& block = blocks_[block_index];
    std::optional<Shape> shape = BuildingShape(kind, shrink);
    if (!shape) return false;
    const Eigen::AlignedBox2d box = RingBox(shape->exterior);
    const Vector2d lo = block.lawn.min() + Vector2d(kLawnMargin, kLawnMargin) - box.min();
    const Vector2d hi = block.lawn.max() - Vector2d(kLawnMargin, kLawnMargin) - box.max();
    if (lo.x() > hi.x() || lo.y() > hi.y()) return false;
    const Vector2d shift(rng_.Uniform(lo.x(), hi.x()), rng_.Uniform(lo.y(), hi.y()));
    for (Vector2d& p : shape->exterior) p = Snap(p + shift);
    for (Ring& hole : shape->holes) {
      for (Vector2d& p : hole) p = Snap(p + shift);
    }
    const Eigen::AlignedBox2d placed = RingBox(shape->exterior);
    if (!block.lawn.contains(placed)) return false;
    for (int other : block.cutouts) {
      const double gap = drafts_[other].height_m ? kBuildingGap : kPondGap;
      if (RingsDistance(shape->exterior, drafts_[other].shape.exterior) < gap) return false;
    }
    PolygonDraft building;
    building.label = "building";
    building.class_name = "building";
    building.shape = std::move(*shape);
    const double height =
        rng_.Uniform(options_.min_building_height_m, options_.max_building_height_m);
    building.height_m = std::clamp(std::round(height * 4.0) / 4.0, options_.min_building_height_m,
                                   options_.max_building_height_m);
    if (rng_.Chance(options_.levels_probability)) {
      building.levels = std::max(1, static_cast<int>(*building.height_m / 3.3));
    }
    building.rgb = RandomFacadeRgb();
    AddBuilding(block, std::move(building));
    return true;
  }

  std::array<uint8_t, 3> RandomFacadeRgb() {
    return {Channel(rng_.Uniform(120, 200)), Channel(rng_.Uniform(70, 130)),
            Channel(rng_.Uniform(50, 110))};
  }

  // The building's draft, a cutout of the block's lawn; its index.
  int AddBuilding(Block& block, PolygonDraft building) {
    const int index = AddDraft(std::move(building));
    block.cutouts.push_back(index);
    block.load += 1;
    buildings_.push_back(index);
    return index;
  }

  // The block for the row of repeated facades: the widest lawn without a pond or the plaza, else
  // the widest; with row_across, among the blocks with a block south of them that has no pond
  // (blocks are stored row by row from the south, blocks_x_ to a row).
  int RowBlock() const {
    int best = -1;
    auto score = [&](int b) {
      const Block& block = blocks_[b];
      const bool free = block.cutouts.empty() && block.lawn.isApprox(block.interior);
      return std::pair(free, block.lawn.sizes().x());
    };
    for (int b = 0; b < static_cast<int>(blocks_.size()); ++b) {
      if (options_.row_across && !(b >= blocks_x_ && blocks_[b - blocks_x_].cutouts.empty()))
        continue;
      if (best < 0 || score(b) > score(best)) best = b;
    }
    if (best < 0)
      Fail(
          "synthetic campus: no block of the site has a block without a pond south of it for the "
          "buildings across the row (row_across); ask for a larger site");
    return best;
  }

  // repeated_facades identical rectangles along the south side of one block's lawn, a building gap
  // apart, centred in the lawn's width.
  void PlaceRepeatedRow() {
    constexpr double kLawnMargin = 4.0, kGap = 8.0;
    const int n = options_.repeated_facades;
    const int row_block = RowBlock();
    Block& block = blocks_[row_block];
    const double room_m = block.lawn.sizes().x() - 2.0 * kLawnMargin;
    const double w =
        std::floor(std::min(16.0, (room_m - (n - 1) * kGap) / n) * kGridPerMetre) / kGridPerMetre;
    const double d = Snap(rng_.Uniform(10.0, 14.0));
    if (w < 8.0 || d + 2.0 * kLawnMargin > block.lawn.sizes().y()) {
      Fail(
          "synthetic campus: no room for a row of {} repeated buildings (at least 8 m wide, 8 m "
          "apart) in a {:.1f} m wide block; ask for fewer or a larger site",
          n, block.lawn.sizes().x());
    }
    const double height = std::clamp(
        std::round(rng_.Uniform(options_.min_building_height_m, options_.max_building_height_m) *
                   4.0) /
            4.0,
        options_.min_building_height_m, options_.max_building_height_m);
    const std::optional<int> levels =
        rng_.Chance(options_.levels_probability)
            ? std::optional<int>(std::max(1, static_cast<int>(height / 3.3)))
            : std::nullopt;
    const std::array<uint8_t, 3> rgb = {Channel(rng_.Uniform(120, 200)),
                                        Channel(rng_.Uniform(70, 130)),
                                        Channel(rng_.Uniform(50, 110))};
    const double x0 =
        Snap(block.lawn.min().x() + kLawnMargin + (room_m - n * w - (n - 1) * kGap) / 2);
    const double y0 = Snap(block.lawn.min().y() + kLawnMargin);
    for (int k = 0; k < n; ++k) {
      const Vector2d lo(x0 + k * (w + kGap), y0);
      PolygonDraft building;
      building.label = "building";
      building.class_name = "building";
      building.shape.exterior = BoxRing(Eigen::AlignedBox2d(lo, lo + Vector2d(w, d)));
      building.height_m = height;
      building.levels = levels;
      building.rgb = rgb;
      building.repeated = true;
      const int index = AddDraft(std::move(building));
      block.cutouts.push_back(index);
      block.load += 1;
      buildings_.push_back(index);
      repeated_.push_back(index);
      if (options_.row_annexes && k % 2 == 1) PlaceAnnex(block, lo, w);
    }
    period_m_ = w + kGap;
    row_face_y_ = y0;
    if (options_.row_across) PlaceAcrossRow(row_block - blocks_x_, x0);
  }

  // row_across: buildings along the north side of the lawn south of the row, facing it across the
  // street, cut by a passage before each twin. The passage of twin k lies (k + 1/2) / n of a facade
  // period along that twin's period, so no two passages are a whole number of periods apart, and
  // a spot before one twin's passage is, before every other twin, inside a building.
  void PlaceAcrossRow(int south, double x0) {
    constexpr double kLawnMargin = 4.0, kFaceMargin = 2.0, kDepth = 10.0, kGap = 8.0;
    constexpr double kMinWidth = 4.0;
    Block& block = blocks_[south];
    const int n = options_.repeated_facades;
    if (period_m_ / n < kPassageWidthM / 2 + 1.5) {
      Fail(
          "synthetic campus: {} twins {:.1f} m apart leave no room for a passage before each "
          "across the street (row_across); ask for fewer",
          n, period_m_);
    }
    across_face_y_ = Snap(block.lawn.max().y() - kFaceMargin);
    const double back_y = Snap(across_face_y_ - kDepth);
    const double start = Snap(block.lawn.min().x() + kLawnMargin);
    const double end = Snap(block.lawn.max().x() - kLawnMargin);
    double from = start;
    for (int k = 0; k <= n; ++k) {
      double lo = end, hi = end;  // after the last passage, the rest of the lawn
      if (k < n) {
        const double centre = Snap(x0 - kGap / 2 + k * period_m_ + (k + 0.5) * period_m_ / n);
        passage_x_.push_back(centre);
        lo = std::clamp(Snap(centre - kPassageWidthM / 2), start, end);
        hi = std::clamp(Snap(centre + kPassageWidthM / 2), start, end);
      }
      if (lo - from >= kMinWidth) {
        AddAcrossBuilding(
            block, Eigen::AlignedBox2d(Vector2d(from, back_y), Vector2d(lo, across_face_y_)));
      }
      from = std::max(from, hi);
    }
  }

  void AddAcrossBuilding(Block& block, const Eigen::AlignedBox2d& box) {
    PolygonDraft building;
    building.label = "building";
    building.class_name = "building";
    building.shape.exterior = BoxRing(box);
    building.height_m = std::round(rng_.Uniform(8.0, 20.0) * 4.0) / 4.0;
    building.levels = std::max(1, static_cast<int>(*building.height_m / 3.3));
    building.rgb = RandomFacadeRgb();
    across_.push_back(AddBuilding(block, std::move(building)));
  }

  // A one-storey annex on the front (south) of the row's building at lo, w wide.
  void PlaceAnnex(Block& block, const Vector2d& lo, double w) {
    constexpr double kDepth = 3.0, kInset = 1.0, kHeight = 4.0;
    PolygonDraft annex;
    annex.label = "building";
    annex.class_name = "building";
    annex.shape.exterior = BoxRing(Eigen::AlignedBox2d(Vector2d(lo.x() + kInset, lo.y() - kDepth),
                                                       Vector2d(lo.x() + w - kInset, lo.y())));
    annex.height_m = kHeight;
    annex.levels = 1;
    annex.rgb = {90, 150, 160};  // no draw from rng_: the rest of the campus stays as without
    const int index = AddDraft(std::move(annex));
    block.cutouts.push_back(index);
    block.load += 1;
    buildings_.push_back(index);
  }

  void PlaceBuildings() {
    constexpr int kRounds = 6, kAttempts = 600, kBlockFailures = 60;
    if (options_.repeated_facades > 0) PlaceRepeatedRow();
    for (int k = 0; k < options_.buildings; ++k) {
      const BuildingKind kind = k == 0   ? BuildingKind::kCourtyard
                                : k == 1 ? BuildingKind::kLShape
                                         : BuildingKind::kRectangle;
      double shrink = 1.0;
      bool placed = false;
      for (int round = 0; round < kRounds && !placed; ++round, shrink *= 0.85) {
        std::vector<int> failures(blocks_.size(), 0);
        for (int attempt = 0; attempt < kAttempts && !placed; ++attempt) {
          // Spread the buildings: try the least loaded of the blocks that still seem to have room.
          std::vector<int> candidates;
          int least = std::numeric_limits<int>::max();
          for (size_t b = 0; b < blocks_.size(); ++b) {
            if (failures[b] >= kBlockFailures) continue;
            if (blocks_[b].load < least) {
              least = blocks_[b].load;
              candidates.clear();
            }
            if (blocks_[b].load == least) candidates.push_back(static_cast<int>(b));
          }
          if (candidates.empty()) break;
          const int b = candidates[rng_.Index(static_cast<int>(candidates.size()))];
          if (TryPlace(b, kind, shrink)) {
            placed = true;
          } else {
            ++failures[b];
          }
        }
      }
      if (!placed) {
        Fail(
            "synthetic campus: no room for building {} of {} on a {} m x {} m site with {} m roads;"
            " ask for fewer buildings or a larger site",
            k + 1, options_.buildings, size_.x(), size_.y(), options_.road_width_m);
      }
    }
  }

  void AddLawns() {
    for (const Block& block : blocks_) {
      PolygonDraft lawn;
      lawn.label = "plants";
      lawn.class_name = "lawn";
      lawn.shape.exterior = BoxRing(block.lawn);
      for (int cutout : block.cutouts) {
        lawn.shape.holes.push_back(Reversed(drafts_[cutout].shape.exterior));
      }
      AddDraft(std::move(lawn));
    }
    for (int b : buildings_) {  // courtyards are lawns too
      for (size_t h = 0; h < drafts_[b].shape.holes.size(); ++h) {
        PolygonDraft courtyard;
        courtyard.label = "plants";
        courtyard.class_name = "lawn";
        courtyard.shape.exterior = Reversed(drafts_[b].shape.holes[h]);
        AddDraft(std::move(courtyard));
      }
    }
  }

  // A share of the buildings loses its height attributes, chosen by a generator of its own (the
  // scene's stream of random numbers is not touched).
  void ChooseBuildingsWithoutHeights() {
    const int count = static_cast<int>(
        std::lround(options_.no_height_share * static_cast<double>(buildings_.size())));
    if (count == 0) return;
    Rng pick(options_.seed ^ 0x6e6f5f6865696768ULL);
    std::vector<int> order = buildings_;
    for (size_t k = order.size(); k > 1; --k) {
      std::swap(order[k - 1], order[pick.Index(static_cast<int>(k))]);
    }
    for (int k = 0; k < count; ++k) drafts_[order[k]].height_in_map = false;
  }

  // OSM-style lawns: each covers its block's whole interior, plaza, pond and buildings included.
  void AddBlockLawns() {
    for (const Block& block : blocks_) {
      PolygonDraft lawn;
      lawn.label = "plants";
      lawn.class_name = "lawn";
      lawn.shape.exterior = BoxRing(block.interior);
      AddDraft(std::move(lawn));
    }
  }

  // Footways across each block's lawn from side to side, alternately east-west and north-south,
  // at random places; they run over the lawn and under the buildings in their way.
  void AddFootways() {
    const double w = options_.footway_width_m;
    for (const Block& block : blocks_) {
      const Eigen::AlignedBox2d& lawn = block.lawn;
      for (int f = 0; f < options_.footways_per_block; ++f) {
        const bool east_west = f % 2 == 0;
        const double lo = east_west ? lawn.min().y() : lawn.min().x();
        const double hi = east_west ? lawn.max().y() : lawn.max().x();
        if (hi - lo < 3.0 * w) continue;
        const double at = Snap(rng_.Uniform(lo + w, hi - 2.0 * w));
        const Eigen::AlignedBox2d box =
            east_west ? Eigen::AlignedBox2d(Vector2d(lawn.min().x(), at),
                                            Vector2d(lawn.max().x(), Snap(at + w)))
                      : Eigen::AlignedBox2d(Vector2d(at, lawn.min().y()),
                                            Vector2d(Snap(at + w), lawn.max().y()));
        AddBoxDraft("pavement", "footway", box);
      }
    }
  }

  // The draft of the true surface at p (local frame): the highest label priority among the
  // polygons containing p, the later one on a tie.
  std::optional<int> SurfaceDraftAt(const Vector2d& p) const {
    std::optional<int> best;
    int best_priority = -1;
    for (size_t i = 0; i < drafts_.size(); ++i) {
      const int priority = LabelPriority(drafts_[i].label);
      if (priority < best_priority || !InShape(p, drafts_[i].shape)) continue;
      best = static_cast<int>(i);
      best_priority = priority;
    }
    return best;
  }

  // Exteriors counter-clockwise, holes clockwise: a guard against layout mistakes.
  void CheckOrientations() const {
    for (const PolygonDraft& draft : drafts_) {
      bool ok = SignedArea(draft.shape.exterior) > 0.0;
      for (const Ring& hole : draft.shape.holes) ok = ok && SignedArea(hole) < 0.0;
      if (!ok)
        Fail("synthetic campus: internal error, a {} polygon is mis-oriented", draft.class_name);
    }
  }

  void MakePrisms() {
    for (const PolygonDraft& draft : drafts_) {
      if (!draft.height_m && draft.base_height_m <= 0.0) continue;
      Prism prism;
      prism.footprint = draft.shape;
      prism.z_min_m = draft.height_m ? draft.base_height_m : 0.0;
      prism.z_max_m = draft.base_height_m + draft.height_m.value_or(0.0);
      prism.box = RingBox(draft.shape.exterior);
      prisms_.push_back(std::move(prism));
    }
  }

  Vector2d RandomIn(const Shape& shape, double min_boundary_distance) {
    const Eigen::AlignedBox2d box = RingBox(shape.exterior);
    while (true) {
      const Vector2d p(rng_.Uniform(box.min().x(), box.max().x()),
                       rng_.Uniform(box.min().y(), box.max().y()));
      if (InShape(p, shape) && BoundaryDistance(p, shape) >= min_boundary_distance) return p;
    }
  }

  std::array<uint8_t, 3> Vary(const std::array<uint8_t, 3>& rgb, double amount) {
    const double d = rng_.Uniform(-amount, amount);
    return {Channel(rgb[0] + d), Channel(rgb[1] + d), Channel(rgb[2] + d)};
  }

  void SampleBuildingPoints() {
    const int roof_points =
        static_cast<int>(std::lround(options_.points_per_building * options_.roof_point_fraction));
    const int facade_points = options_.points_per_building - roof_points;
    for (int b : buildings_) {
      const PolygonDraft& building = drafts_[b];
      const double base = building.base_height_m, height = *building.height_m;
      struct Edge {
        int ring, index;
        Vector2d a, b;
      };
      std::vector<Edge> edges;
      std::vector<double> cumulative_m;
      double total_m = 0.0;
      auto add_ring = [&](const Ring& ring, int ring_index) {
        for (size_t i = 0; i < ring.size(); ++i) {
          const Edge edge{ring_index, static_cast<int>(i), ring[i], ring[(i + 1) % ring.size()]};
          total_m += (edge.b - edge.a).norm();
          edges.push_back(edge);
          cumulative_m.push_back(total_m);
        }
      };
      add_ring(building.shape.exterior, 0);
      for (size_t h = 0; h < building.shape.holes.size(); ++h) {
        add_ring(building.shape.holes[h], static_cast<int>(h) + 1);
      }
      for (int i = 0; i < facade_points; ++i) {
        const double at = rng_.Uniform(0.0, total_m);
        const size_t e = std::min(
            edges.size() - 1,
            static_cast<size_t>(std::upper_bound(cumulative_m.begin(), cumulative_m.end(), at) -
                                cumulative_m.begin()));
        const Edge& edge = edges[e];
        const double margin = options_.facade_margin_fraction;
        const double s = rng_.Uniform(0.02, 0.98);
        double z = base + height * rng_.Uniform(margin, 1.0 - margin);
        if (options_.roof_edge_point_fraction > 0.0 &&
            rng_.Chance(options_.roof_edge_point_fraction)) {
          z = base + height;
        }
        const Vector2d along = edge.b - edge.a;
        const Vector2d xy = edge.a + s * along;
        PointDraft point;
        point.surface = Surface::kFacade;
        point.draft = b;
        point.ring_index = edge.ring;
        point.edge_index = edge.index;
        point.x_local = Vector3d(xy.x(), xy.y(), z);
        // Material is on the left of every ring's edges (counter-clockwise exterior, clockwise
        // holes).
        point.normal = Vector3d(along.y(), -along.x(), 0.0).normalized();
        point.rgb = Vary(building.rgb, 25.0);
        points_.push_back(std::move(point));
      }
      for (int i = 0; i < roof_points; ++i) {
        const Vector2d xy = RandomIn(building.shape, 0.05);
        PointDraft point;
        point.surface = Surface::kRoof;
        point.draft = b;
        point.x_local = Vector3d(xy.x(), xy.y(), base + height);
        point.rgb = Vary({95, 95, 100}, 20.0);
        points_.push_back(std::move(point));
      }
    }
  }

  void ChooseSfmFrame() {
    const Vector3d origin3(origin_.x(), origin_.y(), 0.0);
    if (options_.sfm_from_map) {
      sfm_rotation_ = CanonicalQuaternion(Quaterniond(options_.sfm_from_map->rotation));
      sfm_scale_ = options_.sfm_from_map->scale;
      const Matrix3d r = sfm_rotation_.toRotationMatrix();
      sfm_translation_local_ = sfm_scale_ * (r * origin3) + options_.sfm_from_map->translation;
      sfm_from_map_.scale = sfm_scale_;
      sfm_from_map_.rotation = r;
      sfm_from_map_.translation = options_.sfm_from_map->translation;
      map_from_sfm_ = sfm_from_map_.Inverse();
      return;
    }
    sfm_rotation_ = CanonicalQuaternion(rng_.UniformRotation());
    sfm_scale_ =
        std::exp(rng_.Uniform(std::log(options_.min_sfm_scale), std::log(options_.max_sfm_scale)));
    const double offset = options_.sfm_origin_offset_m;
    // The SfM origin, in the local frame.
    const Vector3d sfm_origin_local(size_.x() / 2 + rng_.Uniform(-offset, offset),
                                    size_.y() / 2 + rng_.Uniform(-offset, offset),
                                    rng_.Uniform(-0.1 * offset, 0.1 * offset));
    const Matrix3d r = sfm_rotation_.toRotationMatrix();
    sfm_translation_local_ = -sfm_scale_ * (r * sfm_origin_local);
    map_from_sfm_.scale = 1.0 / sfm_scale_;
    map_from_sfm_.rotation = r.transpose();
    map_from_sfm_.translation = origin3 + sfm_origin_local;
    sfm_from_map_.scale = sfm_scale_;
    sfm_from_map_.rotation = r;
    sfm_from_map_.translation = -sfm_scale_ * (r * (origin3 + sfm_origin_local));
  }

  Vector3d SfmFromLocal(const Vector3d& x_local) const {
    return sfm_scale_ * (sfm_rotation_.toRotationMatrix() * x_local) + sfm_translation_local_;
  }

  Intrinsics MakeIntrinsics(int image_index) {
    if (options_.same_camera && !cameras_.empty()) return cameras_.front().intrinsics;
    return MakeIntrinsics(image_index, rng_);
  }
  Intrinsics MakeIntrinsics(int image_index, Rng& rng) {
    Intrinsics intrinsics;
    intrinsics.width_px = options_.image_width_px;
    intrinsics.height_px = options_.image_height_px;
    switch (options_.camera_model) {
      case CameraModelChoice::kPinhole:
        intrinsics.model = CameraModel::kPinhole;
        break;
      case CameraModelChoice::kSimpleRadial:
        intrinsics.model = CameraModel::kSimpleRadial;
        break;
      case CameraModelChoice::kAlternating:
        intrinsics.model =
            image_index % 2 == 0 ? CameraModel::kPinhole : CameraModel::kSimpleRadial;
        break;
    }
    const double f = options_.focal_length_px * rng.Uniform(0.95, 1.05);
    const double cx = options_.image_width_px / 2.0 + rng.Uniform(-4.0, 4.0);
    const double cy = options_.image_height_px / 2.0 + rng.Uniform(-4.0, 4.0);
    if (intrinsics.model == CameraModel::kPinhole) {
      intrinsics.params = {f, f * rng.Uniform(0.997, 1.003), cx, cy};
    } else {
      intrinsics.params = {f, cx, cy, rng.Uniform(-options_.max_radial_k, options_.max_radial_k)};
    }
    return intrinsics;
  }

  // The ground polygon containing p at least `margin_m` inside, among the drafts `accept` takes.
  template <typename Accept>
  std::optional<int> GroundDraftAt(const Vector2d& p, double margin_m, Accept accept) const {
    for (size_t i = 0; i < drafts_.size(); ++i) {
      const PolygonDraft& draft = drafts_[i];
      if (draft.height_m || !accept(draft)) continue;
      if (InShape(p, draft.shape) && BoundaryDistance(p, draft.shape) >= margin_m) {
        return static_cast<int>(i);
      }
    }
    return std::nullopt;
  }

  // The true ground surface at p when it is the same a margin away in the four axis directions,
  // and neither a building nor water.
  std::optional<int> SurfaceGroundAt(const Vector2d& p, double margin_m) const {
    const std::optional<int> at = SurfaceDraftAt(p);
    if (!at || drafts_[*at].height_m || drafts_[*at].label == "water") return std::nullopt;
    for (const Vector2d& d : {Vector2d(margin_m, 0.0), Vector2d(-margin_m, 0.0),
                              Vector2d(0.0, margin_m), Vector2d(0.0, -margin_m)}) {
      if (SurfaceDraftAt(p + d) != at) return std::nullopt;
    }
    return at;
  }

  double DistanceToBuildings(const Vector2d& p) const {
    double best = std::numeric_limits<double>::infinity();
    for (int b : buildings_) {
      if (InShape(p, drafts_[b].shape)) return 0.0;
      best = std::min(best, BoundaryDistance(p, drafts_[b].shape));
    }
    return best;
  }

  // Observations of every point so far by a candidate camera; with the number of facade points
  // seen.
  std::vector<std::pair<int, Vector2d>> Observe(const CameraDraft& camera,
                                                int* facade_count) const {
    std::vector<std::pair<int, Vector2d>> seen;
    const Matrix3d r = camera.cam_from_local.toRotationMatrix();
    *facade_count = 0;
    for (size_t i = 0; i < points_.size(); ++i) {
      const PointDraft& point = points_[i];
      if (auto pixel = ObserveInFrame(camera.intrinsics, r, camera.center_local, point.x_local,
                                      point.normal, point.surface, prisms_, options_.view)) {
        seen.emplace_back(static_cast<int>(i), *pixel);
        if (point.surface == Surface::kFacade) ++*facade_count;
      }
    }
    return seen;
  }

  void Accept(CameraDraft camera, const std::vector<std::pair<int, Vector2d>>& seen) {
    const int index = static_cast<int>(cameras_.size());
    for (const auto& [point, pixel] : seen) points_[point].observations.emplace_back(index, pixel);
    cameras_.push_back(std::move(camera));
  }

  // Cameras come in walks of cameras_per_building, each a few metres from the last, all looking at
  // the same building; the walks visit the buildings in a random order.
  // A ground camera's rotation: looking along `heading` (unit, horizontal), tilted by `pitch`
  // (cos, sin), rolled by a random angle of up to max_roll_deg.
  Quaterniond GroundRotation(const Vector2d& heading, const Vector2d& pitch, Rng& rng) const {
    const double roll_t = HalfTan(options_.max_roll_deg);
    const Vector3d forward(pitch.x() * heading.x(), pitch.x() * heading.y(), pitch.y());
    return RotationFromForward(forward, RationalTurn(rng.Uniform(-roll_t, roll_t)));
  }

  // The building of which a camera sees the most facade points (-1: none).
  int MostSeenBuilding(const std::vector<std::pair<int, Vector2d>>& seen) const {
    std::map<int, int> counts;
    for (const auto& [point, pixel] : seen) {
      if (points_[point].surface == Surface::kFacade) ++counts[points_[point].draft];
    }
    int best = -1, most = 0;
    for (const auto& [draft, count] : counts) {
      if (count > most) best = draft, most = count;
    }
    return best;
  }

  // The point at arc length s along a box's boundary (counter-clockwise from its south-west
  // corner), and the unit normal into the box there.
  static Vector2d BoxBoundaryPoint(const Eigen::AlignedBox2d& box, double s, Vector2d* inward) {
    const double w = box.sizes().x(), h = box.sizes().y();
    s = std::fmod(s, 2.0 * (w + h));
    if (s < 0.0) s += 2.0 * (w + h);
    if (s < w) return *inward = Vector2d(0, 1), box.min() + Vector2d(s, 0);
    if ((s -= w) < h) return *inward = Vector2d(-1, 0), Vector2d(box.max().x(), box.min().y() + s);
    if ((s -= h) < w) return *inward = Vector2d(0, -1), Vector2d(box.max().x() - s, box.max().y());
    s -= w;
    return *inward = Vector2d(1, 0), Vector2d(box.min().x(), box.max().y() - s);
  }

  // block_walk: camera i camera_step_m after the last along the sidewalk of the block with the
  // most buildings (counter-clockwise), looking into the block and 30 degrees ahead; a place that
  // sees too little moves on by a quarter of a step, up to 25 steps.
  void PlaceBlockWalkCamera(int i) {
    constexpr int kAttempts = 100;
    if (i == 0) {
      auto buildings_in = [&](const Block& block) {
        return std::count_if(block.cutouts.begin(), block.cutouts.end(),
                             [&](int d) { return drafts_[d].height_m.has_value(); });
      };
      for (size_t b = 1; b < blocks_.size(); ++b) {
        if (buildings_in(blocks_[b]) > buildings_in(blocks_[walk_block_]))
          walk_block_ = static_cast<int>(b);
      }
    }
    const Block& block = blocks_[walk_block_];
    const Vector2d half(options_.sidewalk_width_m / 2, options_.sidewalk_width_m / 2);
    const Eigen::AlignedBox2d ring(block.outer.min() + half, block.outer.max() - half);
    const double step = options_.camera_step_m;
    if (i == 0) walk_at_m_ = rng_.Uniform(0.0, 2.0 * ring.sizes().sum());
    const double yaw_t = HalfTan(15.0);
    const double pitch_lo = HalfTan(-options_.max_tilt_deg / 2);
    const double pitch_hi = HalfTan(options_.max_tilt_deg);
    CameraDraft camera;
    camera.intrinsics = MakeIntrinsics(static_cast<int>(cameras_.size()));
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      Vector2d inward;
      const double at_m = walk_at_m_ + 0.25 * attempt * step;
      const Vector2d p = BoxBoundaryPoint(ring, at_m, &inward);
      const std::optional<int> ground = GroundDraftAt(p, 0.3, [](const PolygonDraft& d) {
        return d.class_name == "sidewalk" || d.class_name == "plaza";
      });
      if (!ground) continue;
      const double eye_m = rng_.Uniform(options_.min_eye_height_m, options_.max_eye_height_m);
      camera.center_local = Vector3d(p.x(), p.y(), drafts_[*ground].base_height_m + eye_m);
      camera.ground_draft = *ground;
      // Into the block, turned 30 degrees towards the way the walk goes (clockwise from the
      // inward normal, as the walk runs counter-clockwise round the block).
      const Vector2d ahead = Turn(inward, Vector2d(std::sqrt(3.0) / 2, -0.5));
      const Vector2d heading = Turn(ahead, RationalTurn(rng_.Uniform(-yaw_t, yaw_t)));
      const Vector2d pitch = RationalTurn(rng_.Uniform(pitch_lo, pitch_hi));
      camera.cam_from_local = GroundRotation(heading, pitch, rng_);
      int facade_count = 0;
      const auto seen = Observe(camera, &facade_count);
      if (facade_count < options_.min_facade_points_per_camera) continue;
      camera.target_draft = MostSeenBuilding(seen);
      Accept(std::move(camera), seen);
      walk_at_m_ = at_m + step;
      return;
    }
    Fail("synthetic campus: walk camera {} sees fewer than {} facade points wherever it stands",
         i + 1, options_.min_facade_points_per_camera);
  }

  void PlaceGroundCamera(int i) {
    constexpr int kAttempts = 1000, kNearAttempts = 300;
    if (options_.block_walk) {
      PlaceBlockWalkCamera(i);
      return;
    }
    if (target_order_.empty()) {
      target_order_ = buildings_;
      for (size_t k = target_order_.size(); k > 1; --k) {
        std::swap(target_order_[k - 1], target_order_[rng_.Index(static_cast<int>(k))]);
      }
      if (options_.see_roof_edges) {
        std::stable_partition(target_order_.begin(), target_order_.end(),
                              [&](int b) { return !drafts_[b].height_in_map; });
      }
      if (options_.row_across) {  // the street of the twins is photographed first
        std::stable_partition(target_order_.begin(), target_order_.end(),
                              [&](int b) { return drafts_[b].repeated; });
      }
    }
    const int walk = i / options_.cameras_per_building;
    const bool walk_start = i % options_.cameras_per_building == 0;
    const PolygonDraft& target_draft = drafts_[target_order_[walk % target_order_.size()]];
    const Ring& target = target_draft.shape.exterior;
    const Vector2d centroid = RingCentroid(target);
    double target_radius = 0.0;
    for (const Vector2d& p : target) target_radius = std::max(target_radius, (p - centroid).norm());
    CameraDraft camera;
    camera.intrinsics = MakeIntrinsics(static_cast<int>(cameras_.size()));
    const double yaw_t = HalfTan(12.0);
    const double pitch_lo = HalfTan(-options_.max_tilt_deg / 2);
    const double pitch_hi = HalfTan(options_.max_tilt_deg);
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      Vector2d p;
      if (!walk_start && attempt < kNearAttempts) {
        const Vector2d step = rng_.InDisk(options_.camera_step_m);
        if (step.norm() < 0.3 * options_.camera_step_m) continue;
        p = cameras_.back().center_local.head<2>() + step;
      } else {
        p = centroid + rng_.Uniform(target_radius + 6.0, target_radius + 50.0) * rng_.UnitVector2();
      }
      if (p.x() < 0.5 || p.y() < 0.5 || p.x() > size_.x() - 0.5 || p.y() > size_.y() - 0.5)
        continue;
      const std::optional<int> ground = GroundDraftAt(p, 0.3, [](const PolygonDraft& d) {
        return d.class_name == "sidewalk" || d.class_name == "plaza";
      });
      if (!ground || DistanceToBuildings(p) < 1.0) continue;
      // row_across: the twins are photographed from their street, as a walk down it would.
      if (options_.row_across && target_draft.repeated &&
          !(p.y() > across_face_y_ + 1.0 && p.y() < row_face_y_))
        continue;
      const double eye_m = rng_.Uniform(options_.min_eye_height_m, options_.max_eye_height_m);
      camera.center_local = Vector3d(p.x(), p.y(), drafts_[*ground].base_height_m + eye_m);
      camera.ground_draft = *ground;
      camera.target_draft = target_order_[walk % target_order_.size()];
      const Vector2d heading =
          Turn((centroid - p).normalized(), RationalTurn(rng_.Uniform(-yaw_t, yaw_t)));
      Vector2d pitch = RationalTurn(rng_.Uniform(pitch_lo, pitch_hi));
      if (options_.see_roof_edges) {
        const std::optional<Vector2d> roof_pitch = RoofEdgePitch(camera, target_draft, p);
        if (!roof_pitch) continue;
        pitch = *roof_pitch;
      }
      camera.cam_from_local = GroundRotation(heading, pitch, rng_);
      int facade_count = 0;
      const auto seen = Observe(camera, &facade_count);
      if (facade_count < options_.min_facade_points_per_camera) continue;
      Accept(std::move(camera), seen);
      return;
    }
    Fail(
        "synthetic campus: found no place for camera {} that sees {} facade points; lower "
        "min_facade_points_per_camera or sample more points",
        i + 1, options_.min_facade_points_per_camera);
  }

  // The (cos, sin) of a tilt that puts the target's roof edge in the image of a camera at p (its
  // centre already placed): the nearest roof edge, the highest in view, between 15% and 35% of the
  // half field of view below the image's top edge; nullopt when that needs more than
  // max_roof_tilt_deg.
  std::optional<Vector2d> RoofEdgePitch(const CameraDraft& camera, const PolygonDraft& target,
                                        const Vector2d& p) {
    const PinholePart pin = PinholeOf(camera.intrinsics);
    const double half_fov =
        std::atan(std::min(pin.cy, camera.intrinsics.height_px - pin.cy) / std::abs(pin.fy));
    const double roof_m = target.base_height_m + target.height_m.value_or(0.0);
    const double elevation =
        std::atan2(roof_m - camera.center_local.z(), RingDistance(p, target.shape.exterior));
    const double tilt = elevation - half_fov * rng_.Uniform(0.65, 0.85);
    if (tilt > DegToRad(options_.max_roof_tilt_deg)) return std::nullopt;
    const double low = -DegToRad(options_.max_tilt_deg / 2);
    return Vector2d(std::cos(std::max(tilt, low)), std::sin(std::max(tilt, low)));
  }

  // Aerial cameras orbit one building, 30 degrees apart, looking at its foot from 35-70 m away.
  void PlaceAerialCamera(int i) {
    constexpr int kAttempts = 1000;
    if (i == 0) {
      aerial_target_ = RingCentroid(
          drafts_[buildings_[rng_.Index(static_cast<int>(buildings_.size()))]].shape.exterior);
      aerial_direction_ = rng_.UnitVector2();
    }
    CameraDraft camera;
    camera.aerial = true;
    camera.intrinsics = MakeIntrinsics(static_cast<int>(cameras_.size()));
    const double jitter_t = HalfTan(10.0), roll_t = HalfTan(options_.max_roll_deg);
    const Vector2d step = RationalTurn(HalfTan(30.0));
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      if (attempt > 0 && attempt % 100 == 0) aerial_direction_ = rng_.UnitVector2();
      const Vector2d dir = Turn(aerial_direction_, RationalTurn(rng_.Uniform(-jitter_t, jitter_t)));
      const Vector2d p = aerial_target_ + rng_.Uniform(35.0, 70.0) * dir;
      if (p.x() < 0.5 || p.y() < 0.5 || p.x() > size_.x() - 0.5 || p.y() > size_.y() - 0.5)
        continue;
      const std::optional<int> ground =
          GroundDraftAt(p, 0.3, [](const PolygonDraft&) { return true; });
      if (!ground) continue;
      const double height_m =
          rng_.Uniform(options_.min_aerial_height_m, options_.max_aerial_height_m);
      camera.center_local = Vector3d(p.x(), p.y(), drafts_[*ground].base_height_m + height_m);
      camera.ground_draft = *ground;
      const Vector3d forward =
          (Vector3d(aerial_target_.x(), aerial_target_.y(), 0.0) - camera.center_local)
              .normalized();
      camera.cam_from_local =
          RotationFromForward(forward, RationalTurn(rng_.Uniform(-roll_t, roll_t)));
      int facade_count = 0;
      const auto seen = Observe(camera, &facade_count);
      if (facade_count < options_.min_facade_points_per_camera) continue;
      Accept(std::move(camera), seen);
      aerial_direction_ = Turn(dir, step);
      return;
    }
    Fail("synthetic campus: found no place for aerial camera {} that sees {} facade points", i + 1,
         options_.min_facade_points_per_camera);
  }

  // Whether a test camera is away from every database camera: farther than min_test_distance_m or
  // turned by more than min_test_angle_deg.
  bool AwayFromDatabase(const CameraDraft& camera) const {
    const Vector3d forward = camera.cam_from_local.toRotationMatrix().row(2).transpose();
    const double min_cos = std::cos(DegToRad(options_.min_test_angle_deg));
    for (const CameraDraft& other : cameras_) {
      const Vector3d other_forward = other.cam_from_local.toRotationMatrix().row(2).transpose();
      if ((camera.center_local - other.center_local).norm() <= options_.min_test_distance_m &&
          forward.dot(other_forward) >= min_cos) {
        return false;
      }
    }
    return true;
  }

  // A test camera's rotation: looking along `towards` turned by up to the angle of half-tangent
  // yaw_t, tilted as the ground cameras are; from the test cameras' stream.
  void AimTestCamera(CameraDraft& camera, const Vector2d& towards, double yaw_t) {
    const double pitch_lo = HalfTan(-options_.max_tilt_deg / 2);
    const double pitch_hi = HalfTan(options_.max_tilt_deg);
    const Vector2d heading =
        Turn(towards.normalized(), RationalTurn(test_rng_.Uniform(-yaw_t, yaw_t)));
    const Vector2d pitch = RationalTurn(test_rng_.Uniform(pitch_lo, pitch_hi));
    camera.cam_from_local = GroundRotation(heading, pitch, test_rng_);
  }

  // Whether a test camera sees min_facade_points_per_camera tracked facade points.
  bool SeesTrackedFacades(const CameraDraft& camera) const {
    int facade_count = 0, tracked = 0;
    for (const auto& [point, pixel] : Observe(camera, &facade_count)) {
      const PointDraft& draft = points_[point];
      tracked += draft.surface == Surface::kFacade &&
                 static_cast<int>(draft.observations.size()) >= options_.min_track_length;
    }
    return tracked >= options_.min_facade_points_per_camera;
  }

  // Test cameras: at eye height on a sidewalk or the plaza within max_test_offset_m of a database
  // camera, looking at the building that one looks at with the heading jittered by up to
  // max_test_yaw_deg; from a random stream of their own.
  void PlaceTestCamera(int i) {
    constexpr int kAttempts = 3000;
    if (options_.row_across) {
      PlacePassageTestCamera(i);
      return;
    }
    std::vector<int> anchors;
    for (size_t c = 0; c < cameras_.size(); ++c) {
      const int target = cameras_[c].target_draft;
      if (target >= 0 && (repeated_.empty() || i % 2 == 1 || drafts_[target].repeated))
        anchors.push_back(static_cast<int>(c));
    }
    if (anchors.empty()) Fail("synthetic campus: test cameras need ground cameras to stand near");
    CameraDraft camera;
    camera.intrinsics = MakeIntrinsics(i, test_rng_);
    const double yaw_t = HalfTan(options_.max_test_yaw_deg);
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      const CameraDraft& anchor =
          cameras_[anchors[test_rng_.Index(static_cast<int>(anchors.size()))]];
      const Vector2d centroid = RingCentroid(drafts_[anchor.target_draft].shape.exterior);
      const Vector2d p =
          anchor.center_local.head<2>() + test_rng_.InDisk(options_.max_test_offset_m);
      if (p.x() < 0.5 || p.y() < 0.5 || p.x() > size_.x() - 0.5 || p.y() > size_.y() - 0.5)
        continue;
      const std::optional<int> ground = GroundDraftAt(p, 0.3, [](const PolygonDraft& d) {
        return d.class_name == "sidewalk" || d.class_name == "plaza";
      });
      if (!ground || DistanceToBuildings(p) < 1.0) continue;
      const double eye_m = test_rng_.Uniform(options_.min_eye_height_m, options_.max_eye_height_m);
      camera.center_local = Vector3d(p.x(), p.y(), drafts_[*ground].base_height_m + eye_m);
      camera.ground_draft = *ground;
      camera.target_draft = anchor.target_draft;
      AimTestCamera(camera, centroid - p, yaw_t);
      if (!AwayFromDatabase(camera) || !SeesTrackedFacades(camera)) continue;
      test_cameras_.push_back(std::move(camera));
      return;
    }
    Fail(
        "synthetic campus: found no place for test camera {} away from the database cameras that "
        "sees {} tracked facade points",
        i + 1, options_.min_facade_points_per_camera);
  }

  // Whether any building across the row may be in the camera's view: for each, no side plane of the
  // view frustum (widened as ObserveInFrame's bound) has all of the prism's corners outside it.
  bool AcrossInView(const CameraDraft& camera) const {
    const Matrix3d r = camera.cam_from_local.toRotationMatrix();
    const PinholePart pin = PinholeOf(camera.intrinsics);
    const double bx =
        1.25 * std::max(pin.cx, camera.intrinsics.width_px - pin.cx) / std::abs(pin.fx);
    const double by =
        1.25 * std::max(pin.cy, camera.intrinsics.height_px - pin.cy) / std::abs(pin.fy);
    for (int a : across_) {
      const PolygonDraft& building = drafts_[a];
      std::array<bool, 5> all_outside{true, true, true, true, true};
      for (const Vector2d& v : building.shape.exterior) {
        for (double z : {building.base_height_m, building.base_height_m + *building.height_m}) {
          const Vector3d x = r * (Vector3d(v.x(), v.y(), z) - camera.center_local);
          all_outside[0] = all_outside[0] && x.z() <= 0.0;
          all_outside[1] = all_outside[1] && x.x() > bx * x.z();
          all_outside[2] = all_outside[2] && x.x() < -bx * x.z();
          all_outside[3] = all_outside[3] && x.y() > by * x.z();
          all_outside[4] = all_outside[4] && x.y() < -by * x.z();
        }
      }
      if (std::none_of(all_outside.begin(), all_outside.end(), [](bool b) { return b; }))
        return true;
    }
    return false;
  }

  // Whether every twin spot of a camera before twin k (its place moved by a whole number of facade
  // periods to before another twin) is inside a building across, at least margin_m from its walls.
  bool TwinSpotsInsideAcross(const CameraDraft& camera, int k, double margin_m) const {
    for (int other = 0; other < static_cast<int>(repeated_.size()); ++other) {
      if (other == k) continue;
      const Vector2d spot = camera.center_local.head<2>() + Vector2d((other - k) * period_m_, 0.0);
      const bool inside = std::any_of(across_.begin(), across_.end(), [&](int a) {
        return InShape(spot, drafts_[a].shape) &&
               BoundaryDistance(spot, drafts_[a].shape) >= margin_m;
      });
      if (!inside) return false;
    }
    return true;
  }

  // row_across: test camera i stands 1 m back in the passage before twin i % n (up to half a metre
  // off its middle), looking at that twin across the street with the heading jittered by up to 10
  // degrees, where no building across is in view and every twin spot is inside one.
  void PlacePassageTestCamera(int i) {
    constexpr int kAttempts = 3000;
    constexpr double kBackM = 1.0, kSpotMarginM = 0.9;
    const int k = i % static_cast<int>(repeated_.size());
    const Vector2d target = RingCentroid(drafts_[repeated_[k]].shape.exterior);
    CameraDraft camera;
    camera.intrinsics = MakeIntrinsics(i, test_rng_);
    const double yaw_t = HalfTan(10.0);
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      const Vector2d p(passage_x_[k] + test_rng_.Uniform(-0.5, 0.5), across_face_y_ - kBackM);
      const std::optional<int> ground =
          GroundDraftAt(p, 0.3, [](const PolygonDraft& d) { return d.class_name == "lawn"; });
      if (!ground) continue;
      const double eye_m = test_rng_.Uniform(options_.min_eye_height_m, options_.max_eye_height_m);
      camera.center_local = Vector3d(p.x(), p.y(), drafts_[*ground].base_height_m + eye_m);
      camera.ground_draft = *ground;
      camera.target_draft = repeated_[k];
      AimTestCamera(camera, target - p, yaw_t);
      if (!AwayFromDatabase(camera) || AcrossInView(camera) ||
          !TwinSpotsInsideAcross(camera, k, kSpotMarginM) || !SeesTrackedFacades(camera))
        continue;
      test_cameras_.push_back(std::move(camera));
      return;
    }
    Fail(
        "synthetic campus: found no place in the passage before twin {} for test camera {} that "
        "sees {} tracked facade points with the buildings across out of view",
        k + 1, i + 1, options_.min_facade_points_per_camera);
  }

  // Ground points where the cameras look: in a disk of ground_point_radius_m whose centre is that
  // far in front of a random camera.
  void SampleGroundPoints() {
    constexpr int kAttempts = 50;
    const double radius = options_.ground_point_radius_m;
    for (int g = 0; g < options_.ground_points; ++g) {
      for (int attempt = 0; attempt < kAttempts; ++attempt) {
        const CameraDraft& near = cameras_[rng_.Index(static_cast<int>(cameras_.size()))];
        const Vector3d forward = near.cam_from_local.toRotationMatrix().row(2).transpose();
        const Vector2d heading = forward.head<2>().norm() > 1e-6
                                     ? Vector2d(forward.head<2>().normalized())
                                     : Vector2d::Zero();
        const Vector2d p = near.center_local.head<2>() + radius * heading + rng_.InDisk(radius);
        if (p.x() < 0.05 || p.y() < 0.05 || p.x() > size_.x() - 0.05 || p.y() > size_.y() - 0.05) {
          continue;
        }
        const std::optional<int> ground =
            options_.osm_overlaps
                ? SurfaceGroundAt(p, 0.05)
                : GroundDraftAt(p, 0.05, [](const PolygonDraft& d) { return d.label != "water"; });
        if (!ground) continue;
        const PolygonDraft& draft = drafts_[*ground];
        PointDraft point;
        point.surface = Surface::kGround;
        point.draft = *ground;
        point.x_local = Vector3d(p.x(), p.y(), draft.base_height_m);
        std::array<uint8_t, 3> rgb{110, 110, 110};
        if (draft.class_name == "road") rgb = {62, 62, 68};
        if (draft.class_name == "sidewalk") rgb = {150, 148, 145};
        if (draft.class_name == "plaza") rgb = {196, 184, 160};
        if (draft.class_name == "lawn") rgb = {72, 138, 60};
        point.rgb = Vary(rgb, 15.0);
        for (size_t c = 0; c < cameras_.size(); ++c) {
          const CameraDraft& camera = cameras_[c];
          if (auto pixel = ObserveInFrame(
                  camera.intrinsics, camera.cam_from_local.toRotationMatrix(), camera.center_local,
                  point.x_local, point.normal, point.surface, prisms_, options_.view)) {
            point.observations.emplace_back(static_cast<int>(c), *pixel);
          }
        }
        points_.push_back(std::move(point));
        break;
      }
    }
  }

  SynthCamera MakeCamera(const CameraDraft& draft, int image_id, std::string name) const {
    const Vector3d origin3(origin_.x(), origin_.y(), 0.0);
    SynthCamera camera;
    camera.image_id = image_id;
    camera.name = std::move(name);
    camera.intrinsics = draft.intrinsics;
    camera.aerial = draft.aerial;
    camera.ground_polygon_id = draft.ground_draft + 1;
    camera.center_map = origin3 + draft.center_local;
    camera.cam_from_map.rotation = draft.cam_from_local;
    camera.cam_from_map.translation =
        -(draft.cam_from_local.toRotationMatrix() * camera.center_map);
    // x_cam (scaled by the SfM scale) = R_cam * R_sfm^T * (x_sfm - centre_sfm).
    camera.cam_from_sfm.rotation =
        CanonicalQuaternion(draft.cam_from_local * sfm_rotation_.conjugate());
    const Vector3d center_sfm = SfmFromLocal(draft.center_local);
    camera.cam_from_sfm.translation =
        -(camera.cam_from_sfm.rotation.toRotationMatrix() * center_sfm);
    return camera;
  }

  // The error of a tracked point's SfM position (map metres, local frame): SynthOptions'
  // sfm_depth_noise_fraction along the first observer's ray, or an outlier's jump.
  Vector3d SfmError(const PointDraft& draft) {
    Vector3d error = Vector3d::Zero();
    if (options_.sfm_depth_noise_fraction > 0.0 && !draft.observations.empty()) {
      const Vector3d ray = draft.x_local - cameras_[draft.observations.front().first].center_local;
      error += options_.sfm_depth_noise_fraction * sfm_error_rng_.Normal() * ray;
    }
    if (options_.sfm_outlier_fraction > 0.0 &&
        sfm_error_rng_.Chance(options_.sfm_outlier_fraction)) {
      const double r = options_.sfm_outlier_range_m;
      error += Vector3d(sfm_error_rng_.Uniform(-r, r), sfm_error_rng_.Uniform(-r, r),
                        sfm_error_rng_.Uniform(-r, r));
    }
    return error;
  }

  SynthScene Assemble() {
    SynthScene scene;
    scene.options = options_;
    scene.site_min_map = origin_;
    scene.site_max_map = origin_ + size_;
    scene.sfm_from_map = sfm_from_map_;
    scene.map_from_sfm = map_from_sfm_;
    const Vector3d origin3(origin_.x(), origin_.y(), 0.0);

    for (size_t i = 0; i < drafts_.size(); ++i) {
      const PolygonDraft& draft = drafts_[i];
      MapPolygon polygon;
      polygon.id = static_cast<int>(i) + 1;
      polygon.label = draft.label;
      polygon.class_name = draft.class_name;
      for (const Vector2d& p : draft.shape.exterior) polygon.exterior.push_back(origin_ + p);
      for (const Ring& hole : draft.shape.holes) {
        auto& ring = polygon.holes.emplace_back();
        for (const Vector2d& p : hole) ring.push_back(origin_ + p);
      }
      polygon.height_m = draft.height_m;
      polygon.base_height_m = draft.base_height_m;
      polygon.levels = draft.levels;
      polygon.height_in_map = draft.height_in_map;
      if (draft.height_m) {
        polygon.facade_style = draft.repeated ? repeated_.front() + 1 : polygon.id;
      }
      scene.polygons.push_back(std::move(polygon));
    }
    for (int index : repeated_) scene.repeated_building_ids.push_back(index + 1);
    for (int index : across_) scene.across_building_ids.push_back(index + 1);

    for (size_t i = 0; i < cameras_.size(); ++i) {
      const int id = static_cast<int>(i) + 1;
      scene.cameras.push_back(MakeCamera(cameras_[i], id, fmt::format("img_{:04d}.jpg", id)));
    }
    for (size_t i = 0; i < test_cameras_.size(); ++i) {
      const int id = static_cast<int>(i) + 1;
      scene.test_cameras.push_back(
          MakeCamera(test_cameras_[i], id, fmt::format("test_{:04d}.jpg", id)));
    }

    std::vector<int> next_point2d(cameras_.size(), 0);
    for (const PointDraft& draft : points_) {
      if (static_cast<int>(draft.observations.size()) < options_.min_track_length) continue;
      SynthPoint point;
      point.point3d_id = static_cast<int>(scene.points.size()) + 1;
      point.surface = draft.surface;
      point.polygon_id = draft.draft + 1;
      point.ring_index = draft.ring_index;
      point.edge_index = draft.edge_index;
      point.xyz_map = origin3 + draft.x_local;
      point.normal_map = draft.normal;
      point.xyz_sfm = SfmFromLocal(draft.x_local + SfmError(draft));
      if (options_.point_noise_sigma_m > 0.0) {
        point.xyz_sfm += sfm_scale_ * options_.point_noise_sigma_m * rng_.Normal3();
      }
      point.rgb = draft.rgb;
      for (const auto& [camera, pixel] : draft.observations) {
        Observation observation;
        observation.camera_index = camera;
        observation.point2d_index = next_point2d[camera]++;
        observation.pixel = pixel;
        if (options_.pixel_noise_sigma_px > 0.0) {
          const double dx = rng_.Normal(), dy = rng_.Normal();
          observation.pixel += options_.pixel_noise_sigma_px * Vector2d(dx, dy);
        }
        point.observations.push_back(observation);
      }
      scene.points.push_back(std::move(point));
    }
    return scene;
  }

  const SynthOptions& options_;
  Rng rng_;
  Rng test_rng_;       // the test cameras' own stream
  Rng sfm_error_rng_;  // SfmError's
  Vector2d origin_ = Vector2d::Zero();
  Vector2d size_ = Vector2d::Zero();
  std::vector<PolygonDraft> drafts_;
  std::vector<Block> blocks_;
  std::vector<int> buildings_;  // draft indices
  std::vector<Prism> prisms_;
  std::vector<PointDraft> points_;
  std::vector<CameraDraft> cameras_;
  std::vector<CameraDraft> test_cameras_;
  std::vector<int> repeated_;      // draft indices of the row of repeated facades
  double period_m_ = 0.0;          // of the row: from one twin to the next
  std::vector<int> across_;        // row_across: draft indices of the buildings across the street
  std::vector<double> passage_x_;  // and the middle of the passage before each twin
  double across_face_y_ = 0.0;     // their street side
  double row_face_y_ = 0.0;        // and the row's
  int blocks_x_ = 1;               // blocks in a row of blocks (blocks_ go row by row)
  std::vector<int> target_order_;
  int walk_block_ = 0;      // block_walk: the block walked round
  double walk_at_m_ = 0.0;  // and where along its sidewalk the walk is
  Vector2d aerial_target_ = Vector2d::Zero();
  Vector2d aerial_direction_ = Vector2d::UnitX();
  Quaterniond sfm_rotation_ = Quaterniond::Identity();
  double sfm_scale_ = 1.0;
  Vector3d sfm_translation_local_ = Vector3d::Zero();  // sfm_from_local's translation
  Similarity3 sfm_from_map_;
  Similarity3 map_from_sfm_;
};

// Throws unless lo <= value <= hi (NaN included).
void CheckRange(std::string_view name, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    Fail("synthetic campus option {} = {} is outside [{}, {}]", name, value, lo, hi);
  }
}

}  // namespace

Eigen::Vector3d Similarity3::Apply(const Eigen::Vector3d& x_from) const {
  return scale * (rotation * x_from) + translation;
}

Similarity3 Similarity3::Inverse() const {
  Similarity3 inverse;
  inverse.scale = 1.0 / scale;
  inverse.rotation = rotation.transpose();
  inverse.translation = -(inverse.scale * (inverse.rotation * translation));
  return inverse;
}

Eigen::Matrix3d RigidPose::RotationMatrix() const { return rotation.toRotationMatrix(); }

Eigen::Vector3d RigidPose::Apply(const Eigen::Vector3d& x_from) const {
  return RotationMatrix() * x_from + translation;
}

Eigen::Vector3d RigidPose::Center() const { return -(RotationMatrix().transpose() * translation); }

std::string_view CameraModelName(CameraModel model) {
  return model == CameraModel::kPinhole ? "PINHOLE" : "SIMPLE_RADIAL";
}

std::optional<Eigen::Vector2d> Intrinsics::Project(const Eigen::Vector3d& x_cam) const {
  if (params.size() != 4) {  // both models have four
    Fail("{} camera has {} parameters, expected 4", CameraModelName(model), params.size());
  }
  if (!(x_cam.z() > 0.0)) return std::nullopt;
  const double u = x_cam.x() / x_cam.z(), v = x_cam.y() / x_cam.z();
  if (model == CameraModel::kPinhole) {
    return Eigen::Vector2d(params[0] * u + params[2], params[1] * v + params[3]);
  }
  // COLMAP's SIMPLE_RADIAL: (u, v) * (1 + k r^2), then f and the principal point.
  const double radial = params[3] * (u * u + v * v);
  return Eigen::Vector2d(params[0] * (u + u * radial) + params[1],
                         params[0] * (v + v * radial) + params[2]);
}

bool Intrinsics::Contains(const Eigen::Vector2d& pixel) const {
  return pixel.x() >= 0.0 && pixel.x() < width_px && pixel.y() >= 0.0 && pixel.y() < height_px;
}

std::string_view SurfaceName(Surface surface) {
  switch (surface) {
    case Surface::kFacade:
      return "facade";
    case Surface::kRoof:
      return "roof";
    case Surface::kGround:
      return "ground";
  }
  return "ground";
}

void SynthOptions::Check() const {
  CheckRange("epsg", epsg, 1, 999999);
  CheckRange("site_origin_m.x", site_origin_m.x(), -1e7, 1e7);
  CheckRange("site_origin_m.y", site_origin_m.y(), -1e7, 1e7);
  CheckRange("site_size_m.x", site_size_m.x(), 120.0, 5000.0);
  CheckRange("site_size_m.y", site_size_m.y(), 120.0, 5000.0);
  CheckRange("road_width_m", road_width_m, 3.0, 30.0);
  CheckRange("sidewalk_width_m", sidewalk_width_m, 1.0, 10.0);
  if (raised_plaza) CheckRange("plaza_height_m", plaza_height_m, 0.05, 5.0);
  CheckRange("buildings", buildings, 2, 1000);
  CheckRange("min_building_height_m", min_building_height_m, 2.0, 500.0);
  CheckRange("max_building_height_m", max_building_height_m, min_building_height_m, 500.0);
  CheckRange("levels_probability", levels_probability, 0.0, 1.0);
  CheckRange("points_per_building", points_per_building, 0, 1000000);
  CheckRange("roof_point_fraction", roof_point_fraction, 0.0, 1.0);
  CheckRange("ground_points", ground_points, 0, 10000000);
  CheckRange("ground_point_radius_m", ground_point_radius_m, 0.1, 1000.0);
  CheckRange("cameras_per_building", cameras_per_building, 1, 1000);
  CheckRange("camera_step_m", camera_step_m, 0.1, 100.0);
  CheckRange("min_track_length", min_track_length, 1, 1000000);
  CheckRange("cameras", cameras, 1, 100000);
  CheckRange("aerial_cameras", aerial_cameras, 0, 100000);
  CheckRange("image_width_px", image_width_px, 16, 100000);
  CheckRange("image_height_px", image_height_px, 16, 100000);
  CheckRange("focal_length_px", focal_length_px, 1.0, 1e6);
  CheckRange("max_radial_k", max_radial_k, 0.0, 0.2);
  CheckRange("min_eye_height_m", min_eye_height_m, 0.1, 10.0);
  CheckRange("max_eye_height_m", max_eye_height_m, min_eye_height_m, 10.0);
  CheckRange("max_tilt_deg", max_tilt_deg, 0.0, 45.0);
  CheckRange("max_roll_deg", max_roll_deg, 0.0, 45.0);
  if (aerial_cameras > 0) {
    CheckRange("min_aerial_height_m", min_aerial_height_m, max_building_height_m + 1.0, 10000.0);
    CheckRange("max_aerial_height_m", max_aerial_height_m, min_aerial_height_m, 10000.0);
  }
  CheckRange("min_facade_points_per_camera", min_facade_points_per_camera, 0, 1000000);
  CheckRange("view.min_depth_m", view.min_depth_m, 1e-3, 1e6);
  CheckRange("view.max_distance_m", view.max_distance_m, view.min_depth_m, 1e7);
  CheckRange("view.max_facade_incidence_deg", view.max_facade_incidence_deg, 1.0, 90.0);
  CheckRange("view.max_ground_incidence_deg", view.max_ground_incidence_deg, 1.0, 90.0);
  if (sfm_from_map) {
    CheckRange("sfm_from_map.scale", sfm_from_map->scale, 1e-9, 1e9);
    const Eigen::Matrix3d& r = sfm_from_map->rotation;
    if (!r.allFinite() || (r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-9 ||
        r.determinant() < 0.0) {
      Fail("synthetic campus option sfm_from_map.rotation is not a rotation matrix");
    }
    if (!sfm_from_map->translation.allFinite()) {
      Fail("synthetic campus option sfm_from_map.translation is not finite");
    }
  }
  CheckRange("min_sfm_scale", min_sfm_scale, 1e-6, 1e6);
  CheckRange("max_sfm_scale", max_sfm_scale, min_sfm_scale, 1e6);
  CheckRange("sfm_origin_offset_m", sfm_origin_offset_m, 0.0, 1e6);
  CheckRange("point_noise_sigma_m", point_noise_sigma_m, 0.0, 1e3);
  CheckRange("pixel_noise_sigma_px", pixel_noise_sigma_px, 0.0, 1e3);
  CheckRange("sfm_depth_noise_fraction", sfm_depth_noise_fraction, 0.0, 1.0);
  CheckRange("sfm_outlier_fraction", sfm_outlier_fraction, 0.0, 1.0);
  CheckRange("sfm_outlier_range_m", sfm_outlier_range_m, 0.0, 1e4);
  CheckRange("footways_per_block", footways_per_block, 0, 100);
  CheckRange("footway_width_m", footway_width_m, 0.5, 20.0);
  CheckRange("no_height_share", no_height_share, 0.0, 1.0);
  CheckRange("facade_margin_fraction", facade_margin_fraction, 0.0, 0.49);
  CheckRange("roof_edge_point_fraction", roof_edge_point_fraction, 0.0, 1.0);
  CheckRange("max_roof_tilt_deg", max_roof_tilt_deg, 0.0, 80.0);
  CheckRange("repeated_facades", repeated_facades, 0, 50);
  if (repeated_facades == 1)
    Fail("synthetic campus option repeated_facades = 1: a row needs 2 or more");
  if (row_across && repeated_facades == 0)
    Fail("synthetic campus option row_across needs a row of repeated facades");
  CheckRange("test_cameras", test_cameras, 0, 100000);
  CheckRange("min_test_distance_m", min_test_distance_m, 0.0, 1000.0);
  CheckRange("min_test_angle_deg", min_test_angle_deg, 0.0, 180.0);
  CheckRange("max_test_yaw_deg", max_test_yaw_deg, 0.0, 60.0);
  CheckRange("max_test_offset_m", max_test_offset_m, 0.1, 1000.0);
}

SynthOptions AcceptanceOptions(bool small) {
  SynthOptions o;
  o.seed = 12;
  o.osm_overlaps = true;
  o.no_height_share = 1.0 / 3.0;
  o.see_roof_edges = true;
  o.facade_margin_fraction = 0.0;
  o.roof_edge_point_fraction = 0.02;
  o.roof_point_fraction = 0.0;
  o.cameras_per_building = 3;
  if (small) {
    o.site_size_m = {200.0, 200.0};
    o.buildings = 6;
    o.points_per_building = 500;
    o.ground_points = 900;
    o.image_width_px = 320;
    o.image_height_px = 240;
    o.focal_length_px = 275.0;
  } else {
    o.points_per_building = 1000;
    o.ground_points = 2500;
  }
  o.cameras = o.cameras_per_building * o.buildings;
  return o;
}

SynthOptions SparseWalkOptions() {
  SynthOptions o;
  o.seed = 15;
  o.site_size_m = {200.0, 200.0};
  o.buildings = 6;
  o.cameras = 30;
  o.camera_step_m = 4.0;
  o.block_walk = true;
  o.same_camera = true;
  o.points_per_building = 800;
  o.ground_points = 120;
  o.sfm_depth_noise_fraction = 0.02;
  o.sfm_outlier_fraction = 0.02;
  return o;
}

void GcpOptions::Check() const {
  if (corners_per_building) CheckRange("corners_per_building", *corners_per_building, 1, 1000000);
  CheckRange("click_sigma_m", click_sigma_m, 0.0, 1e4);
}

GcpOptions NoisyGcpOptions(double click_sigma_m, uint64_t seed) {
  GcpOptions o;
  o.with_heights = true;
  o.foot_only = true;
  o.corners_per_building = 2;
  o.click_sigma_m = click_sigma_m;
  o.seed = seed;
  return o;
}

std::string GcpCsv(const SynthScene& scene, const GcpOptions& options) {
  options.Check();
  Rng rng(options.seed);
  std::string text = "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n";
  for (const MapPolygon& polygon : scene.polygons) {
    if (!polygon.IsBuilding()) continue;
    const int n = static_cast<int>(polygon.exterior.size());
    std::vector<int> corners;
    if (options.corners_per_building && *options.corners_per_building < n) {
      const int k = *options.corners_per_building;
      for (int c = 0; c < k; ++c) corners.push_back(c * n / k);
    } else {
      for (int c = 0; c < n; ++c) corners.push_back(c);
    }
    std::vector<double> heights = {polygon.base_height_m};
    if (!options.foot_only) heights.push_back(polygon.base_height_m + *polygon.height_m);
    for (double z : heights) {
      for (int c : corners) {
        const Vector3d map(polygon.exterior[c].x(), polygon.exterior[c].y(), z);
        const Vector3d sfm = scene.sfm_from_map.Apply(map);
        // Every written coordinate its own draw, in a fixed order (x, y, z).
        const double ex = options.click_sigma_m * rng.Normal();
        const double ey = options.click_sigma_m * rng.Normal();
        const double ez = options.click_sigma_m * rng.Normal();
        text +=
            fmt::format("{},{},{},{},{},{}\n", sfm.x(), sfm.y(), sfm.z(), map.x() + ex,
                        map.y() + ey, options.with_heights ? fmt::format("{}", map.z() + ez) : "");
      }
    }
  }
  return text;
}

int LabelPriority(std::string_view label) {
  if (label == "building") return 4;
  if (label == "water") return 3;
  if (label == "pavement") return 2;
  if (label == "plants") return 1;
  return 0;
}

bool PolygonContains(const MapPolygon& polygon, const Eigen::Vector2d& p) {
  if (!InRing(p, polygon.exterior)) return false;
  for (const auto& hole : polygon.holes) {
    if (InRing(p, hole)) return false;
  }
  return true;
}

// geolift's label ids (the geolift.labels table of the schema).
uint8_t TruthLabelId(std::string_view label) {
  if (label == "building") return 1;
  if (label == "plants") return 2;
  if (label == "pavement") return 3;
  if (label == "water") return 4;
  return 0;
}

namespace {
constexpr uint8_t kSkyId = 5, kUnknownId = 0;
}  // namespace

std::optional<int> TrueSurfacePolygonAt(const SynthScene& scene, const Eigen::Vector2d& p_map) {
  std::optional<int> best;
  int best_priority = -1;
  for (const MapPolygon& polygon : scene.polygons) {
    const int priority = LabelPriority(polygon.label);
    if (priority < best_priority || !PolygonContains(polygon, p_map)) continue;
    best = polygon.id;
    best_priority = priority;
  }
  return best;
}

std::optional<double> TrueGroundHeightAt(const SynthScene& scene, const Eigen::Vector2d& p_map) {
  const std::optional<int> id = TrueSurfacePolygonAt(scene, p_map);
  if (!id) return std::nullopt;
  return scene.Polygon(*id).base_height_m;
}

std::string TrueLabelAt(const SynthScene& scene, const Eigen::Vector2d& p_map) {
  const std::optional<int> id = TrueSurfacePolygonAt(scene, p_map);
  return id ? scene.Polygon(*id).label : "unknown";
}

std::string TruthLegendJson() {
  return "{\n  \"0\": \"unknown\",\n  \"1\": \"building\",\n  \"2\": \"plants\",\n  \"3\": "
         "\"pavement\",\n  \"4\": \"water\",\n  \"5\": \"sky\"\n}\n";
}

namespace {

// The true scene seen from one camera: ray casts through any pixel.
class TruthCaster {
 public:
  TruthCaster(const SynthScene& scene, const SynthCamera& camera)
      : scene_(scene),
        reference_(camera.center_map.head<2>()),
        center_(0.0, 0.0, camera.center_map.z()),
        site_(scene.site_min_map - reference_, scene.site_max_map - reference_),
        map_from_cam_(camera.cam_from_map.RotationMatrix().transpose()) {
    for (const MapPolygon& polygon : scene.polygons) {
      if (!polygon.height_m && polygon.base_height_m <= 0.0) continue;
      Solid solid;
      solid.prism = PrismsOf({polygon}, reference_).front();
      solid.wall_label = TruthLabelId(polygon.label);
      solid.building = polygon.height_m.has_value();
      solids_.push_back(std::move(solid));
    }
    intrinsics_.model = camera.intrinsics.model == CameraModel::kPinhole
                            ? geolift::CameraModel::kPinhole
                            : geolift::CameraModel::kSimpleRadial;
    intrinsics_.width = camera.intrinsics.width_px;
    intrinsics_.height = camera.intrinsics.height_px;
    intrinsics_.params = camera.intrinsics.params;
    intrinsics_.Check();
  }

  const Camera& intrinsics() const { return intrinsics_; }

  TruthHit Cast(const Vector2d& pixel) const {
    const Vector2d xy = intrinsics_.CamFromImg(pixel);
    // With the camera-frame direction (x, y, 1), t is the depth along the optical axis.
    const Vector3d d = map_from_cam_ * Vector3d(xy.x(), xy.y(), 1.0);
    const Vector2d d2 = d.head<2>();
    double best_t = std::numeric_limits<double>::infinity();
    std::optional<uint8_t> label;  // nullopt: the ground's label at the hit
    for (const Solid& solid : solids_) {
      const Prism& prism = solid.prism;
      // The top, from above.
      if (d.z() < 0.0 && center_.z() > prism.z_max_m) {
        const double t = (prism.z_max_m - center_.z()) / d.z();
        if (t < best_t) {
          const Vector2d q = t * d2;
          if (prism.box.contains(q) && InShape(q, prism.footprint)) {
            best_t = t;
            label = solid.building ? std::optional<uint8_t>(1) : std::nullopt;
          }
        }
      }
      // The walls, from outside: material on the left of every ring edge.
      auto walls = [&](const Ring& ring) {
        for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
          const Vector2d& a = ring[j];
          const Vector2d e = ring[i] - a;
          const Vector2d outward(e.y(), -e.x());
          if (!(d2.dot(outward) < 0.0)) continue;
          const double denom = Cross(d2, e);
          if (denom == 0.0) continue;
          const double t = Cross(a, e) / denom;   // the ray starts at the 2D origin
          const double w = Cross(a, d2) / denom;  // along the edge
          if (!(t > 0.0 && t < best_t && w >= 0.0 && w <= 1.0)) continue;
          const double z = center_.z() + t * d.z();
          // A tenth of a micrometre of slack: a point on the roof edge itself is on the wall.
          if (z < prism.z_min_m - 1e-7 || z > prism.z_max_m + 1e-7) continue;
          best_t = t;
          label = solid.wall_label;
        }
      };
      walls(prism.footprint.exterior);
      for (const Ring& hole : prism.footprint.holes) walls(hole);
    }
    // The ground plane, over the site.
    if (d.z() < 0.0) {
      const double t = -center_.z() / d.z();
      if (t < best_t && site_.contains(t * d2)) {
        best_t = t;
        label = std::nullopt;
      }
    }
    TruthHit hit;
    if (!std::isfinite(best_t)) {
      hit.label_id = d.z() > 0.0 ? kSkyId : kUnknownId;
      return hit;
    }
    hit.depth_m = best_t;
    hit.label_id = label ? *label : TruthLabelId(TrueLabelAt(scene_, reference_ + best_t * d2));
    return hit;
  }

 private:
  struct Solid {
    Prism prism;
    uint8_t wall_label = 0;
    bool building = false;
  };
  const SynthScene& scene_;
  Vector2d reference_;  // everything relative to the camera centre's easting and northing
  Vector3d center_;
  Eigen::AlignedBox2d site_;
  Matrix3d map_from_cam_;
  std::vector<Solid> solids_;
  Camera intrinsics_;
};

}  // namespace

TruthHit TruthAtPixel(const SynthScene& scene, const SynthCamera& camera,
                      const Eigen::Vector2d& pixel) {
  return TruthCaster(scene, camera).Cast(pixel);
}

TruthMaps RenderTruth(const SynthScene& scene, const SynthCamera& camera) {
  const TruthCaster caster(scene, camera);
  TruthMaps maps;
  maps.width = caster.intrinsics().width;
  maps.height = caster.intrinsics().height;
  const size_t pixels = static_cast<size_t>(maps.width) * maps.height;
  maps.depth_m.assign(pixels, std::numeric_limits<float>::quiet_NaN());
  maps.labels.assign(pixels, kUnknownId);
  // Rows interleaved over the machine's threads; every pixel is written by one thread only.
  const int threads =
      std::max(1, std::min(8, static_cast<int>(std::thread::hardware_concurrency())));
  auto rows = [&](int first) {
    for (int v = first; v < maps.height; v += threads) {
      for (int u = 0; u < maps.width; ++u) {
        const TruthHit hit = caster.Cast(Vector2d(u + 0.5, v + 0.5));
        const size_t i = static_cast<size_t>(v) * maps.width + u;
        if (hit.depth_m) maps.depth_m[i] = static_cast<float>(*hit.depth_m);
        maps.labels[i] = hit.label_id;
      }
    }
  };
  std::vector<std::thread> workers;
  for (int t = 1; t < threads; ++t) workers.emplace_back(rows, t);
  rows(0);
  for (std::thread& worker : workers) worker.join();
  return maps;
}

const MapPolygon& SynthScene::Polygon(int id) const {
  if (id < 1 || id > static_cast<int>(polygons.size()) || polygons[id - 1].id != id) {
    Fail("synthetic scene has no polygon {}", id);
  }
  return polygons[id - 1];
}

SynthScene GenerateSyntheticCampus(const SynthOptions& options) {
  options.Check();
  return CampusBuilder(options).Build();
}

bool SegmentBlocked(const std::vector<MapPolygon>& polygons, const Eigen::Vector3d& from_map,
                    const Eigen::Vector3d& to_map) {
  const Vector2d reference = from_map.head<2>();
  const Vector3d reference3(reference.x(), reference.y(), 0.0);
  return Blocked(PrismsOf(polygons, reference), from_map - reference3, to_map - reference3);
}

std::optional<Eigen::Vector2d> ObservePoint(const std::vector<MapPolygon>& polygons,
                                            const SynthCamera& camera,
                                            const Eigen::Vector3d& xyz_map,
                                            const Eigen::Vector3d& normal_map, Surface surface,
                                            const ViewLimits& limits) {
  const Vector2d reference = camera.center_map.head<2>();
  const Vector3d reference3(reference.x(), reference.y(), 0.0);
  return ObserveInFrame(camera.intrinsics, camera.cam_from_map.RotationMatrix(),
                        camera.center_map - reference3, xyz_map - reference3,
                        normal_map.normalized(), surface, PrismsOf(polygons, reference), limits);
}

Eigen::Quaterniond CamFromMapRotationLookingAt(const Eigen::Vector3d& center,
                                               const Eigen::Vector3d& target, double roll_rad) {
  const Vector3d forward = (target - center).normalized();
  if (!forward.allFinite() || forward.head<2>().norm() < 1e-9) {
    Fail("a camera cannot look straight up or down, or at its own centre");
  }
  return RotationFromForward(forward, Vector2d(std::cos(roll_rad), std::sin(roll_rad)));
}

double OpticalAxisAngleDeg(const SynthCamera& a, const SynthCamera& b) {
  const Vector3d fa = a.cam_from_map.RotationMatrix().row(2).transpose();
  const Vector3d fb = b.cam_from_map.RotationMatrix().row(2).transpose();
  return std::acos(std::clamp(fa.dot(fb), -1.0, 1.0)) * 180.0 / kPi;
}

SceneStats ComputeStats(const SynthScene& scene) {
  SceneStats stats;
  stats.polygons = static_cast<int>(scene.polygons.size());
  for (const MapPolygon& polygon : scene.polygons) {
    if (polygon.IsBuilding()) ++stats.buildings;
    ++stats.polygons_per_label[polygon.label];
    ++stats.polygons_per_class[polygon.class_name];
  }
  stats.cameras = static_cast<int>(scene.cameras.size());
  for (const SynthCamera& camera : scene.cameras) stats.aerial_cameras += camera.aerial ? 1 : 0;
  stats.points = static_cast<int>(scene.points.size());
  for (const SynthPoint& point : scene.points) {
    ++stats.points_per_surface[std::string(SurfaceName(point.surface))];
    stats.observations += static_cast<int>(point.observations.size());
  }
  stats.mean_track_length =
      stats.points > 0 ? static_cast<double>(stats.observations) / stats.points : 0.0;
  return stats;
}

}  // namespace geolift::synth
