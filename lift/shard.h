// A sharded lift (issue 17): the map cut into the tiles of a regular grid in the project's local
// frame, each tile lifted on its own (a unit of a `lift` job, jobs/lift_jobs.h) so that every mesh
// it stores is byte for byte the mesh a one-process lift of the whole map makes.
//
// A tile OWNS the features whose bounding-box centre lies in it (floor(centre / tile_m), computed
// from the same numbers by every worker), and lifts them together with a HALO: the features and
// points the passes read for them. Which those are, pass by pass (docs/jobs.md, "Sharded lift"):
// - overlay: a feature is snapped onto the boundaries of higher features within the overlap
//   tolerance and cut by the higher ones overlapping it, as those were snapped in turn: features
//   whose boxes come within `adjacency_m` of it, and theirs (overlay_hops rings);
// - partition: vertices within 1 mm, and the vertices lying on its edges (adjacent features);
// - heights: the points inside it (grown by the sources' buffers), around its vertices, along its
//   edges, and the ground cells within the interpolated sources' max_distance_m: `point_reach_m`
//   from its box; unclassified points near buildings are left out, which needs the buildings
//   within away_from_buildings_m of those points (`mask_reach_m`);
// - stitching, walls, stairs: the pre-stitch heights of the faces that share its vertices, and
//   for the buildings' floors and the stairs' plans those of their neighbours: two rings of
//   adjacent features whose heights must be right (stitch_hops);
// - weld: vertices within 2 mm of its own, in adjacent features' meshes.
// So: the owned features, `stitch_hops` rings of adjacent features whose heights must be exact, the
// points within `point_reach_m` of all of those, the features near those points (for the building
// mask), and `overlay_hops` more rings so that all of these are cut and snapped exactly.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <compare>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "lift/rules.h"
#include "sql/connection.h"

namespace geolift::lift {

// A feature's 2D bounding box in the local frame (CRS minus the project origin).
struct FeatureBox {
  int64_t id = 0;
  Eigen::AlignedBox2d box;
};

// Every feature with a geometry, in id order.
std::vector<FeatureBox> LoadFeatureBoxes(sql::Connection& conn, const Eigen::Vector3d& origin);

struct TileKey {
  int64_t i = 0, j = 0;
  auto operator<=>(const TileKey&) const = default;
};

// The tile that owns a feature: the one holding its box's centre.
TileKey OwnerTile(const Eigen::AlignedBox2d& box, double tile_m);

// The tiles that own at least one feature, sorted.
std::vector<TileKey> OccupiedTiles(const std::vector<FeatureBox>& boxes, double tile_m);

struct HaloOptions {
  double adjacency_m = 0.06;  // boxes this close are neighbours (overlap tolerance and more)
  int stitch_hops = 2;        // rings of neighbours whose heights must be exact
  int overlay_hops = 2;       // rings more whose geometry snaps and cuts those
  double point_reach_m = 0;   // points this far from a feature's box are read for it
  double mask_reach_m = 0;    // features this far from those points mask them (0: no mask)
  void Check() const;
};

// The halo the rules need (their point sources' reach and building masks, the overlap tolerance);
// `unclassified_points`: whether the cloud has any (only those are masked near buildings).
HaloOptions HaloFor(const Rules& rules, bool unclassified_points);

// What one tile lifts.
struct TilePlan {
  std::vector<int64_t> owned;                       // sorted ids
  std::vector<int64_t> lifted;                      // sorted ids, owned among them
  std::array<double, 4> points_box = {0, 0, 0, 0};  // local frame: min x, min y, max x, max y
};

// The features' boxes in a grid, for the halos of many tiles.
class FeatureBoxIndex {
 public:
  explicit FeatureBoxIndex(std::vector<FeatureBox> boxes, double cell_m = 64);
  const std::vector<FeatureBox>& boxes() const { return boxes_; }
  // The indices (into boxes()) of the boxes that meet `query`, sorted.
  std::vector<int> Meeting(const Eigen::AlignedBox2d& query) const;
  TilePlan PlanTile(TileKey tile, double tile_m, const HaloOptions& options) const;

 private:
  int64_t CellOf(double v) const { return static_cast<int64_t>(std::floor(v / cell_m_)); }
  static int64_t Key(int64_t x, int64_t y) { return (x << 32) ^ (y & 0xffffffff); }
  // `set` grown by `hops` rings of boxes within `margin_m` (flags per box; returns the members).
  void Grow(std::vector<char>& in, std::vector<int>& members, int hops, double margin_m) const;
  std::vector<FeatureBox> boxes_;
  double cell_m_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
};

}  // namespace geolift::lift
