// The lift's point queries: a uniform grid over the cloud (box and radius queries), the points
// inside a polygon that a height source accepts, and percentiles of their heights. Shared by the
// height passes; no pass writes to the cloud.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "lift/lifter.h"

namespace geolift::lift {

// A uniform grid over a cloud's plan view; the cloud must outlive it.
class PointGrid {
 public:
  PointGrid(const PointCloud& cloud, double cell_m);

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
  // The grid's cells: nx() x ny() of cell_m() from origin(); cell (i, j) holds indices()
  // [CellBegin(i, j), CellEnd(i, j)).
  int nx() const { return nx_; }
  int ny() const { return ny_; }
  double cell_m() const { return cell_; }
  const Eigen::Vector2d& origin() const { return min_; }
  int CellBegin(int i, int j) const { return start_[static_cast<size_t>(j) * nx_ + i]; }
  int CellEnd(int i, int j) const { return start_[static_cast<size_t>(j) * nx_ + i + 1]; }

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

// Whether a height source takes a point of this class (-1: unclassified).
bool PointPasses(const HeightSource& s, int16_t cls);

// Which points a source takes: PointPasses, and, where the source keeps away from buildings, no
// unclassified point that `near_buildings` marks (per point of the cloud: inside a building
// footprint or within the source's away_from_buildings_m of one).
struct PointFilter {
  PointFilter(const HeightSource& s, const std::vector<char>* near = nullptr)  // NOLINT: implicit
      : source(&s), near_buildings(near) {}
  bool Accepts(const PointCloud& cloud, int i) const {
    const int16_t cls = cloud.classification[i];
    if (!PointPasses(*source, cls)) return false;
    return !(near_buildings && cls < 0 && (*near_buildings)[i]);
  }
  const HeightSource* source;
  const std::vector<char>* near_buildings;
};

struct Box {
  Eigen::Vector2d min = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d max = Eigen::Vector2d::Constant(-std::numeric_limits<double>::infinity());
  void Add(const Eigen::Vector2d& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
};
Box BoxOf(const PolygonRings& rings);

// The distance from p to the nearest edge of the rings.
double DistanceToRings(const PolygonRings& rings, const Eigen::Vector2d& p);

// Point-in-polygon and distance-to-boundary tests against one polygon, with its edges binned by y
// so that a test looks only at the edges near the point's y (large road polygons have hundreds of
// edges and thousands of points).
class PolygonTester {
 public:
  explicit PolygonTester(const PolygonRings& rings);
  bool Inside(const Eigen::Vector2d& p) const;
  // Whether an edge comes within `margin` of the box [x0, x1] x [y0, y1] (by the edges' bounding
  // boxes: false means every edge is farther than `margin`, so the box lies wholly inside or
  // wholly outside, and farther than `margin` from the boundary).
  bool NearBox(double x0, double y0, double x1, double y1, double margin) const;
  // The distance to the nearest edge, if it is within `limit` (else at least `limit`).
  double DistanceWithin(const Eigen::Vector2d& p, double limit) const;

 private:
  int Bin(double y) const {
    return std::clamp(static_cast<int>((y - y0_) / dy_), 0, static_cast<int>(bins_.size()) - 1);
  }
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> edges_;
  std::vector<std::vector<int>> bins_;
  double y0_ = 0, dy_ = 1;
};

// The point heights inside the polygon (grown by the source's buffer_m) that the filter accepts,
// in grid order; their cloud indices too when `indices` is given.
std::vector<double> HeightsIn(const PointGrid& grid, const PolygonRings& rings,
                              const PointFilter& filter, std::vector<int>* indices = nullptr);

// The percentile (0..100) of non-empty values, interpolated between ranks.
double Percentile(std::vector<double> values, double percentile);

}  // namespace geolift::lift
