// The lift's point queries: a uniform grid over the cloud (box and radius queries), the points
// inside a polygon that a height source accepts, and percentiles of their heights. Shared by the
// height passes; no pass writes to the cloud.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include "lift/lifter.h"

namespace geolift::lift {

// The frame PointGrid gives a whole cloud; nullopt for an empty one.
std::optional<PointGridFrame> PointGridFrameOf(const PointCloud& cloud, double cell_m);

// A uniform grid over a cloud's plan view; the cloud must outlive it. Given `frame` (the frame of
// a larger cloud that this one is part of, in its order), the grid holds the frame's cells that
// this cloud's points fall into, numbered and bounded as the larger cloud's grid numbers them.
class PointGrid {
 public:
  PointGrid(const PointCloud& cloud, double cell_m,
            const std::optional<PointGridFrame>& frame = std::nullopt);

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
    // Frame cells (gi, gj), held here as (gi - i0_, gj - j0_).
    const int i0 = std::max(i0_, static_cast<int>(std::floor((x0 - min_.x()) / cell_)));
    const int j0 = std::max(j0_, static_cast<int>(std::floor((y0 - min_.y()) / cell_)));
    const int i1 = std::min(i0_ + nx_ - 1, static_cast<int>(std::floor((x1 - min_.x()) / cell_)));
    const int j1 = std::min(j0_ + ny_ - 1, static_cast<int>(std::floor((y1 - min_.y()) / cell_)));
    for (int gj = j0; gj <= j1; ++gj) {
      for (int gi = i0; gi <= i1; ++gi) {
        const size_t c = static_cast<size_t>(gj - j0_) * nx_ + (gi - i0_);
        if (start_[c] == start_[c + 1]) continue;
        // The cell's extent; the frame's edge cells also hold the points FrameCell() clamps in.
        const double inf = std::numeric_limits<double>::infinity();
        const double cx0 = gi == 0 ? -inf : min_.x() + gi * cell_;
        const double cy0 = gj == 0 ? -inf : min_.y() + gj * cell_;
        const double cx1 = gi == frame_nx_ - 1 ? inf : min_.x() + (gi + 1) * cell_;
        const double cy1 = gj == frame_ny_ - 1 ? inf : min_.y() + (gj + 1) * cell_;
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
  // The cell (i, j) of this grid that holds p, possibly outside [0, nx) x [0, ny).
  std::pair<int, int> CellOf(const Eigen::Vector2d& p) const {
    return {static_cast<int>(std::floor((p.x() - min_.x()) / cell_)) - i0_,
            static_cast<int>(std::floor((p.y() - min_.y()) / cell_)) - j0_};
  }

 private:
  // The frame's cell of a point, clamped into the frame as the whole cloud's grid clamps it.
  std::pair<int, int> FrameCell(double x, double y) const {
    return {std::clamp(static_cast<int>((x - min_.x()) / cell_), 0, frame_nx_ - 1),
            std::clamp(static_cast<int>((y - min_.y()) / cell_), 0, frame_ny_ - 1)};
  }
  const PointCloud& cloud_;
  double cell_;
  Eigen::Vector2d min_ = Eigen::Vector2d::Zero();  // the frame's origin
  int frame_nx_ = 0, frame_ny_ = 0;                // the frame's cells
  int i0_ = 0, j0_ = 0;                            // the frame cell of this grid's cell (0, 0)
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
