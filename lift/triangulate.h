// Triangulation of polygons with holes: CGAL's constrained Delaunay triangulation, the holes and
// every boundary edge respected, optional interior points (for terrain-following surfaces).
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

namespace geolift::lift {

// `points` are 2D positions; `rings` list indices into them (the exterior first, then holes; each
// ring open: its first vertex not repeated at the end; any orientation); `interior` are indices of
// extra points strictly inside the polygon. Returns triangles (indices into `points`) covering the
// polygon exactly, counter-clockwise. Throws Error when the rings cross (which make-valid at ingest
// and the noding of the lifter rule out).
std::vector<std::array<int, 3>> TriangulatePolygon(
    const std::vector<Eigen::Vector2d>& points, const std::vector<std::vector<int>>& rings,
    const std::vector<int>& interior = {},
    const std::vector<std::array<int, 2>>& inner_segments = {});
// `inner_segments` (pairs of point indices, e.g. the cut lines between stair steps) are constraints
// inside the polygon that no triangle crosses; they must not cross the rings or each other.

// Chooses interior points for a terrain-following surface: starting from the polygon with heights
// `z` on its ring points, inserts, round by round, the candidate (x, y, height) of each triangle
// that departs most from the surface so far, while that departure exceeds `tolerance_m`; at most
// `max_points`. Returns the indices of the chosen candidates.
std::vector<int> RefineTin(const std::vector<Eigen::Vector2d>& ring_points,
                           const std::vector<double>& z, const std::vector<std::vector<int>>& rings,
                           const std::vector<Eigen::Vector3d>& candidates, double tolerance_m,
                           int max_points);

}  // namespace geolift::lift
