#include "lift/points.h"

#include <numeric>

namespace geolift::lift {

std::optional<PointGridFrame> PointGridFrameOf(const PointCloud& cloud, double cell_m) {
  if (cloud.xyz.empty()) return std::nullopt;
  Eigen::Vector2d min = cloud.xyz[0].head<2>(), max = min;
  for (const auto& p : cloud.xyz) {
    min = min.cwiseMin(p.head<2>());
    max = max.cwiseMax(p.head<2>());
  }
  PointGridFrame frame;
  frame.origin = min;
  frame.nx = static_cast<int>((max.x() - min.x()) / cell_m) + 1;
  frame.ny = static_cast<int>((max.y() - min.y()) / cell_m) + 1;
  return frame;
}

PointGrid::PointGrid(const PointCloud& cloud, double cell_m,
                     const std::optional<PointGridFrame>& frame)
    : cloud_(cloud), cell_(cell_m) {
  if (cloud.xyz.empty()) return;
  const PointGridFrame f = frame ? *frame : *PointGridFrameOf(cloud, cell_m);
  min_ = f.origin;
  frame_nx_ = f.nx;
  frame_ny_ = f.ny;
  // The frame cells this cloud's points fall into: this grid's extent within the frame.
  std::vector<std::pair<int, int>> frame_cell(cloud.xyz.size());
  int i1 = 0, j1 = 0;
  i0_ = frame_nx_;
  j0_ = frame_ny_;
  for (size_t i = 0; i < cloud.xyz.size(); ++i) {
    frame_cell[i] = FrameCell(cloud.xyz[i].x(), cloud.xyz[i].y());
    i0_ = std::min(i0_, frame_cell[i].first);
    j0_ = std::min(j0_, frame_cell[i].second);
    i1 = std::max(i1, frame_cell[i].first);
    j1 = std::max(j1, frame_cell[i].second);
  }
  nx_ = i1 - i0_ + 1;
  ny_ = j1 - j0_ + 1;
  start_.assign(static_cast<size_t>(nx_) * ny_ + 1, 0);
  std::vector<int> cell_of(cloud.xyz.size());
  for (size_t i = 0; i < cloud.xyz.size(); ++i) {
    cell_of[i] = (frame_cell[i].second - j0_) * nx_ + (frame_cell[i].first - i0_);
    ++start_[cell_of[i] + 1];
  }
  std::partial_sum(start_.begin(), start_.end(), start_.begin());
  index_.resize(cloud.xyz.size());
  std::vector<int> fill(start_.begin(), start_.end() - 1);
  for (size_t i = 0; i < cloud.xyz.size(); ++i) index_[fill[cell_of[i]]++] = static_cast<int>(i);
}

bool PointPasses(const HeightSource& s, int16_t cls) {
  const bool classified = cls >= 0;
  if (s.cloud == HeightSource::Cloud::kClassified && !classified) return false;
  if (s.cloud == HeightSource::Cloud::kUnclassified && classified) return false;
  if (!classified || s.classes.empty()) return true;
  return std::find(s.classes.begin(), s.classes.end(), cls) != s.classes.end();
}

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

PolygonTester::PolygonTester(const PolygonRings& rings) {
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

bool PolygonTester::Inside(const Eigen::Vector2d& p) const {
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

bool PolygonTester::NearBox(double x0, double y0, double x1, double y1, double margin) const {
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

double PolygonTester::DistanceWithin(const Eigen::Vector2d& p, double limit) const {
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

std::vector<double> HeightsIn(const PointGrid& grid, const PolygonRings& rings,
                              const PointFilter& filter, std::vector<int>* indices) {
  const HeightSource& s = *filter.source;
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
          if (!filter.Accepts(cloud, i)) continue;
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

}  // namespace geolift::lift
