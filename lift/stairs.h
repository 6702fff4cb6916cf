// Lift pass 5, stairs: treads of rule.rise_m between a stairs face's low and high sides, across the
// direction in which its ring heights (the points' plane, or stitched neighbours) rise; risers
// between treads, and vertical fills between the treads and the face's straight outline so that
// the outline still meets the neighbours exactly. A face that does not rise by half a step stays a
// surface.
#pragma once

#include <optional>
#include <unordered_map>
#include <vector>

#include "lift/heights.h"
#include "lift/mesh_builder.h"
#include "lift/partition.h"
#include "lift/stitching.h"

namespace geolift::lift {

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

// The plan of each face (nullopt for all but stairs faces that get steps). The outline points of
// the steps (where cut lines cross the outline, and where the outline crosses the tread beside it)
// become vertices of the partition, inserted into every face that has the edge (with heights
// interpolated along it, and into `stitched.faces_at`), so that the neighbours meet the stairs
// edge to edge (no T-junctions).
std::vector<std::optional<StairPlan>> PlanStairs(PartitionedMap& map, Heights& heights,
                                                 Stitched& stitched);

// The steps of one stairs face into `b`; false (and nothing counted) where they cannot be made:
// the face is then lifted as a surface.
bool BuildStairs(const Face& face, const StairPlan& plan, const Partition& partition,
                 const std::unordered_map<int, double>& final_height, MeshBuilder& b,
                 LiftReport& report);

}  // namespace geolift::lift
