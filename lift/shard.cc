#include "lift/shard.h"

#include <algorithm>

#include "core/error.h"
#include "lift/lifter.h"
#include "lift/partition.h"
#include "lift/weld.h"

namespace geolift::lift {

std::vector<FeatureBox> LoadFeatureBoxes(sql::Connection& conn, const Eigen::Vector3d& origin) {
  const sql::Result r = conn.Exec(
      "SELECT id, ST_XMin(geom), ST_YMin(geom), ST_XMax(geom), ST_YMax(geom) FROM features "
      "WHERE geom IS NOT NULL AND NOT ST_IsEmpty(geom) ORDER BY id");
  std::vector<FeatureBox> boxes(static_cast<size_t>(r.Rows()));
  for (int i = 0; i < r.Rows(); ++i) {
    boxes[i].id = r.Int(i, 0);
    boxes[i].box = Eigen::AlignedBox2d(
        Eigen::Vector2d(r.Double(i, 1) - origin.x(), r.Double(i, 2) - origin.y()),
        Eigen::Vector2d(r.Double(i, 3) - origin.x(), r.Double(i, 4) - origin.y()));
  }
  return boxes;
}

TileKey OwnerTile(const Eigen::AlignedBox2d& box, double tile_m) {
  const Eigen::Vector2d centre = 0.5 * (box.min() + box.max());
  return {static_cast<int64_t>(std::floor(centre.x() / tile_m)),
          static_cast<int64_t>(std::floor(centre.y() / tile_m))};
}

std::vector<TileKey> OccupiedTiles(const std::vector<FeatureBox>& boxes, double tile_m) {
  std::vector<TileKey> tiles;
  tiles.reserve(boxes.size());
  for (const FeatureBox& b : boxes) tiles.push_back(OwnerTile(b.box, tile_m));
  std::sort(tiles.begin(), tiles.end());
  tiles.erase(std::unique(tiles.begin(), tiles.end()), tiles.end());
  return tiles;
}

void HaloOptions::Check() const {
  if (!(adjacency_m >= 0) || !(point_reach_m >= 0) || !(mask_reach_m >= 0))
    FailUsage("the halo's distances must be 0 or more metres");
  if (stitch_hops < 0 || overlay_hops < 0) FailUsage("the halo's rings must be 0 or more");
}

HaloOptions HaloFor(const Rules& rules, bool unclassified_points) {
  HaloOptions o;
  // Vertices a pass relates (overlay snapping, partition snapping and noding, the weld) are never
  // farther apart than the overlap tolerance; a centimetre more absorbs the boxes' rounding.
  o.adjacency_m = std::max({rules.overlap_tolerance_m, kSnapM, kWeldToleranceM}) + 0.01;
  double reach = 0, away = 0;
  for (const Rule& rule : rules.rules) {
    reach = std::max(reach, rule.vertex_radius_m);
    for (const auto* list : {&rule.roof, &rule.base, &rule.height}) {
      for (const HeightSource& s : *list) {
        using K = HeightSource::Kind;
        if (s.kind == K::kPoints || s.kind == K::kGroundAround) reach = std::max(reach, s.buffer_m);
        if (s.kind == K::kFacadeTop) reach = std::max(reach, s.edge_m);
        // A ground cell counts by its points' mean: its points lie up to a cell's diagonal
        // farther.
        if (s.kind == K::kInterpolated)
          reach = std::max(reach, s.max_distance_m + 2 * kPointGridCellM);
        if (s.cloud != HeightSource::Cloud::kClassified)
          away = std::max(away, s.away_from_buildings_m);
      }
    }
  }
  o.point_reach_m = reach + 1.0;  // and a metre more for the rounding of boxes and cells
  o.mask_reach_m = unclassified_points && away > 0 ? away + o.adjacency_m : 0;
  return o;
}

FeatureBoxIndex::FeatureBoxIndex(std::vector<FeatureBox> boxes, double cell_m)
    : boxes_(std::move(boxes)), cell_m_(cell_m) {
  for (size_t k = 0; k < boxes_.size(); ++k) {
    const Eigen::AlignedBox2d& b = boxes_[k].box;
    for (int64_t x = CellOf(b.min().x()); x <= CellOf(b.max().x()); ++x) {
      for (int64_t y = CellOf(b.min().y()); y <= CellOf(b.max().y()); ++y)
        cells_[Key(x, y)].push_back(static_cast<int>(k));
    }
  }
}

std::vector<int> FeatureBoxIndex::Meeting(const Eigen::AlignedBox2d& query) const {
  std::vector<int> out;
  for (int64_t x = CellOf(query.min().x()); x <= CellOf(query.max().x()); ++x) {
    for (int64_t y = CellOf(query.min().y()); y <= CellOf(query.max().y()); ++y) {
      const auto it = cells_.find(Key(x, y));
      if (it == cells_.end()) continue;
      for (int k : it->second) {
        if (boxes_[static_cast<size_t>(k)].box.intersects(query)) out.push_back(k);
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void FeatureBoxIndex::Grow(std::vector<char>& in, std::vector<int>& members, int hops,
                           double margin_m) const {
  std::vector<int> frontier = members;
  for (int hop = 0; hop < hops && !frontier.empty(); ++hop) {
    std::vector<int> next;
    for (int k : frontier) {
      Eigen::AlignedBox2d grown = boxes_[static_cast<size_t>(k)].box;
      grown.min().array() -= margin_m;
      grown.max().array() += margin_m;
      for (int c : Meeting(grown)) {
        if (in[static_cast<size_t>(c)]) continue;
        in[static_cast<size_t>(c)] = 1;
        next.push_back(c);
      }
    }
    members.insert(members.end(), next.begin(), next.end());
    frontier = std::move(next);
  }
}

TilePlan FeatureBoxIndex::PlanTile(TileKey tile, double tile_m, const HaloOptions& options) const {
  options.Check();
  TilePlan plan;
  std::vector<char> in(boxes_.size(), 0);
  std::vector<int> members;
  const Eigen::AlignedBox2d tile_box(Eigen::Vector2d(tile.i * tile_m, tile.j * tile_m),
                                     Eigen::Vector2d((tile.i + 1) * tile_m, (tile.j + 1) * tile_m));
  for (int k : Meeting(tile_box)) {
    if (OwnerTile(boxes_[static_cast<size_t>(k)].box, tile_m) != tile) continue;
    in[static_cast<size_t>(k)] = 1;
    members.push_back(k);
    plan.owned.push_back(boxes_[static_cast<size_t>(k)].id);
  }
  // The features whose heights must be exact, and the points those read.
  Grow(in, members, options.stitch_hops, options.adjacency_m);
  Eigen::AlignedBox2d points;
  for (int k : members) points.extend(boxes_[static_cast<size_t>(k)].box);
  points.min().array() -= options.point_reach_m;
  points.max().array() += options.point_reach_m;
  plan.points_box = {points.min().x(), points.min().y(), points.max().x(), points.max().y()};
  // The features that mask those points (buildings among them: the rules tell which later).
  if (options.mask_reach_m > 0 && !members.empty()) {
    Eigen::AlignedBox2d mask = points;
    mask.min().array() -= options.mask_reach_m;
    mask.max().array() += options.mask_reach_m;
    for (int k : Meeting(mask)) {
      if (in[static_cast<size_t>(k)]) continue;
      in[static_cast<size_t>(k)] = 1;
      members.push_back(k);
    }
  }
  // ... and the features that snap and cut all of these.
  Grow(in, members, options.overlay_hops, options.adjacency_m);
  for (int k : members) plan.lifted.push_back(boxes_[static_cast<size_t>(k)].id);
  std::sort(plan.owned.begin(), plan.owned.end());
  std::sort(plan.lifted.begin(), plan.lifted.end());
  return plan;
}

}  // namespace geolift::lift
