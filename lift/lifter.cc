#include "lift/lifter.h"

#include <spdlog/spdlog.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <numeric>
#include <unordered_map>
#include <unordered_set>

#include "core/error.h"
#include "core/labels.h"
#include "core/parallel.h"
#include "lift/overlay.h"
#include "lift/triangulate.h"

namespace geolift::lift {
namespace {

constexpr double kSnapM = 1e-3;  // vertices closer than this are one vertex

// ---------------------------------------------------------------------------------------------------
// Points: a uniform grid over the cloud for box and radius queries.
class PointGrid {
 public:
  PointGrid(const PointCloud& cloud, double cell_m) : cloud_(cloud), cell_(cell_m) {
    if (cloud.xyz.empty()) return;
    min_ = cloud.xyz[0].head<2>();
    Eigen::Vector2d max = min_;
    for (const auto& p : cloud.xyz) {
      min_ = min_.cwiseMin(p.head<2>());
      max = max.cwiseMax(p.head<2>());
    }
    nx_ = static_cast<int>((max.x() - min_.x()) / cell_) + 1;
    ny_ = static_cast<int>((max.y() - min_.y()) / cell_) + 1;
    start_.assign(static_cast<size_t>(nx_) * ny_ + 1, 0);
    std::vector<int> cell_of(cloud.xyz.size());
    for (size_t i = 0; i < cloud.xyz.size(); ++i) {
      cell_of[i] = Cell(cloud.xyz[i].x(), cloud.xyz[i].y());
      ++start_[cell_of[i] + 1];
    }
    std::partial_sum(start_.begin(), start_.end(), start_.begin());
    index_.resize(cloud.xyz.size());
    std::vector<int> fill(start_.begin(), start_.end() - 1);
    for (size_t i = 0; i < cloud.xyz.size(); ++i) index_[fill[cell_of[i]]++] = static_cast<int>(i);
  }

  template <typename F>
  void ForEachInBox(double x0, double y0, double x1, double y1, F&& f) const {
    ForEachCellInBox(x0, y0, x1, y1, [&](double, double, double, double, int first, int last) {
      for (int k = first; k < last; ++k) f(index_[k]);
    });
  }

  // Like ForEachInBox, a cell at a time: f(x0, y0, x1, y1, first, last) with the cell's extent and
  // the range [first, last) of indices() that lie in it.
  template <typename F>
  void ForEachCellInBox(double x0, double y0, double x1, double y1, F&& f) const {
    if (index_.empty()) return;
    const int i0 = std::max(0, static_cast<int>(std::floor((x0 - min_.x()) / cell_)));
    const int j0 = std::max(0, static_cast<int>(std::floor((y0 - min_.y()) / cell_)));
    const int i1 = std::min(nx_ - 1, static_cast<int>(std::floor((x1 - min_.x()) / cell_)));
    const int j1 = std::min(ny_ - 1, static_cast<int>(std::floor((y1 - min_.y()) / cell_)));
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const size_t c = static_cast<size_t>(j) * nx_ + i;
        if (start_[c] == start_[c + 1]) continue;
        // The cell's extent; the edge cells also hold the points that Cell() clamps into them.
        const double cx0 = i == 0 ? -std::numeric_limits<double>::infinity() : min_.x() + i * cell_;
        const double cy0 = j == 0 ? -std::numeric_limits<double>::infinity() : min_.y() + j * cell_;
        const double cx1 =
            i == nx_ - 1 ? std::numeric_limits<double>::infinity() : min_.x() + (i + 1) * cell_;
        const double cy1 =
            j == ny_ - 1 ? std::numeric_limits<double>::infinity() : min_.y() + (j + 1) * cell_;
        f(cx0, cy0, cx1, cy1, start_[c], start_[c + 1]);
      }
    }
  }

  const std::vector<int>& indices() const { return index_; }
  const PointCloud& cloud() const { return cloud_; }

 private:
  int Cell(double x, double y) const {
    const int i = std::clamp(static_cast<int>((x - min_.x()) / cell_), 0, nx_ - 1);
    const int j = std::clamp(static_cast<int>((y - min_.y()) / cell_), 0, ny_ - 1);
    return j * nx_ + i;
  }
  const PointCloud& cloud_;
  double cell_;
  Eigen::Vector2d min_ = Eigen::Vector2d::Zero();
  int nx_ = 0, ny_ = 0;
  std::vector<int> start_, index_;
};

bool PointPasses(const HeightSource& s, int16_t cls) {
  const bool classified = cls >= 0;
  if (s.cloud == HeightSource::Cloud::kClassified && !classified) return false;
  if (s.cloud == HeightSource::Cloud::kUnclassified && classified) return false;
  if (!classified || s.classes.empty()) return true;
  return std::find(s.classes.begin(), s.classes.end(), cls) != s.classes.end();
}

struct Box {
  Eigen::Vector2d min = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d max = Eigen::Vector2d::Constant(-std::numeric_limits<double>::infinity());
  void Add(const Eigen::Vector2d& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
};

Box BoxOf(const PolygonRings& rings) {
  Box b;
  for (const auto& r : rings) {
    for (const auto& p : r) b.Add(p);
  }
  return b;
}

double DistanceToRings(const PolygonRings& rings, const Eigen::Vector2d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const Ring& ring : rings) {
    for (size_t i = 0; i < ring.size(); ++i) {
      const Eigen::Vector2d& a = ring[i];
      const Eigen::Vector2d& b = ring[(i + 1) % ring.size()];
      const Eigen::Vector2d ab = b - a;
      const double t =
          ab.squaredNorm() > 0 ? std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
      best = std::min(best, (a + t * ab - p).norm());
    }
  }
  return best;
}

// Point-in-polygon and distance-to-boundary tests against one polygon, with its edges binned by y
// so that a test looks only at the edges near the point's y (large road polygons have hundreds of
// edges and thousands of points).
class PolygonTester {
 public:
  explicit PolygonTester(const PolygonRings& rings) {
    for (const Ring& r : rings) {
      for (size_t i = 0; i < r.size(); ++i) edges_.push_back({r[i], r[(i + 1) % r.size()]});
    }
    if (edges_.empty()) return;
    y0_ = std::numeric_limits<double>::infinity();
    double y1 = -y0_;
    for (const auto& [a, b] : edges_) {
      y0_ = std::min({y0_, a.y(), b.y()});
      y1 = std::max({y1, a.y(), b.y()});
    }
    bins_.resize(std::clamp<size_t>(edges_.size() / 4, 1, 4096));
    dy_ = std::max((y1 - y0_) / bins_.size(), 1e-9);
    for (size_t e = 0; e < edges_.size(); ++e) {
      const auto& [a, b] = edges_[e];
      for (int k = Bin(std::min(a.y(), b.y())); k <= Bin(std::max(a.y(), b.y())); ++k)
        bins_[k].push_back(static_cast<int>(e));
    }
  }

  bool Inside(const Eigen::Vector2d& p) const {
    if (edges_.empty() || p.y() < y0_ || p.y() > y0_ + dy_ * bins_.size()) return false;
    bool inside = false;
    for (int e : bins_[Bin(p.y())]) {
      const auto& [a, b] = edges_[e];
      if ((a.y() > p.y()) != (b.y() > p.y()) &&
          p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x()) {
        inside = !inside;
      }
    }
    return inside;
  }

  // Whether an edge comes within `margin` of the box [x0, x1] x [y0, y1] (by the edges' bounding
  // boxes: false means every edge is farther than `margin`, so the box lies wholly inside or
  // wholly outside, and farther than `margin` from the boundary).
  bool NearBox(double x0, double y0, double x1, double y1, double margin) const {
    if (edges_.empty()) return false;
    x0 -= margin;
    y0 -= margin;
    x1 += margin;
    y1 += margin;
    if (y1 < y0_ || y0 > y0_ + dy_ * bins_.size()) return false;
    const int k0 = Bin(std::max(y0, y0_)), k1 = Bin(std::min(y1, y0_ + dy_ * bins_.size()));
    for (int k = k0; k <= k1; ++k) {
      for (int e : bins_[k]) {
        const auto& [a, b] = edges_[e];
        if (std::max(a.x(), b.x()) >= x0 && std::min(a.x(), b.x()) <= x1 &&
            std::max(a.y(), b.y()) >= y0 && std::min(a.y(), b.y()) <= y1) {
          return true;
        }
      }
    }
    return false;
  }

  // The distance to the nearest edge, if it is within `limit`.
  double DistanceWithin(const Eigen::Vector2d& p, double limit) const {
    double best = std::numeric_limits<double>::infinity();
    if (edges_.empty()) return best;
    const int k0 = Bin(p.y() - limit), k1 = Bin(p.y() + limit);
    for (int k = k0; k <= k1; ++k) {
      for (int e : bins_[k]) {
        const auto& [a, b] = edges_[e];
        const Eigen::Vector2d ab = b - a;
        const double t =
            ab.squaredNorm() > 0 ? std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
        best = std::min(best, (a + t * ab - p).norm());
      }
    }
    return best;
  }

 private:
  int Bin(double y) const {
    return std::clamp(static_cast<int>((y - y0_) / dy_), 0, static_cast<int>(bins_.size()) - 1);
  }
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> edges_;
  std::vector<std::vector<int>> bins_;
  double y0_ = 0, dy_ = 1;
};

// The point heights inside the polygon (grown by `buffer_m`) that the source accepts.
std::vector<double> HeightsIn(const PointGrid& grid, const PolygonRings& rings,
                              const HeightSource& s, std::vector<int>* indices = nullptr) {
  std::vector<double> z;
  const Box box = BoxOf(rings);
  const PointCloud& cloud = grid.cloud();
  const PolygonTester tester(rings);
  const std::vector<int>& index = grid.indices();
  // Cell by cell: a cell that no edge comes near (within the buffer) is wholly in or wholly out,
  // as its centre is; only the other cells test their points one by one. Same points, same order.
  grid.ForEachCellInBox(
      box.min.x() - s.buffer_m, box.min.y() - s.buffer_m, box.max.x() + s.buffer_m,
      box.max.y() + s.buffer_m,
      [&](double x0, double y0, double x1, double y1, int first, int last) {
        int whole = -1;  // -1: test each point; 0: none is taken; 1: all are
        if (std::isfinite(x0) && std::isfinite(y0) && std::isfinite(x1) && std::isfinite(y1) &&
            !tester.NearBox(x0, y0, x1, y1, std::max(s.buffer_m, 0.0) + 1e-9)) {
          whole = tester.Inside({0.5 * (x0 + x1), 0.5 * (y0 + y1)}) ? 1 : 0;
        }
        if (whole == 0) return;
        for (int k = first; k < last; ++k) {
          const int i = index[k];
          if (!PointPasses(s, cloud.classification[i])) continue;
          if (whole == 1) {
            z.push_back(cloud.xyz[i].z());
            if (indices) indices->push_back(i);
            continue;
          }
          const Eigen::Vector2d p = cloud.xyz[i].head<2>();
          if (tester.Inside(p) ||
              (s.buffer_m > 0 && tester.DistanceWithin(p, s.buffer_m) <= s.buffer_m)) {
            z.push_back(cloud.xyz[i].z());
            if (indices) indices->push_back(i);
          }
        }
      });
  return z;
}

double Percentile(std::vector<double> values, double percentile) {
  const double rank = percentile / 100.0 * (values.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(rank));
  std::nth_element(values.begin(), values.begin() + lo, values.end());
  const double a = values[lo];
  if (lo + 1 >= values.size()) return a;
  const double b = *std::min_element(values.begin() + lo + 1, values.end());
  return a + (rank - lo) * (b - a);
}

std::optional<double> NumericAttribute(const LiftFeature& f, const std::string& name) {
  auto it = f.attributes.find(name);
  if (it == f.attributes.end() || it->is_null()) return std::nullopt;
  if (it->is_number()) return it->get<double>();
  if (it->is_string()) {
    const std::string text = it->get<std::string>();
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (end != text.c_str() && *end == '\0' && std::isfinite(v)) return v;
  }
  return std::nullopt;
}

struct Height {
  double value_m = 0;
  std::string source;
  std::optional<int64_t> points;
  bool relative = false;  // to the base (building attribute heights)
};

// The first source that gives a height.
std::optional<Height> Evaluate(const std::vector<HeightSource>& sources, const LiftFeature& f,
                               const PolygonRings& rings, const PointGrid& grid) {
  for (const HeightSource& s : sources) {
    switch (s.kind) {
      case HeightSource::Kind::kHeightField:
        if (f.height_m) return Height{*f.height_m, "height field", std::nullopt, true};
        break;
      case HeightSource::Kind::kAttribute:
        if (auto v = NumericAttribute(f, s.attribute)) {
          return Height{*v * s.unit_m, "attribute " + s.attribute, std::nullopt, true};
        }
        break;
      case HeightSource::Kind::kLevels:
        if (auto v = NumericAttribute(f, s.attribute); v && *v > 0) {
          return Height{*v * s.level_height_m,
                        fmt::format("{} x {} m", s.attribute, s.level_height_m), std::nullopt,
                        true};
        }
        break;
      case HeightSource::Kind::kPoints: {
        std::vector<double> z = HeightsIn(grid, rings, s, nullptr);
        if (static_cast<int>(z.size()) >= s.min_points) {
          const int64_t n = static_cast<int64_t>(z.size());
          return Height{Percentile(std::move(z), s.percentile),
                        fmt::format("points p{:g}", s.percentile), n, false};
        }
        break;
      }
      case HeightSource::Kind::kDefault:
        return Height{s.value_m, "default", std::nullopt, true};
      case HeightSource::Kind::kTerrain:
        break;  // resolved when stitching, from the ground around the footprint
    }
  }
  return std::nullopt;
}

// A robust plane z = a x + b y + c through points: RANSAC on triples, then least squares on the
// inliers. nullopt with too few points.
std::optional<Eigen::Vector3d> RobustPlane(const PointCloud& cloud, const std::vector<int>& idx,
                                           double band_m) {
  if (idx.size() < 10) return std::nullopt;
  uint64_t state = 0x9e3779b97f4a7c15ull;
  auto next = [&] {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
  };
  size_t best_count = 0;
  Eigen::Vector3d best(0, 0, 0);
  for (int it = 0; it < 200; ++it) {
    const Eigen::Vector3d& a = cloud.xyz[idx[next() % idx.size()]];
    const Eigen::Vector3d& b = cloud.xyz[idx[next() % idx.size()]];
    const Eigen::Vector3d& c = cloud.xyz[idx[next() % idx.size()]];
    Eigen::Matrix3d m;
    m << a.x(), a.y(), 1, b.x(), b.y(), 1, c.x(), c.y(), 1;
    if (std::abs(m.determinant()) < 1e-6) continue;
    const Eigen::Vector3d plane =
        m.colPivHouseholderQr().solve(Eigen::Vector3d(a.z(), b.z(), c.z()));
    size_t count = 0;
    for (int i : idx)
      count += std::abs(plane.x() * cloud.xyz[i].x() + plane.y() * cloud.xyz[i].y() + plane.z() -
                        cloud.xyz[i].z()) < band_m;
    if (count > best_count) {
      best_count = count;
      best = plane;
    }
  }
  if (best_count < 10) return std::nullopt;
  Eigen::MatrixXd a(best_count, 3);
  Eigen::VectorXd z(best_count);
  size_t row = 0;
  for (int i : idx) {
    const Eigen::Vector3d& p = cloud.xyz[i];
    if (std::abs(best.x() * p.x() + best.y() * p.y() + best.z() - p.z()) < band_m &&
        row < best_count) {
      a.row(row) << p.x(), p.y(), 1;
      z[row++] = p.z();
    }
  }
  return a.topRows(row).colPivHouseholderQr().solve(z.head(row));
}

// ---------------------------------------------------------------------------------------------------
// The planar partition of the ground-level faces: shared, noded vertices (snapped, T-junctions
// split) so that neighbours meet edge to edge.

struct Face {
  int feature = 0;
  const Rule* rule = nullptr;
  bool building = false;
  bool stitched = true;
  PolygonRings original;                // as input, oriented (exterior CCW, holes CW)
  std::vector<std::vector<int>> rings;  // partition vertex ids (stitched faces)
  // Heights before stitching: per vertex (ground) or the base (buildings).
  std::unordered_map<int, double> height;
  double flat_m = 0;                     // a representative height (ground) / the base (buildings)
  std::optional<Eigen::Vector3d> plane;  // tilted: z = a x + b y + c
  // After stitching.
  std::unordered_map<int, double> final_height;
  std::vector<Eigen::Vector3d> tin_points;  // interior points of tin surfaces
  bool terrain_base = false;                // buildings: the floor follows the ground around it
};

double SignedArea(const Ring& r) {
  double a = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    const auto& p = r[i];
    const auto& q = r[(i + 1) % r.size()];
    a += p.x() * q.y() - q.x() * p.y();
  }
  return a / 2;
}

PolygonRings Oriented(PolygonRings rings) {
  for (size_t k = 0; k < rings.size(); ++k) {
    Ring& r = rings[k];
    while (r.size() > 1 && (r.front() - r.back()).norm() < kSnapM) r.pop_back();
    const bool ccw = SignedArea(r) > 0;
    if ((k == 0) != ccw) std::reverse(r.begin(), r.end());
  }
  return rings;
}

class Partition {
 public:
  void Reserve(size_t vertex_count) {
    vertices.reserve(vertex_count);
    snap_.reserve(vertex_count);
  }
  int VertexAt(const Eigen::Vector2d& p) {
    const int64_t cx = static_cast<int64_t>(std::floor(p.x() / kSnapM));
    const int64_t cy = static_cast<int64_t>(std::floor(p.y() / kSnapM));
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        auto it = snap_.find(Key(cx + dx, cy + dy));
        if (it != snap_.end() && (vertices[it->second] - p).norm() <= kSnapM) return it->second;
      }
    }
    vertices.push_back(p);
    snap_[Key(cx, cy)] = static_cast<int>(vertices.size()) - 1;
    return static_cast<int>(vertices.size()) - 1;
  }

  // Splits every edge at the vertices lying on it (T-junctions), after all faces were added.
  void Node(std::vector<Face>& faces) {
    const double cell = 8.0;
    std::unordered_map<int64_t, std::vector<int>> grid;
    grid.reserve(vertices.size());
    for (size_t v = 0; v < vertices.size(); ++v) {
      grid[Key(static_cast<int64_t>(std::floor(vertices[v].x() / cell)),
               static_cast<int64_t>(std::floor(vertices[v].y() / cell)))]
          .push_back(static_cast<int>(v));
    }
    for (Face& face : faces) {
      if (!face.stitched) continue;
      for (auto& ring : face.rings) {
        std::vector<int> noded;
        for (size_t i = 0; i < ring.size(); ++i) {
          const int a = ring[i], b = ring[(i + 1) % ring.size()];
          noded.push_back(a);
          const Eigen::Vector2d pa = vertices[a], pb = vertices[b], ab = pb - pa;
          const double len2 = ab.squaredNorm();
          if (len2 <= 0) continue;
          std::vector<std::pair<double, int>> on_edge;
          const int64_t x0 =
              static_cast<int64_t>(std::floor((std::min(pa.x(), pb.x()) - kSnapM) / cell));
          const int64_t x1 =
              static_cast<int64_t>(std::floor((std::max(pa.x(), pb.x()) + kSnapM) / cell));
          const int64_t y0 =
              static_cast<int64_t>(std::floor((std::min(pa.y(), pb.y()) - kSnapM) / cell));
          const int64_t y1 =
              static_cast<int64_t>(std::floor((std::max(pa.y(), pb.y()) + kSnapM) / cell));
          for (int64_t gx = x0; gx <= x1; ++gx) {
            for (int64_t gy = y0; gy <= y1; ++gy) {
              auto it = grid.find(Key(gx, gy));
              if (it == grid.end()) continue;
              for (int v : it->second) {
                if (v == a || v == b) continue;
                const double t = (vertices[v] - pa).dot(ab) / len2;
                if (t <= 0 || t >= 1) continue;
                if ((pa + t * ab - vertices[v]).norm() <= kSnapM) on_edge.emplace_back(t, v);
              }
            }
          }
          std::sort(on_edge.begin(), on_edge.end());
          for (const auto& [t, v] : on_edge) {
            if (noded.back() != v) noded.push_back(v);
          }
        }
        // Drop repeats (a vertex snapped onto its neighbour).
        std::vector<int> clean;
        for (int v : noded) {
          if (clean.empty() || clean.back() != v) clean.push_back(v);
        }
        while (clean.size() > 1 && clean.front() == clean.back()) clean.pop_back();
        ring = std::move(clean);
      }
      face.rings.erase(std::remove_if(face.rings.begin(), face.rings.end(),
                                      [](const auto& r) { return r.size() < 3; }),
                       face.rings.end());
    }
  }

  std::vector<Eigen::Vector2d> vertices;

 private:
  static int64_t Key(int64_t x, int64_t y) { return (x << 32) ^ (y & 0xffffffff); }
  std::unordered_map<int64_t, int> snap_;
};

// ---------------------------------------------------------------------------------------------------
// Mesh building.

class MeshBuilder {
 public:
  explicit MeshBuilder(FeatureMesh& mesh) : mesh_(mesh) {}
  int Vertex(const Eigen::Vector3d& p) {
    mesh_.vertices.push_back(p);
    return static_cast<int>(mesh_.vertices.size()) - 1;
  }
  void Triangle(int a, int b, int c, SurfaceKind kind) {
    const Eigen::Vector3d& pa = mesh_.vertices[a];
    const Eigen::Vector3d& pb = mesh_.vertices[b];
    const Eigen::Vector3d& pc = mesh_.vertices[c];
    if ((pb - pa).cross(pc - pa).norm() < 1e-12) return;  // degenerate
    mesh_.triangles.push_back({a, b, c});
    mesh_.kinds.push_back(kind);
  }
  double Z(int id) const { return mesh_.vertices[id].z(); }
  size_t Triangles() const { return mesh_.triangles.size(); }
  void SetKind(size_t triangle, SurfaceKind kind) { mesh_.kinds[triangle] = kind; }

 private:
  FeatureMesh& mesh_;
};

// A vertical wall between two height profiles along the edge u -> v of the plan: profile 1 (the
// face on the left of u -> v) at h1u, h1v, profile 2 (on the right) at h2u, h2v; it faces the lower
// side. `mid_u`/`mid_v` are the other sheet heights at u and v: the wall's vertical edges are split
// there so that walls meeting at a vertex share their edges (no vertical T-junctions). Handles
// profiles that cross.
void AddWall(MeshBuilder& b, const Eigen::Vector2d& u, const Eigen::Vector2d& v, double h1u,
             double h2u, double h1v, double h2v, const std::vector<double>& mid_u,
             const std::vector<double>& mid_v) {
  // A strip between the vertical columns at s and e, facing the right of s -> e.
  auto strip = [&](const Eigen::Vector2d& s, double s_lo, double s_hi,
                   const std::vector<double>& s_mid, const Eigen::Vector2d& e, double e_lo,
                   double e_hi, const std::vector<double>& e_mid) {
    auto column = [&](const Eigen::Vector2d& p, double lo, double hi,
                      const std::vector<double>& mid) {
      std::vector<int> ids = {b.Vertex({p.x(), p.y(), lo})};
      for (double h : mid) {
        if (h > lo + 1e-9 && h < hi - 1e-9) ids.push_back(b.Vertex({p.x(), p.y(), h}));
      }
      if (hi > lo + 1e-12) ids.push_back(b.Vertex({p.x(), p.y(), hi}));
      return ids;
    };
    const std::vector<int> left = column(s, s_lo, s_hi, s_mid),
                           right = column(e, e_lo, e_hi, e_mid);
    size_t i = 0, j = 0;
    while (i + 1 < left.size() || j + 1 < right.size()) {
      const bool advance_right =
          i + 1 >= left.size() ||
          (j + 1 < right.size() && b.Z(right[j + 1]) - e_lo <= b.Z(left[i + 1]) - s_lo);
      if (advance_right) {
        b.Triangle(left[i], right[j], right[j + 1], SurfaceKind::kWall);
        ++j;
      } else {
        b.Triangle(left[i], right[j], left[i + 1], SurfaceKind::kWall);
        ++i;
      }
    }
  };
  // Facing the right of p -> q when the first profile is the higher one, else the left.
  auto wall = [&](const Eigen::Vector2d& p, double p1, double p2, const std::vector<double>& pm,
                  const Eigen::Vector2d& q, double q1, double q2, const std::vector<double>& qm,
                  bool first_higher) {
    if (first_higher) {
      strip(p, p2, p1, pm, q, q2, q1, qm);
    } else {
      strip(q, q1, q2, qm, p, p1, p2, pm);
    }
  };
  const double du = h1u - h2u, dv = h1v - h2v;
  if (du >= -1e-12 && dv >= -1e-12) {
    wall(u, h1u, h2u, mid_u, v, h1v, h2v, mid_v, true);
  } else if (du <= 1e-12 && dv <= 1e-12) {
    wall(u, h1u, h2u, mid_u, v, h1v, h2v, mid_v, false);
  } else {
    const double t = du / (du - dv);
    const Eigen::Vector2d x = u + t * (v - u);
    const double hx = h1u + t * (h1v - h1u);
    wall(u, h1u, h2u, mid_u, x, hx, hx, {}, du > 0);
    wall(x, hx, hx, {}, v, h1v, h2v, mid_v, dv > 0);
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------------
bool IsClosedOutwardShell(const std::vector<Eigen::Vector3d>& vertices,
                          const std::vector<std::array<int, 3>>& triangles) {
  if (triangles.empty()) return false;
  // Merge vertices by position (to the micrometre) so that the check does not depend on the
  // mesh's indexing: sorted keys, then one id per distinct key.
  using Key = std::array<int64_t, 3>;
  std::vector<std::pair<Key, int>> keyed(vertices.size());
  for (size_t i = 0; i < vertices.size(); ++i) {
    keyed[i] = {{std::llround(vertices[i].x() * 1e6), std::llround(vertices[i].y() * 1e6),
                 std::llround(vertices[i].z() * 1e6)},
                static_cast<int>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<int> canonical(vertices.size());
  int next = -1;
  for (size_t k = 0; k < keyed.size(); ++k) {
    if (k == 0 || keyed[k].first != keyed[k - 1].first) ++next;
    canonical[keyed[k].second] = next;
  }
  // Closed and consistently oriented: every directed edge once, and its reverse once. That is:
  // no directed edge twice, and the edges reversed are the same set. Edges as one 64-bit key each
  // (sorting those is several times faster than sorting pairs and searching each reverse).
  const size_t n = triangles.size() * 3;
  std::vector<uint64_t> directed, reversed;
  directed.reserve(n);
  reversed.reserve(n);
  auto key = [](int p, int q) {
    return (uint64_t{static_cast<uint32_t>(p)} << 32) | static_cast<uint32_t>(q);
  };
  double volume6 = 0;
  for (const auto& t : triangles) {
    const int v[3] = {canonical[t[0]], canonical[t[1]], canonical[t[2]]};
    if (v[0] == v[1] || v[1] == v[2] || v[2] == v[0]) return false;  // a degenerate triangle
    for (int c = 0; c < 3; ++c) {
      directed.push_back(key(v[c], v[(c + 1) % 3]));
      reversed.push_back(key(v[(c + 1) % 3], v[c]));
    }
    volume6 += vertices[t[0]].dot(vertices[t[1]].cross(vertices[t[2]]));
  }
  std::sort(directed.begin(), directed.end());
  if (std::adjacent_find(directed.begin(), directed.end()) != directed.end()) return false;
  std::sort(reversed.begin(), reversed.end());
  return directed == reversed && volume6 > 0;
}

namespace {

std::map<std::string, std::string> AttributeText(const LiftFeature& f) {
  std::map<std::string, std::string> out;
  for (auto it = f.attributes.begin(); it != f.attributes.end(); ++it) {
    if (it->is_null()) continue;
    out[it.key()] = it->is_string() ? it->get<std::string>() : it->dump();
  }
  return out;
}

const HeightSource* FirstPointsSource(const std::vector<HeightSource>& sources) {
  for (const auto& s : sources) {
    if (s.kind == HeightSource::Kind::kPoints) return &s;
  }
  return nullptr;
}

// Where the surface of a ground face is at (x, y) before stitching.
double SurfaceAt(const Face& face, const Eigen::Vector2d& p) {
  if (face.plane) return face.plane->x() * p.x() + face.plane->y() * p.y() + face.plane->z();
  return face.flat_m;
}

// A face's rings as local points for triangulation: the ring vertices (partition ids in
// `ring_vertex`), then `extra` points (interior ones) after them.
struct FacePoints {
  std::vector<Eigen::Vector2d> pts;
  std::vector<std::vector<int>> rings;  // local indices
  std::vector<int> ring_vertex;         // partition id per ring point
  std::vector<int> interior;            // local indices of the extra points
};
FacePoints FlattenFace(const Face& face, const Partition& partition,
                       const std::vector<Eigen::Vector3d>& extra = {}) {
  FacePoints fp;
  for (const auto& ring : face.rings) {
    fp.rings.emplace_back();
    for (int v : ring) {
      fp.rings.back().push_back(static_cast<int>(fp.pts.size()));
      fp.pts.push_back(partition.vertices[v]);
      fp.ring_vertex.push_back(v);
    }
  }
  for (const auto& t : extra) {
    fp.interior.push_back(static_cast<int>(fp.pts.size()));
    fp.pts.push_back(t.head<2>());
  }
  return fp;
}

// Interior points for a terrain-following surface: the median point of each 2 m cell inside the
// polygon, inserted round by round where the surface so far departs from it by more than the
// tolerance (the worst per triangle each round).
std::vector<Eigen::Vector3d> TinPoints(const Face& face, const Partition& partition,
                                       const PointGrid& grid, const HeightSource& source,
                                       const Rule& rule) {
  std::vector<int> idx;
  HeightSource inside = source;
  inside.buffer_m = 0;
  HeightsIn(grid, face.original, inside, &idx);
  if (idx.empty()) return {};
  const PointCloud& cloud = grid.cloud();
  std::map<std::pair<int64_t, int64_t>, std::vector<int>> cells;
  for (int i : idx) {
    cells[{static_cast<int64_t>(std::floor(cloud.xyz[i].x() / 2.0)),
           static_cast<int64_t>(std::floor(cloud.xyz[i].y() / 2.0))}]
        .push_back(i);
  }
  std::vector<Eigen::Vector3d> candidates;
  for (auto& [cell, members] : cells) {
    std::sort(members.begin(), members.end(),
              [&](int a, int b) { return cloud.xyz[a].z() < cloud.xyz[b].z(); });
    const Eigen::Vector3d& median = cloud.xyz[members[members.size() / 2]];
    if (DistanceToRings(face.original, median.head<2>()) > 0.1) candidates.push_back(median);
  }
  // The boundary with its (pre-stitch) heights.
  const FacePoints boundary = FlattenFace(face, partition);
  std::vector<double> z;
  for (int v : boundary.ring_vertex) z.push_back(face.height.at(v));
  const std::vector<int> chosen = RefineTin(boundary.pts, z, boundary.rings, candidates,
                                            rule.tin_tolerance_m, rule.max_tin_points);
  std::vector<Eigen::Vector3d> out;
  for (int c : chosen) out.push_back(candidates[c]);
  return out;
}

}  // namespace

LiftedModel Lift(const LiftInput& input, const Rules& rules, LiftReport& report) {
  std::vector<int64_t> sheet_features;
  LiftedModel model = LiftMeshes(input, rules, report, sheet_features);
  AddChecks(CheckModel(model, sheet_features), report);
  return model;
}

void AddChecks(const LiftReport& checks, LiftReport& report) {
  report.triangles += checks.triangles;
  report.buildings += checks.buildings;
  report.closed_solids += checks.closed_solids;
  report.open_solids += checks.open_solids;
  report.crack_edges += checks.crack_edges;
  report.problems.insert(report.problems.end(), checks.problems.begin(), checks.problems.end());
}

LiftedModel LiftMeshes(const LiftInput& input, const Rules& rules, LiftReport& report,
                       std::vector<int64_t>& sheet_features, const MeshSink& sink) {
  auto section_start = std::chrono::steady_clock::now();
  auto section = [&section_start](const char* what) {
    const auto now = std::chrono::steady_clock::now();
    spdlog::debug("lift: {} in {:.3f} s", what,
                  std::chrono::duration<double>(now - section_start).count());
    section_start = now;
  };
  const PointGrid grid(input.points, 2.0);
  const auto& features = input.features;
  report = LiftReport();
  report.features = static_cast<int64_t>(features.size());

  // 1. Which rule lifts which feature (an override may name another rule).
  std::vector<const Rule*> rule_of(features.size(), nullptr);
  for (size_t i = 0; i < features.size(); ++i) {
    const LiftFeature& f = features[i];
    auto ov = input.overrides.find(f.id);
    if (ov != input.overrides.end() && ov->second.rule) {
      for (const Rule& r : rules.rules) {
        if (r.name == *ov->second.rule) rule_of[i] = &r;
      }
      if (!rule_of[i])
        report.problems.push_back(
            fmt::format("feature {}: its override names rule '{}', which the rules lack", f.id,
                        *ov->second.rule));
    }
    if (!rule_of[i]) rule_of[i] = rules.Find(f.label, f.layer, AttributeText(f));
    if (!rule_of[i]) {
      ++report.not_matched;
      continue;
    }
    if (rule_of[i]->kind == LiftKind::kSkip) {
      ++report.skipped;
      ++report.features_per_rule[rule_of[i]->name];
      rule_of[i] = nullptr;
      continue;
    }
    ++report.features_per_rule[rule_of[i]->name];
  }

  section("rules");
  // 2. Overlaps resolved (each place lifted once), faces and the noded partition of the stitched
  // ones.
  OverlayResult overlay = ResolveOverlaps(features, rule_of, rules);
  report.overlaps = std::move(overlay.report);
  auto parts_of = [&](size_t i) -> const std::vector<PolygonRings>& {
    return overlay.parts[i] ? *overlay.parts[i] : features[i].parts;
  };
  section("overlaps");
  Partition partition;
  {
    size_t points = 0;  // at most this many vertices: room for them up front (no rehashing)
    for (size_t i = 0; i < features.size(); ++i) {
      if (!rule_of[i]) continue;
      for (const PolygonRings& part : parts_of(i)) {
        for (const Ring& ring : part) points += ring.size();
      }
    }
    partition.Reserve(points);
  }
  std::vector<Face> faces;
  for (size_t i = 0; i < features.size(); ++i) {
    if (!rule_of[i]) continue;
    for (const PolygonRings& part : parts_of(i)) {
      Face face;
      face.feature = static_cast<int>(i);
      face.rule = rule_of[i];
      face.building = rule_of[i]->kind == LiftKind::kBuilding;
      face.stitched = rule_of[i]->stitch;
      face.original = Oriented(part);
      if (face.original.empty() || face.original[0].size() < 3) continue;
      for (const Ring& ring : face.original) {
        face.rings.emplace_back();
        for (const auto& p : ring) {
          const int v = partition.VertexAt(p);
          if (face.rings.back().empty() || face.rings.back().back() != v)
            face.rings.back().push_back(v);
        }
        while (face.rings.back().size() > 1 &&
               face.rings.back().front() == face.rings.back().back())
          face.rings.back().pop_back();
      }
      faces.push_back(std::move(face));
    }
  }
  partition.Node(faces);

  section("faces and partition");
  // 3. Heights per feature (roof, base, surface) and per face vertex.
  struct FeatureHeights {
    bool terrain_base = false;  // the floor follows the ground around the footprint
    double base_m = 0, roof_m = 0;
    std::optional<double> relative_height_m;  // a roof given above the base (attributes, overrides)
    std::string source;
    std::optional<int64_t> points;
  };
  std::vector<FeatureHeights> fh(features.size());
  std::vector<PolygonRings> all_rings(features.size());
  for (const Face& face : faces) {
    for (const Ring& r : face.original) all_rings[face.feature].push_back(r);
  }
  // The sources' heights (the points inside each footprint: most of this step) are independent
  // per feature: evaluated on every core first, then applied in feature order.
  auto override_of = [&](const LiftFeature& f) -> const LiftOverride* {
    auto it = input.overrides.find(f.id);
    return it == input.overrides.end() ? nullptr : &it->second;
  };
  struct Evaluated {
    std::optional<Height> base, roof, height;
  };
  std::vector<Evaluated> evaluated(features.size());
  ParallelFor(
      features.size(),
      [&](size_t i) {
        const Rule* rule = rule_of[i];
        if (!rule) return;
        const LiftFeature& f = features[i];
        const LiftOverride* ov = override_of(f);
        Evaluated& e = evaluated[i];
        if (rule->kind == LiftKind::kBuilding) {
          if (!(ov && ov->base_m)) e.base = Evaluate(rule->base, f, all_rings[i], grid);
          if (!(ov && ov->height_m)) e.roof = Evaluate(rule->roof, f, all_rings[i], grid);
        } else if (!(ov && ov->height_m)) {
          e.height = Evaluate(rule->height, f, all_rings[i], grid);
        }
      },
      0, 4);
  for (size_t i = 0; i < features.size(); ++i) {
    const Rule* rule = rule_of[i];
    if (!rule) continue;
    const LiftFeature& f = features[i];
    const LiftOverride* ov = override_of(f);
    FeatureHeights& h = fh[i];
    if (rule->kind == LiftKind::kBuilding) {
      h.terrain_base = !(ov && ov->base_m) && !rule->base.empty() &&
                       rule->base.front().kind == HeightSource::Kind::kTerrain;
      if (ov && ov->base_m) {
        h.base_m = *ov->base_m;
      } else if (const auto& b = evaluated[i].base; b && !b->relative) {
        h.base_m = b->value_m;
      } else if (b) {
        h.base_m = rules.terrain_default_m + b->value_m;
      } else {
        h.base_m = rules.terrain_default_m;
      }
      if (ov && ov->height_m) {
        h.roof_m = h.base_m + *ov->height_m;
        h.relative_height_m = *ov->height_m;
        h.source = "override";
      } else if (const auto& r = evaluated[i].roof) {
        h.roof_m = r->relative ? h.base_m + r->value_m : r->value_m;
        if (r->relative) h.relative_height_m = r->value_m;
        h.source = r->source;
        h.points = r->points;
      } else {
        h.roof_m = h.base_m + 10.0;
        h.source = "fallback 10 m";
      }
      if (h.roof_m < h.base_m + rule->min_building_height_m) {
        report.problems.push_back(fmt::format(
            "feature {} ({}): roof {:.2f} m is less than {} m above its base {:.2f} m; raised",
            f.id, f.source_id, h.roof_m, rule->min_building_height_m, h.base_m));
        h.roof_m = h.base_m + rule->min_building_height_m;
      }
    } else {
      if (ov && ov->height_m) {
        h.base_m = *ov->height_m;
        h.source = "override";
      } else if (const auto& g = evaluated[i].height) {
        h.base_m = g->relative && g->source != "default" ? rules.terrain_default_m + g->value_m
                                                         : g->value_m;
        h.source = g->source;
        h.points = g->points;
      } else {
        h.base_m = rules.terrain_default_m;
        h.source = "terrain default";
      }
    }
    ++report.height_sources[h.source];
  }
  // Each face's vertex heights (planes, points near each vertex, TIN points) read the points and
  // write only the face: on every core too.
  ParallelFor(
      faces.size(),
      [&](size_t fi) {
        Face& face = faces[fi];
        const FeatureHeights& h = fh[face.feature];
        face.flat_m = h.base_m;
        face.terrain_base = h.terrain_base;
        const Rule& rule = *face.rule;
        const LiftOverride* ov = override_of(features[face.feature]);
        const bool overridden = ov && ov->height_m;
        const HeightSource* ps = FirstPointsSource(face.building ? rule.base : rule.height);
        const bool follows_points = !face.building && !overridden && ps && h.points;
        if (follows_points &&
            (rule.surface == SurfaceMode::kTilted || rule.kind == LiftKind::kStairs)) {
          std::vector<int> idx;
          HeightsIn(grid, face.original, *ps, &idx);
          face.plane = RobustPlane(grid.cloud(), idx, 0.15);
        }
        for (const auto& ring : face.rings) {
          for (int v : ring) {
            double z = face.building ? h.base_m : SurfaceAt(face, partition.vertices[v]);
            if (follows_points &&
                (rule.surface == SurfaceMode::kVertices || rule.surface == SurfaceMode::kTin)) {
              const Eigen::Vector2d p = partition.vertices[v];
              const double r = rule.vertex_radius_m;
              std::vector<double> near;
              grid.ForEachInBox(p.x() - r, p.y() - r, p.x() + r, p.y() + r, [&](int k) {
                if (PointPasses(*ps, grid.cloud().classification[k]) &&
                    (grid.cloud().xyz[k].head<2>() - p).norm() <= r) {
                  near.push_back(grid.cloud().xyz[k].z());
                }
              });
              if (static_cast<int>(near.size()) >= std::max(3, ps->min_points))
                z = Percentile(std::move(near), ps->percentile);
            }
            face.height[v] = z;
          }
        }
        if (follows_points && rule.surface == SurfaceMode::kTin)
          face.tin_points = TinPoints(face, partition, grid, *ps, rule);
      },
      0, 4);

  section("heights");
  // 4. Stitching: at every shared vertex, the heights of the stitched faces that differ by less
  // than the threshold become one; buildings' bases take the ground's height there.
  // The stitched faces at each partition vertex, by vertex id (a hash map of 2.3 million vectors
  // was most of this step for the campus x100); the vertices made later get theirs as they come.
  std::vector<std::vector<int>> faces_at(partition.vertices.size());
  auto faces_at_vertex = [&faces_at](int v) -> std::vector<int>& {
    if (static_cast<size_t>(v) >= faces_at.size()) faces_at.resize(static_cast<size_t>(v) + 1);
    return faces_at[static_cast<size_t>(v)];
  };
  for (size_t k = 0; k < faces.size(); ++k) {
    if (!faces[k].stitched) continue;
    for (const auto& ring : faces[k].rings) {
      for (int v : ring) faces_at_vertex(v).push_back(static_cast<int>(k));
    }
  }
  for (Face& face : faces) face.final_height = face.height;
  for (int v = 0; v < static_cast<int>(faces_at.size()); ++v) {
    std::vector<int>& incident = faces_at[static_cast<size_t>(v)];
    std::sort(incident.begin(), incident.end());
    incident.erase(std::unique(incident.begin(), incident.end()), incident.end());
    if (incident.size() < 2) continue;
    std::vector<std::pair<double, int>> ground;
    for (int k : incident) {
      if (!faces[k].building) ground.emplace_back(faces[k].height.at(v), k);
    }
    std::sort(ground.begin(), ground.end());
    std::vector<std::pair<double, std::vector<int>>> clusters;  // (mean, members)
    for (size_t i = 0; i < ground.size(); ++i) {
      if (i == 0 || ground[i].first - ground[i - 1].first > rules.stitch_threshold_m)
        clusters.push_back({0.0, {}});
      clusters.back().second.push_back(ground[i].second);
      clusters.back().first += ground[i].first;
    }
    // Stairs connect their neighbours: where a stairs face meets another surface, it takes that
    // surface's height rather than pulling it towards its own.
    for (auto& [mean, members] : clusters) {
      double sum = 0;
      int count = 0;
      for (int k : members) {
        if (faces[k].rule->kind == LiftKind::kStairs) continue;
        sum += faces[k].height.at(v);
        ++count;
      }
      mean = count > 0 ? sum / count : mean / static_cast<double>(members.size());
      for (int k : members) faces[k].final_height[v] = mean;
    }
    // Buildings whose base follows the terrain stand on the lowest ground surface meeting them
    // here; the others on their own base, snapped to a ground surface within the threshold.
    std::vector<int> buildings;
    for (int k : incident) {
      if (faces[k].building) buildings.push_back(k);
    }
    for (int k : buildings) {
      if (clusters.empty()) continue;
      if (faces[k].terrain_base) {
        faces[k].final_height[v] = clusters.front().first;
        continue;
      }
      const double base = faces[k].height.at(v);
      double best = std::numeric_limits<double>::infinity();
      for (const auto& [mean, members] : clusters) {
        if (std::abs(mean - base) < best && std::abs(mean - base) < rules.stitch_threshold_m) {
          best = std::abs(mean - base);
          faces[k].final_height[v] = mean;
        }
      }
    }
  }
  // A terrain-based floor's vertices that meet no ground take the median of those that do.
  for (Face& face : faces) {
    if (!face.building || !face.terrain_base) continue;
    std::vector<double> known;
    std::vector<int> unknown;
    for (const auto& ring : face.rings) {
      for (int v : ring) {
        bool has_ground = false;
        for (int k : faces_at_vertex(v)) has_ground |= !faces[k].building;
        if (has_ground) {
          known.push_back(face.final_height[v]);
        } else {
          unknown.push_back(v);
        }
      }
    }
    if (known.empty()) continue;
    const double median = Percentile(known, 50);
    for (int v : unknown) face.final_height[v] = median;
  }
  // Buildings meeting at a vertex share one floor height there (their floors close the ground sheet
  // under them): the ground's where a ground surface meets them, else the mean of theirs.
  for (int v = 0; v < static_cast<int>(faces_at.size()); ++v) {
    const std::vector<int>& incident = faces_at[static_cast<size_t>(v)];
    std::vector<int> buildings;
    bool has_ground = false;
    for (int k : incident) {
      if (faces[k].building) {
        buildings.push_back(k);
      } else {
        has_ground = true;
      }
    }
    if (buildings.size() < 2) continue;
    double value = 0;
    if (has_ground) {
      value = faces[buildings[0]].final_height[v];
      for (int k : buildings) value = std::min(value, faces[k].final_height[v]);
    } else {
      for (int k : buildings)
        value += faces[k].final_height[v] / static_cast<double>(buildings.size());
    }
    for (int k : buildings) faces[k].final_height[v] = value;
  }
  // The base each building reports is the median of its floor; a roof given above the base stands
  // that far above it; and no roof may sink into its floor.
  std::vector<std::vector<double>> floors(features.size());
  for (const Face& face : faces) {
    if (!face.building) continue;
    for (const auto& ring : face.rings) {
      for (int v : ring) floors[face.feature].push_back(face.final_height.at(v));
    }
  }
  for (size_t i = 0; i < features.size(); ++i) {
    if (floors[i].empty()) continue;
    FeatureHeights& h = fh[i];
    if (h.terrain_base) {
      h.base_m = Percentile(floors[i], 50);
      if (h.relative_height_m) h.roof_m = h.base_m + *h.relative_height_m;
    }
    const double top_of_floor = *std::max_element(floors[i].begin(), floors[i].end());
    if (h.roof_m < top_of_floor + rule_of[i]->min_building_height_m) {
      report.problems.push_back(
          fmt::format("feature {} ({}): roof {:.2f} m is less than {} m above its floor (up to "
                      "{:.2f} m); raised",
                      features[i].id, features[i].source_id, h.roof_m,
                      rule_of[i]->min_building_height_m, top_of_floor));
      h.roof_m = top_of_floor + rule_of[i]->min_building_height_m;
    }
  }

  section("stitching");
  // 5. Meshes.
  LiftedModel model;
  std::vector<int> mesh_of(features.size(), -1);
  auto mesh_for = [&](int feature) -> FeatureMesh& {
    if (mesh_of[feature] < 0) {
      mesh_of[feature] = static_cast<int>(model.meshes.size());
      FeatureMesh m;
      const LiftFeature& f = features[feature];
      m.feature_id = f.id;
      m.source_id = f.source_id;
      m.layer = f.layer;
      m.label = f.label;
      m.rule = rule_of[feature]->name;
      m.height_source = fh[feature].source;
      m.height_points = fh[feature].points;
      m.attributes = f.attributes;
      m.elevated = !rule_of[feature]->stitch && rule_of[feature]->kind != LiftKind::kBuilding;
      if (rule_of[feature]->kind == LiftKind::kBuilding) {
        m.solid = true;
        m.roof_height_m = fh[feature].roof_m;
      }
      m.base_height_m = fh[feature].base_m;
      model.meshes.push_back(std::move(m));
    }
    return model.meshes[mesh_of[feature]];
  };
  // Stairs: treads of rule.rise_m between the face's low and high sides, across the direction in
  // which its ring heights (points' plane, or stitched neighbours) rise; risers between treads, and
  // vertical fills between the treads and the face's straight outline so that the outline still
  // meets the neighbours exactly. A face that does not rise by half a step stays a surface.
  struct StairPlan {
    Eigen::Vector2d d;  // uphill, unit
    double s_lo = 0, band = 0, z_low = 0, z_high = 0;
    int n = 0;  // treads
    double Tread(int k) const { return z_low + k * (z_high - z_low) / (n - 1); }
    int BandOf(double s) const {
      return std::clamp(static_cast<int>(std::floor((s - s_lo) / band)), 0, n - 1);
    }
    double Cut(int k) const { return s_lo + k * band; }
  };
  auto plan_stairs = [&](const Face& face) -> std::optional<StairPlan> {
    if (face.building || !face.stitched || face.rule->kind != LiftKind::kStairs)
      return std::nullopt;
    StairPlan plan;
    plan.z_low = std::numeric_limits<double>::infinity();
    plan.z_high = -plan.z_low;
    Eigen::Vector2d p_low = Eigen::Vector2d::Zero(), p_high = Eigen::Vector2d::Zero();
    for (const auto& ring : face.rings) {
      for (int v : ring) {
        const double z = face.final_height.at(v);
        if (z < plan.z_low) plan.z_low = z, p_low = partition.vertices[v];
        if (z > plan.z_high) plan.z_high = z, p_high = partition.vertices[v];
      }
    }
    const double rise = face.rule->rise_m;
    if (!(plan.z_high - plan.z_low >= rise / 2)) return std::nullopt;
    plan.d = face.plane && face.plane->head<2>().norm() > 1e-6
                 ? Eigen::Vector2d(face.plane->head<2>())
                 : Eigen::Vector2d(p_high - p_low);
    if (plan.d.norm() < 1e-9) return std::nullopt;
    plan.d.normalize();
    plan.s_lo = std::numeric_limits<double>::infinity();
    double s_hi = -plan.s_lo;
    for (const auto& ring : face.rings) {
      for (int v : ring) {
        plan.s_lo = std::min(plan.s_lo, plan.d.dot(partition.vertices[v]));
        s_hi = std::max(s_hi, plan.d.dot(partition.vertices[v]));
      }
    }
    plan.n = std::max(2, static_cast<int>(std::lround((plan.z_high - plan.z_low) / rise)) + 1);
    plan.band = (s_hi - plan.s_lo) / plan.n;
    if (!(plan.band > 1e-3)) return std::nullopt;
    // A vertex exactly on a cut line would need a riser ending in a corner: keep such faces simple.
    for (const auto& ring : face.rings) {
      for (int v : ring) {
        const double s = plan.d.dot(partition.vertices[v]);
        for (int k = 1; k < plan.n; ++k) {
          if (std::abs(s - plan.Cut(k)) < 1e-6) return std::nullopt;
        }
      }
    }
    return plan;
  };
  // The outline points of the steps (where cut lines cross the outline, and where the outline
  // crosses the tread beside it) become vertices of the partition, inserted into every face that
  // has the edge, so that the neighbours meet the stairs edge to edge (no T-junctions).
  std::vector<std::optional<StairPlan>> stair_plans(faces.size());
  {
    std::map<std::pair<int, int>, std::vector<int>>
        inserted;  // directed edge -> new vertices, in order
    for (size_t fi = 0; fi < faces.size(); ++fi) {
      stair_plans[fi] = plan_stairs(faces[fi]);
      if (!stair_plans[fi]) continue;
      const StairPlan& plan = *stair_plans[fi];
      const Face& face = faces[fi];
      for (const auto& ring : face.rings) {
        for (size_t i = 0; i < ring.size(); ++i) {
          const int u = ring[i], v = ring[(i + 1) % ring.size()];
          if (inserted.count({u, v}) || inserted.count({v, u})) continue;
          const Eigen::Vector2d a = partition.vertices[u], c = partition.vertices[v];
          const double za = face.final_height.at(u), zc = face.final_height.at(v);
          const double sa = plan.d.dot(a), sc = plan.d.dot(c);
          std::vector<double> ts = {0.0, 1.0};
          for (int k = 1; k < plan.n; ++k) {
            const double t = (plan.Cut(k) - sa) / (sc - sa);
            if (std::abs(sc - sa) > 1e-12 && t > 1e-9 && t < 1 - 1e-9) ts.push_back(t);
          }
          std::sort(ts.begin(), ts.end());
          std::vector<double> all = ts;
          for (size_t j = 0; j + 1 < ts.size(); ++j) {
            const double tm = (ts[j] + ts[j + 1]) / 2;
            const double z = plan.Tread(plan.BandOf(sa + tm * (sc - sa)));
            const double du = z - (za + ts[j] * (zc - za)), dv = z - (za + ts[j + 1] * (zc - za));
            if ((du > 1e-9 && dv < -1e-9) || (du < -1e-9 && dv > 1e-9))
              all.push_back(ts[j] + du / (du - dv) * (ts[j + 1] - ts[j]));
          }
          std::sort(all.begin(), all.end());
          std::vector<int> ids;
          for (double t : all) {
            if (t <= 1e-9 || t >= 1 - 1e-9) continue;
            ids.push_back(static_cast<int>(partition.vertices.size()));
            partition.vertices.push_back(a + t * (c - a));
          }
          if (!ids.empty()) inserted[{u, v}] = std::move(ids);
        }
      }
    }
    if (!inserted.empty()) {
      for (size_t fi = 0; fi < faces.size(); ++fi) {
        Face& face = faces[fi];
        for (auto& ring : face.rings) {
          std::vector<int> out;
          for (size_t i = 0; i < ring.size(); ++i) {
            const int u = ring[i], v = ring[(i + 1) % ring.size()];
            out.push_back(u);
            std::vector<int> ids;
            if (auto it = inserted.find({u, v}); it != inserted.end()) {
              ids = it->second;
            } else if (auto jt = inserted.find({v, u}); jt != inserted.end()) {
              ids.assign(jt->second.rbegin(), jt->second.rend());
            }
            const Eigen::Vector2d a = partition.vertices[u], c = partition.vertices[v];
            for (int id : ids) {
              const double t = (partition.vertices[id] - a).dot(c - a) / (c - a).squaredNorm();
              for (auto* heights : {&face.height, &face.final_height}) {
                if (heights->count(u) && heights->count(v))
                  (*heights)[id] = heights->at(u) + t * (heights->at(v) - heights->at(u));
              }
              if (face.stitched) faces_at_vertex(id).push_back(static_cast<int>(fi));
              out.push_back(id);
            }
          }
          ring = std::move(out);
        }
      }
    }
  }
  auto build_stairs = [&](const Face& face, const StairPlan& plan, MeshBuilder& b) -> bool {
    const Eigen::Vector2d d = plan.d;
    const int n = plan.n;
    auto tread = [&](int k) { return plan.Tread(k); };
    auto band_of = [&](double s) { return plan.BandOf(s); };
    const FacePoints outline = FlattenFace(face, partition);
    const std::vector<Eigen::Vector2d>& pts = outline.pts;
    const std::vector<std::vector<int>>& rings = outline.rings;
    std::vector<double> line_z;
    std::vector<int> cut_of;
    for (size_t i = 0; i < pts.size(); ++i) {
      line_z.push_back(face.final_height.at(outline.ring_vertex[i]));
      int cut = -1;
      const double s = d.dot(pts[i]);
      for (int k = 1; k < n; ++k) {
        if (std::abs(s - plan.Cut(k)) < 1e-7) cut = k;
      }
      cut_of.push_back(cut);
    }
    // Inner constraints: along each cut, the crossings in order, paired inside-outside.
    const Eigen::Vector2d across(-d.y(), d.x());
    std::vector<std::array<int, 2>> segments;
    std::vector<int> segment_cut;
    for (int k = 1; k < n; ++k) {
      std::vector<std::pair<double, int>> on;
      for (size_t i = 0; i < pts.size(); ++i) {
        if (cut_of[i] == k) on.emplace_back(across.dot(pts[i]), static_cast<int>(i));
      }
      std::sort(on.begin(), on.end());
      if (on.size() % 2 != 0) return false;
      for (size_t i = 0; i + 1 < on.size(); i += 2) {
        segments.push_back({on[i].second, on[i + 1].second});
        segment_cut.push_back(k);
      }
    }
    std::vector<std::array<int, 3>> tris;
    try {
      tris = TriangulatePolygon(pts, rings, {}, segments);
    } catch (const Error&) {
      return false;
    }
    std::map<std::pair<int, int>, int> ids;  // (point, band) -> vertex
    auto vertex = [&](int point, int k) {
      auto [it, fresh] = ids.emplace(std::make_pair(point, k), 0);
      if (fresh) it->second = b.Vertex({pts[point].x(), pts[point].y(), tread(k)});
      return it->second;
    };
    for (const auto& t : tris) {
      const Eigen::Vector2d c = (pts[t[0]] + pts[t[1]] + pts[t[2]]) / 3;
      const int k = band_of(d.dot(c));
      b.Triangle(vertex(t[0], k), vertex(t[1], k), vertex(t[2], k), SurfaceKind::kTread);
    }
    auto relabel_from = [&](size_t first, SurfaceKind kind) {
      for (size_t t = first; t < b.Triangles(); ++t) b.SetKind(t, kind);
    };
    // Risers: high tread on the left of p -> q when `across` points from p to q... computed below.
    for (size_t i = 0; i < segments.size(); ++i) {
      const int k = segment_cut[i];
      const int p = segments[i][0], q = segments[i][1];
      const Eigen::Vector2d dir = pts[q] - pts[p];
      const bool high_on_left = Eigen::Vector2d(-dir.y(), dir.x()).dot(d) > 0;
      const double left = high_on_left ? tread(k) : tread(k - 1),
                   right = high_on_left ? tread(k - 1) : tread(k);
      const size_t before = b.Triangles();
      AddWall(b, pts[p], pts[q], left, right, left, right, {line_z[p]}, {line_z[q]});
      relabel_from(before, SurfaceKind::kRiser);
    }
    // Fills along the outline: the face is on the left of its oriented rings.
    for (const auto& ring : rings) {
      for (size_t i = 0; i < ring.size(); ++i) {
        const int p = ring[i], q = ring[(i + 1) % ring.size()];
        const int k = band_of(d.dot((pts[p] + pts[q]) / 2));
        auto mids = [&](int point) {
          std::vector<double> m;
          if (cut_of[point] > 0) m = {tread(cut_of[point] - 1), tread(cut_of[point])};
          return m;
        };
        AddWall(b, pts[p], pts[q], tread(k), line_z[p], tread(k), line_z[q], mids(p), mids(q));
      }
    }
    ++report.stairs;
    report.stair_steps += n;
    return true;
  };

  // Each face's 2D points (its ring vertices, then its TIN's interior points) and their
  // triangulation (CGAL's, most of this step) are independent of the other faces': made on every
  // core first, then assembled into the meshes in face order. Stairs triangulate with their cut
  // lines below (and, when they keep to a surface, as the others).
  struct FaceTriangles {
    FacePoints points;
    std::vector<std::array<int, 3>> triangles;
    std::string error;
  };
  std::vector<FaceTriangles> face_triangles(faces.size());
  auto triangulate = [](FaceTriangles& out) {
    try {
      out.triangles = TriangulatePolygon(out.points.pts, out.points.rings, out.points.interior);
    } catch (const Error& e) {
      out.error = e.what();
    }
  };
  ParallelFor(faces.size(), [&](size_t fi) {
    face_triangles[fi].points = FlattenFace(faces[fi], partition, faces[fi].tin_points);
    if (!stair_plans[fi]) triangulate(face_triangles[fi]);
  });
  // A building's mesh is final after its feature's last face (walls go to ground meshes only):
  // the sink has it then; every other mesh after the walls.
  std::vector<size_t> last_face(features.size(), 0);
  for (size_t fi = 0; fi < faces.size(); ++fi) last_face[faces[fi].feature] = fi;
  std::vector<char> sunk;  // per mesh
  auto is_sunk = [&](int m) { return static_cast<size_t>(m) < sunk.size() && sunk[m]; };
  auto sink_mesh = [&](int m) {
    if (!sink || is_sunk(m)) return;
    if (sunk.size() <= static_cast<size_t>(m)) sunk.resize(m + 1, 0);
    sunk[m] = 1;
    sink(model.meshes[m]);
  };
  auto assemble = [&](Face& face) {
    const size_t fi = static_cast<size_t>(&face - faces.data());
    const LiftFeature& f = features[face.feature];
    FeatureMesh& mesh = mesh_for(face.feature);
    MeshBuilder b(mesh);
    const FacePoints& fp = face_triangles[fi].points;
    const std::vector<Eigen::Vector2d>& pts = fp.pts;
    const std::vector<std::vector<int>>& rings = fp.rings;
    const std::vector<int>& ring_vertex = fp.ring_vertex;
    if (const auto& plan = stair_plans[fi]) {
      if (build_stairs(face, *plan, b)) return;
      triangulate(face_triangles[fi]);
    }
    if (!face_triangles[fi].error.empty()) {
      report.problems.push_back(fmt::format("feature {} ({} {}): {}", f.id, f.layer, f.source_id,
                                            face_triangles[fi].error));
      return;
    }
    const std::vector<std::array<int, 3>> tris = std::move(face_triangles[fi].triangles);
    const size_t n_ring = ring_vertex.size();
    auto height_of = [&](int local) {
      return local < static_cast<int>(n_ring) ? face.final_height.at(ring_vertex[local])
                                              : face.tin_points[local - n_ring].z();
    };
    if (face.building) {
      const double roof = fh[face.feature].roof_m;
      std::vector<int> top(pts.size()), bottom(pts.size());
      for (size_t i = 0; i < n_ring; ++i) {
        top[i] = b.Vertex({pts[i].x(), pts[i].y(), roof});
        bottom[i] = b.Vertex({pts[i].x(), pts[i].y(), height_of(static_cast<int>(i))});
      }
      for (const auto& t : tris) {
        b.Triangle(top[t[0]], top[t[1]], top[t[2]], SurfaceKind::kRoof);
        b.Triangle(bottom[t[0]], bottom[t[2]], bottom[t[1]], SurfaceKind::kFloor);
      }
      for (const auto& ring : rings) {
        for (size_t i = 0; i < ring.size(); ++i) {
          const int u = ring[i], v = ring[(i + 1) % ring.size()];
          b.Triangle(bottom[u], bottom[v], top[v], SurfaceKind::kWall);
          b.Triangle(bottom[u], top[v], top[u], SurfaceKind::kWall);
        }
      }
    } else {
      std::vector<int> ids(pts.size());
      for (size_t i = 0; i < pts.size(); ++i)
        ids[i] = b.Vertex({pts[i].x(), pts[i].y(), height_of(static_cast<int>(i))});
      for (const auto& t : tris) b.Triangle(ids[t[0]], ids[t[1]], ids[t[2]], SurfaceKind::kGround);
    }
  };
  for (Face& face : faces) {
    assemble(face);
    const size_t fi = static_cast<size_t>(&face - faces.data());
    if (face.building && last_face[face.feature] == fi && mesh_of[face.feature] >= 0)
      sink_mesh(mesh_of[face.feature]);
  }

  // Walls closing the jumps between stitched neighbours, in the ground face's mesh (the higher of
  // two ground faces; the ground face next to a building).
  struct EdgeUse {
    int face;
    int from, to;
  };
  std::unordered_map<int64_t, std::vector<EdgeUse>> edges;
  for (size_t k = 0; k < faces.size(); ++k) {
    if (!faces[k].stitched) continue;
    for (const auto& ring : faces[k].rings) {
      for (size_t i = 0; i < ring.size(); ++i) {
        const int a = ring[i], c = ring[(i + 1) % ring.size()];
        edges[(static_cast<int64_t>(std::min(a, c)) << 32) | std::max(a, c)].push_back(
            {static_cast<int>(k), a, c});
      }
    }
  }
  for (const auto& [key, uses] : edges) {
    if (uses.size() != 2 || uses[0].face == uses[1].face) {
      if (uses.size() > 2) {
        report.problems.push_back(fmt::format(
            "{} map polygons share the edge at ({:.2f}, {:.2f}): they overlap", uses.size(),
            partition.vertices[uses[0].from].x(), partition.vertices[uses[0].from].y()));
      }
      continue;
    }
    const Face& f1 = faces[uses[0].face];
    const Face& f2 = faces[uses[1].face];
    if (f1.building && f2.building) continue;
    const int u = uses[0].from, v = uses[0].to;
    const double h1u = f1.final_height.at(u), h1v = f1.final_height.at(v);
    const double h2u = f2.final_height.at(u), h2v = f2.final_height.at(v);
    if (std::abs(h1u - h2u) < 1e-9 && std::abs(h1v - h2v) < 1e-9) continue;
    int owner;
    if (f1.building) {
      owner = 1;
    } else if (f2.building) {
      owner = 0;
    } else {
      owner = (h1u + h1v >= h2u + h2v) ? 0 : 1;
    }
    FeatureMesh& mesh = mesh_for(faces[uses[owner].face].feature);
    if (is_sunk(mesh_of[faces[uses[owner].face].feature]))
      Fail("internal: feature {} got a wall after its mesh was final", mesh.feature_id);
    MeshBuilder b(mesh);
    const size_t before = mesh.triangles.size();
    // Face 1 lies left of u -> v (its rings are oriented), face 2 right of it.
    auto sheet_heights = [&](int vertex) {
      std::vector<double> hs;
      for (int k : faces_at_vertex(vertex)) hs.push_back(faces[k].final_height.at(vertex));
      std::sort(hs.begin(), hs.end());
      return hs;
    };
    AddWall(b, partition.vertices[u], partition.vertices[v], h1u, h2u, h1v, h2v, sheet_heights(u),
            sheet_heights(v));
    report.walls += static_cast<int64_t>(mesh.triangles.size() - before);
  }

  for (size_t m = 0; m < model.meshes.size(); ++m) sink_mesh(static_cast<int>(m));
  section("meshes");
  sheet_features.clear();
  for (const Face& face : faces) {
    if (face.stitched) sheet_features.push_back(features[face.feature].id);
  }
  std::sort(sheet_features.begin(), sheet_features.end());
  sheet_features.erase(std::unique(sheet_features.begin(), sheet_features.end()),
                       sheet_features.end());
  return model;
}

namespace {

// Cracks: boundary edges of the ground sheet (ground faces, their walls, building floors) whose
// plan view is shared by another boundary edge: two sides of a gap. Vertices are merged across
// meshes by position (to the micrometre) by sorting their keys, edges are 64-bit keys of the
// merged ids (no hash map: the campus x10 has 230,000 such vertices).
int64_t CountCrackEdges(const LiftedModel& model, const std::vector<int64_t>& sheet_features) {
  int64_t crack_edges = 0;
  using Key = std::array<int64_t, 3>;
  auto key_of = [](const Eigen::Vector3d& p) {
    return Key{std::llround(p.x() * 1e6), std::llround(p.y() * 1e6), std::llround(p.z() * 1e6)};
  };
  std::vector<Key> keys;          // one per (mesh, vertex) that a sheet triangle uses
  std::vector<uint32_t> corners;  // three per sheet triangle: indices into keys
  std::vector<int> slot;
  for (const FeatureMesh& mesh : model.meshes) {
    if (!std::binary_search(sheet_features.begin(), sheet_features.end(), mesh.feature_id))
      continue;
    slot.assign(mesh.vertices.size(), -1);
    for (size_t t = 0; t < mesh.triangles.size(); ++t) {
      if (mesh.solid && mesh.kinds[t] != SurfaceKind::kFloor) continue;
      for (int v : mesh.triangles[t]) {
        if (slot[v] < 0) {
          slot[v] = static_cast<int>(keys.size());
          keys.push_back(key_of(mesh.vertices[v]));
        }
        corners.push_back(static_cast<uint32_t>(slot[v]));
      }
    }
  }
  // The merged id of each key: its rank among the distinct keys.
  std::vector<uint32_t> order(keys.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t i, uint32_t j) { return keys[i] < keys[j]; });
  std::vector<uint32_t> id(keys.size());
  std::vector<uint32_t> key_of_id;  // a key of each merged id
  for (size_t r = 0; r < order.size(); ++r) {
    if (r == 0 || keys[order[r]] != keys[order[r - 1]]) key_of_id.push_back(order[r]);
    id[order[r]] = static_cast<uint32_t>(key_of_id.size() - 1);
  }
  std::vector<uint64_t> edges;  // undirected (smaller id high), one entry per use
  edges.reserve(corners.size());
  for (size_t c = 0; c < corners.size(); c += 3) {
    for (int e = 0; e < 3; ++e) {
      const uint32_t p = id[corners[c + e]], q = id[corners[c + (e + 1) % 3]];
      edges.push_back((uint64_t{std::min(p, q)} << 32) | std::max(p, q));
    }
  }
  std::sort(edges.begin(), edges.end());
  std::vector<std::array<int64_t, 4>> plan;  // the plan view of each boundary edge
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    const uint64_t e = edges[i];
    const size_t n = j - i;
    i = j;
    if (n != 1) continue;
    const Key& a = keys[key_of_id[e >> 32]];
    const Key& c = keys[key_of_id[e & 0xFFFFFFFFu]];
    std::array<int64_t, 4> k = {a[0], a[1], c[0], c[1]};
    if (std::make_pair(k[0], k[1]) > std::make_pair(k[2], k[3])) k = {k[2], k[3], k[0], k[1]};
    plan.push_back(k);
  }
  std::sort(plan.begin(), plan.end());
  for (size_t i = 0; i < plan.size();) {
    size_t j = i;
    while (j < plan.size() && plan[j] == plan[i]) ++j;
    const std::array<int64_t, 4> k = plan[i];
    const int64_t n = static_cast<int64_t>(j - i);
    i = j;
    if (n <= 1) continue;
    crack_edges += n;
    spdlog::debug("crack: {} boundary edges at ({:.3f}, {:.3f}) - ({:.3f}, {:.3f})", n, k[0] * 1e-6,
                  k[1] * 1e-6, k[2] * 1e-6, k[3] * 1e-6);
  }
  return crack_edges;
}

}  // namespace

LiftReport CheckModel(const LiftedModel& model, const std::vector<int64_t>& sheet_features) {
  const auto start = std::chrono::steady_clock::now();
  // The cracks on a thread of their own, beside the solids.
  std::chrono::steady_clock::time_point cracks_done;
  std::future<int64_t> cracks = std::async(std::launch::async, [&] {
    const int64_t n = CountCrackEdges(model, sheet_features);
    cracks_done = std::chrono::steady_clock::now();
    return n;
  });
  LiftReport report;
  for (const FeatureMesh& mesh : model.meshes) {
    report.triangles += static_cast<int64_t>(mesh.triangles.size());
    if (!mesh.solid) continue;
    ++report.buildings;
    if (IsClosedOutwardShell(mesh.vertices, mesh.triangles)) {
      ++report.closed_solids;
    } else {
      ++report.open_solids;
      report.problems.push_back(
          fmt::format("feature {} ({}): its solid is not closed", mesh.feature_id, mesh.source_id));
    }
  }
  const auto solids_done = std::chrono::steady_clock::now();
  report.crack_edges = cracks.get();
  spdlog::debug("lift: checks in {:.3f} s (closed solids {:.3f} s, cracks {:.3f} s, side by side)",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
                std::chrono::duration<double>(solids_done - start).count(),
                std::chrono::duration<double>(cracks_done - start).count());
  return report;
}

}  // namespace geolift::lift
