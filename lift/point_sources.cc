#include "lift/point_sources.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace geolift::lift {
namespace {

// Calls f(i) for every point of the grid within `margin` of the polygon's edges or inside it
// (inside: only when `inside` is set), by cells: a cell that no edge comes near is wholly inside
// or wholly outside (by its centre).
template <typename F>
void ForEachPointNear(const PointGrid& grid, const PolygonRings& rings, const PolygonTester& tester,
                      double margin, bool inside, F&& f) {
  const Box box = BoxOf(rings);
  const Eigen::Vector3d* xyz = grid.cloud().xyz.data();
  const std::vector<int>& index = grid.indices();
  grid.ForEachCellInBox(box.min.x() - margin, box.min.y() - margin, box.max.x() + margin,
                        box.max.y() + margin,
                        [&](double x0, double y0, double x1, double y1, int first, int last) {
                          if (std::isfinite(x0) && std::isfinite(y0) && std::isfinite(x1) &&
                              std::isfinite(y1) && !tester.NearBox(x0, y0, x1, y1, margin + 1e-9)) {
                            if (!inside || !tester.Inside({0.5 * (x0 + x1), 0.5 * (y0 + y1)}))
                              return;
                            for (int k = first; k < last; ++k) f(index[k], true);
                            return;
                          }
                          for (int k = first; k < last; ++k) {
                            const Eigen::Vector2d p = xyz[index[k]].head<2>();
                            const bool in = tester.Inside(p);
                            if (in && !inside) continue;
                            if (in || tester.DistanceWithin(p, margin) <= margin) f(index[k], in);
                          }
                        });
}

// The median of non-empty values (as Percentile's 50th), reordering them.
double MedianInPlace(std::vector<double>& v) {
  const double rank = 0.5 * static_cast<double>(v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(rank));
  std::nth_element(v.begin(), v.begin() + lo, v.end());
  const double a = v[lo];
  if (lo + 1 >= v.size()) return a;
  const double b = *std::min_element(v.begin() + lo + 1, v.end());
  return a + (rank - lo) * (b - a);
}

}  // namespace

std::vector<char> NearFootprints(const PointGrid& grid,
                                 const std::vector<const PolygonRings*>& footprints,
                                 double distance_m) {
  std::vector<char> near(grid.cloud().xyz.size(), 0);
  for (const PolygonRings* rings : footprints) {
    const PolygonTester tester(*rings);
    ForEachPointNear(grid, *rings, tester, distance_m, true, [&](int i, bool) { near[i] = 1; });
  }
  return near;
}

std::optional<PointValue> RoofFromPoints(const PointGrid& grid, const PolygonRings& rings,
                                         const PointFilter& filter,
                                         std::optional<double> ground_m) {
  const HeightSource& s = *filter.source;
  std::vector<int> idx;
  std::vector<double> z = HeightsIn(grid, rings, filter, &idx);
  if (ground_m) {  // well above the ground
    size_t kept = 0;
    for (size_t k = 0; k < z.size(); ++k) {
      if (z[k] < *ground_m + s.min_height_m) continue;
      z[kept] = z[k];
      idx[kept++] = idx[k];
    }
    z.resize(kept);
    idx.resize(kept);
  }
  if (static_cast<int>(z.size()) < s.min_points) return std::nullopt;
  // The cells whose centres lie inside, and the height span of the points in each.
  const Box box = BoxOf(rings);
  const double cell = s.cell_m;
  const int nx = std::max(1, static_cast<int>(std::ceil((box.max.x() - box.min.x()) / cell)));
  const int ny = std::max(1, static_cast<int>(std::ceil((box.max.y() - box.min.y()) / cell)));
  if (static_cast<int64_t>(nx) * ny > 4'000'000) return std::nullopt;  // not a footprint
  const PolygonTester tester(rings);
  std::vector<double> lo(static_cast<size_t>(nx) * ny, std::numeric_limits<double>::infinity());
  std::vector<double> hi(lo.size(), -std::numeric_limits<double>::infinity());
  const PointCloud& cloud = grid.cloud();
  for (int i : idx) {
    const int cx = std::clamp(static_cast<int>((cloud.xyz[i].x() - box.min.x()) / cell), 0, nx - 1);
    const int cy = std::clamp(static_cast<int>((cloud.xyz[i].y() - box.min.y()) / cell), 0, ny - 1);
    const size_t c = static_cast<size_t>(cy) * nx + cx;
    lo[c] = std::min(lo[c], cloud.xyz[i].z());
    hi[c] = std::max(hi[c], cloud.xyz[i].z());
  }
  int64_t inside = 0, roof = 0;
  for (int cy = 0; cy < ny; ++cy) {
    for (int cx = 0; cx < nx; ++cx) {
      const Eigen::Vector2d centre =
          box.min + Eigen::Vector2d((cx + 0.5) * cell, (cy + 0.5) * cell);
      if (!tester.Inside(centre)) continue;
      ++inside;
      const size_t c = static_cast<size_t>(cy) * nx + cx;
      roof += hi[c] >= lo[c] && hi[c] - lo[c] <= s.max_cell_range_m;
    }
  }
  if (inside == 0 || static_cast<double>(roof) < s.min_coverage * static_cast<double>(inside))
    return std::nullopt;
  const int64_t n = static_cast<int64_t>(z.size());
  return PointValue{Percentile(std::move(z), s.percentile), n};
}

std::optional<PointValue> FacadeTop(const PointGrid& grid, const PolygonRings& rings,
                                    const PointFilter& filter) {
  const HeightSource& s = *filter.source;
  struct Edge {
    Eigen::Vector2d a, ab;
    double length = 0;
    int first_bin = 0, bins = 1;
  };
  std::vector<Edge> edges;
  int bins = 0;
  for (const Ring& r : rings) {
    for (size_t i = 0; i < r.size(); ++i) {
      Edge e;
      e.a = r[i];
      e.ab = r[(i + 1) % r.size()] - r[i];
      e.length = e.ab.norm();
      if (!(e.length > 1e-9)) continue;
      e.first_bin = bins;
      e.bins = std::max(1, static_cast<int>(std::lround(e.length / s.bin_m)));
      bins += e.bins;
      edges.push_back(e);
    }
  }
  if (edges.empty()) return std::nullopt;
  std::vector<std::vector<double>> bin_z(static_cast<size_t>(bins));
  const PolygonTester tester(rings);
  const PointCloud& cloud = grid.cloud();
  int64_t points = 0;
  ForEachPointNear(grid, rings, tester, s.edge_m, true, [&](int i, bool) {
    if (!filter.Accepts(cloud, i)) return;
    const Eigen::Vector2d p = cloud.xyz[i].head<2>();
    // The nearest edge, and the place along it.
    double best = std::numeric_limits<double>::infinity();
    int bin = -1;
    for (const Edge& e : edges) {
      const double t = std::clamp((p - e.a).dot(e.ab) / (e.length * e.length), 0.0, 1.0);
      const double d = (e.a + t * e.ab - p).squaredNorm();
      if (d < best) {
        best = d;
        bin = e.first_bin + std::min(e.bins - 1, static_cast<int>(t * e.bins));
      }
    }
    if (best > s.edge_m * s.edge_m) return;  // near the box, not the edges
    bin_z[static_cast<size_t>(bin)].push_back(cloud.xyz[i].z());
    ++points;
  });
  std::vector<double> tops;
  for (std::vector<double>& z : bin_z) {
    if (static_cast<int>(z.size()) < s.min_bin_points) continue;
    std::sort(z.begin(), z.end(), std::greater<>());
    // Below the stray points above the wall: a top more than three times the mean spacing of the
    // points under it above the next.
    size_t k = 0;
    while (k + 2 < z.size()) {
      const double spacing = (z[k + 1] - z.back()) / static_cast<double>(z.size() - k - 2);
      if (!(z[k] - z[k + 1] > 3 * spacing)) break;
      ++k;
    }
    if (k + 2 >= z.size()) k = 0;
    tops.push_back(z[k]);
  }
  if (static_cast<int>(tops.size()) < s.min_bins) return std::nullopt;
  return PointValue{Percentile(std::move(tops), s.percentile), points};
}

std::optional<PointValue> GroundAround(const PointGrid& grid, const PolygonRings& rings,
                                       const PointFilter& filter) {
  const HeightSource& s = *filter.source;
  const PolygonTester tester(rings);
  const PointCloud& cloud = grid.cloud();
  std::vector<double> z;
  ForEachPointNear(grid, rings, tester, s.buffer_m, false, [&](int i, bool) {
    if (filter.Accepts(cloud, i)) z.push_back(cloud.xyz[i].z());
  });
  if (static_cast<int>(z.size()) < s.min_points) return std::nullopt;
  const int64_t n = static_cast<int64_t>(z.size());
  return PointValue{Percentile(std::move(z), s.percentile), n};
}

GroundModel::GroundModel(const PointGrid& grid, const PointFilter& filter)
    : grid_(grid), max_distance_m_(filter.source->max_distance_m) {
  const PointCloud& cloud = grid.cloud();
  const std::vector<int>& index = grid.indices();
  cell_of_.assign(static_cast<size_t>(grid.nx()) * grid.ny(), -1);
  std::vector<double> z;
  for (int j = 0; j < grid.ny(); ++j) {
    for (int i = 0; i < grid.nx(); ++i) {
      z.clear();
      Eigen::Vector2d xy = Eigen::Vector2d::Zero();
      for (int k = grid.CellBegin(i, j); k < grid.CellEnd(i, j); ++k) {
        if (!filter.Accepts(cloud, index[k])) continue;
        xy += cloud.xyz[index[k]].head<2>();
        z.push_back(cloud.xyz[index[k]].z());
      }
      if (z.empty()) continue;
      cell_of_[static_cast<size_t>(j) * grid.nx() + i] = static_cast<int>(cells_.size());
      cells_.push_back({xy / static_cast<double>(z.size()), MedianInPlace(z)});
    }
  }
}

std::optional<double> GroundModel::At(const Eigen::Vector2d& p) const {
  if (cells_.empty()) return std::nullopt;
  constexpr size_t kNearest = 24;
  const double cell = grid_.cell_m();
  const int nx = grid_.nx(), ny = grid_.ny();
  const auto [ci, cj] = grid_.CellOf(p);
  const int max_ring = static_cast<int>(std::ceil(max_distance_m_ / cell)) + 1;
  std::vector<std::pair<double, int>> found;  // (squared distance, cell)
  for (int ring = 0; ring <= max_ring; ++ring) {
    if (ci - ring < 0 && ci + ring >= nx && cj - ring < 0 && cj + ring >= ny) break;  // all out
    for (int dj = -ring; dj <= ring; ++dj) {
      const int j = cj + dj;
      if (j < 0 || j >= ny) continue;
      const int step = (dj == -ring || dj == ring) ? 1 : 2 * ring;
      for (int di = -ring; di <= ring; di += std::max(1, step)) {
        const int i = ci + di;
        if (i < 0 || i >= nx) continue;
        const int c = cell_of_[static_cast<size_t>(j) * nx + i];
        if (c < 0) continue;
        const double d2 = (cells_[c].xy - p).squaredNorm();
        if (d2 <= max_distance_m_ * max_distance_m_) found.emplace_back(d2, c);
      }
    }
    // Cells beyond this ring are farther than ring cells: done once the nearest found are nearer.
    if (found.size() >= kNearest) {
      std::sort(found.begin(), found.end());
      const double reach = static_cast<double>(ring) * cell;
      if (found[kNearest - 1].first <= reach * reach) break;
    }
  }
  if (found.empty()) return std::nullopt;
  std::sort(found.begin(), found.end());
  if (found.size() > kNearest) found.resize(kNearest);
  // The terrain is the lower envelope of what stands on it: cells more than kRaisedM above the
  // lowest of the nearest are a raised surface (a plaza, a terrace, a bridge's ramp) and left out,
  // so that a polygon beside one is not lifted part way up it.
  constexpr double kRaisedM = 0.5;
  double lowest_m = std::numeric_limits<double>::infinity();
  for (const auto& [d2, c] : found) lowest_m = std::min(lowest_m, cells_[c].z);
  double sw = 0, swz = 0;
  for (const auto& [d2, c] : found) {
    if (cells_[c].z > lowest_m + kRaisedM) continue;
    if (d2 < 1e-12) return cells_[c].z;
    sw += 1.0 / d2;
    swz += cells_[c].z / d2;
  }
  return swz / sw;
}

}  // namespace geolift::lift
