// The point-based height sources that need more than a percentile of the points inside a polygon:
// roofs from roof points where a cloud sees roofs, roofs from the top of the facade points along a
// footprint's edges, the ground in a ring around a footprint, and the ground interpolated from the
// classified ground points where a polygon has none. Also the mask of the points near building
// footprints, which keeps unclassified (SfM) facade points out of the ground's heights.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <unordered_map>
#include <vector>

#include "lift/lifter.h"
#include "lift/points.h"

namespace geolift::lift {

// Per point of the cloud: 1 where it lies inside a footprint of `footprints` or within
// `distance_m` of one's edges.
std::vector<char> NearFootprints(const PointGrid& grid,
                                 const std::vector<const PolygonRings*>& footprints,
                                 double distance_m);

// What a point source found: the value and the number of points (or bins) it came from.
struct PointValue {
  double value_m = 0;
  int64_t points = 0;
};

// kRoofPoints: the percentile of the accepted points inside the polygon at least min_height_m
// above `ground_m` (when known), if they see its roof: at least min_coverage of the cell_m cells
// whose centres lie inside hold such points spanning no more than max_cell_range_m in height (a
// roof: near-horizontal, where facade points span the wall's height).
std::optional<PointValue> RoofFromPoints(const PointGrid& grid, const PolygonRings& rings,
                                         const PointFilter& filter, std::optional<double> ground_m);

// kFacadeTop: the upper envelope of the accepted points within edge_m of the polygon's edges: the
// points binned by their nearest edge and their place along it (bins of about bin_m); each bin
// with min_bin_points gives its highest point (below any gap of more than three times the bin's
// mean spacing: a stray point above the wall); the percentile of the bins' tops over at least
// min_bins bins.
std::optional<PointValue> FacadeTop(const PointGrid& grid, const PolygonRings& rings,
                                    const PointFilter& filter);

// kGroundAround: the percentile of the accepted points outside the polygon within buffer_m of it.
std::optional<PointValue> GroundAround(const PointGrid& grid, const PolygonRings& rings,
                                       const PointFilter& filter);

// kInterpolated: the ground of the accepted points in the cells of the lift's point grid (2 m),
// each its points' median at their mean position, interpolated by inverse squared distance from
// the 24 nearest cells within max_distance_m, less those more than 0.5 m above the lowest of them
// (the terrain is the lower envelope: a raised plaza's ground among them does not lift a polygon
// beside it part way up).
class GroundModel {
 public:
  GroundModel(const PointGrid& grid, const PointFilter& filter);
  bool empty() const { return cells_.empty(); }
  std::optional<double> At(const Eigen::Vector2d& p) const;

 private:
  struct Cell {
    Eigen::Vector2d xy;
    double z = 0;
  };
  const PointGrid& grid_;
  double max_distance_m_ = 100.0;
  std::vector<Cell> cells_;
  std::vector<int> cell_of_;  // per grid cell: its index in cells_, or -1
};

}  // namespace geolift::lift
