// Lift pass 3, heights: each feature's heights by its rule's sources (a building's roof and base,
// a ground surface's height), overrides winning, and each face's heights before stitching: per
// partition vertex (flat, a plane through the points, or the points around each vertex) and the
// interior points of TIN surfaces.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <tuple>
#include <unordered_map>
#include <vector>

#include "lift/assign_rules.h"
#include "lift/lifter.h"
#include "lift/partition.h"
#include "lift/point_sources.h"
#include "lift/points.h"

namespace geolift::lift {

// What one height source gave.
struct Height {
  double value_m = 0;
  std::string source;                  // for the report and meshes.height_source
  std::optional<int64_t> points;       // how many points it came from
  bool relative = false;               // to the base (building attribute heights)
  const HeightSource* from = nullptr;  // the source that gave it
};

// What the point sources of one lift share: the grid, the masks of the points near building
// footprints (made up front, for every away_from_buildings_m the rules name, where the cloud has
// unclassified points) and the interpolated ground models (each made when first asked for).
class SourceContext {
 public:
  // `buildings`: the footprints of the lifted buildings (outlive the context).
  SourceContext(const PointGrid& grid, const Rules& rules, const RuleOf& rule_of,
                const std::vector<const PolygonRings*>& buildings);
  const PointGrid& grid() const { return grid_; }
  PointFilter Filter(const HeightSource& s) const;
  // The ground model of a kInterpolated source; thread-safe.
  const GroundModel& Ground(const HeightSource& s) const;

 private:
  using GroundKey = std::tuple<double, std::vector<int>, int, double>;
  static GroundKey KeyOf(const HeightSource& s);
  struct LazyGround {
    std::once_flag once;
    std::unique_ptr<GroundModel> model;
  };
  const PointGrid& grid_;
  std::map<double, std::vector<char>> near_buildings_;  // by distance
  mutable std::map<GroundKey, LazyGround> ground_;      // keys made up front
};

// The first of `sources` that gives a height for feature f with polygons `rings`; nullopt if
// none does (kTerrain gives none here: the stitching pass resolves it). `ground_m`: the ground's
// height there where known (a building's base, for its roof points).
std::optional<Height> Evaluate(const std::vector<HeightSource>& sources, const LiftFeature& f,
                               const PolygonRings& rings, const SourceContext& context,
                               std::optional<double> ground_m = std::nullopt);

// A robust plane z = a x + b y + c through the points `idx` of the cloud: RANSAC on triples, then
// least squares on the inliers within band_m. nullopt with too few points.
std::optional<Eigen::Vector3d> RobustPlane(const PointCloud& cloud, const std::vector<int>& idx,
                                           double band_m);

struct FeatureHeights {
  bool terrain_base = false;                // the floor follows the ground around the footprint
  double base_m = 0;                        // buildings: the base; ground: the surface height
  double roof_m = 0;                        // buildings
  std::optional<double> relative_height_m;  // a roof given above the base (attributes, overrides)
  std::string source;
  std::optional<int64_t> points;
  const HeightSource* from = nullptr;  // the source of base_m (ground) / roof_m (buildings)
};

struct FaceHeights {
  std::unordered_map<int, double> height;  // per partition vertex, before stitching
  double flat_m = 0;                     // a representative height (ground) / the base (buildings)
  std::optional<Eigen::Vector3d> plane;  // tilted and stairs: z = a x + b y + c
  std::vector<Eigen::Vector3d> tin_points;  // interior points of tin surfaces
  bool terrain_base = false;                // buildings: the floor follows the ground around it
};

struct Heights {
  std::vector<FeatureHeights> features;  // by feature index
  std::vector<FaceHeights> faces;        // by face index
};

// The heights of every lifted feature and face; counts the sources into report.height_sources
// and reports roofs raised to min_building_height_m.
Heights LiftHeights(const LiftInput& input, const Rules& rules, const RuleOf& rule_of,
                    const PartitionedMap& map, const PointGrid& grid, LiftReport& report);

}  // namespace geolift::lift
