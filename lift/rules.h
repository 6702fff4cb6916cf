// Lifting rules: which features are lifted how. A YAML file (geolift lift --rules FILE); the
// built-in default applies when none is given (geolift lift --print-default-rules prints it).
#pragma once

#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace geolift::lift {

// One way to get a height; a rule lists several and the first that gives a value wins.
struct HeightSource {
  enum class Kind {
    kHeightField,   // the feature's height_m (ingest --height-field)
    kAttribute,     // a numeric attribute, with a unit
    kLevels,        // a levels attribute times level_height_m
    kPoints,        // a percentile of the points inside the polygon (grown by buffer_m)
    kDefault,       // a fixed value
    kTerrain,       // buildings' base: the ground surfaces around the footprint, vertex by vertex
    kRoofPoints,    // a percentile of the points inside a footprint, where they cover its roof
    kFacadeTop,     // the upper envelope of the facade points along a footprint's edges
    kGroundAround,  // a percentile of the points in a ring around the polygon (outside it)
    kInterpolated,  // the ground points interpolated (inverse distance) at the polygon's vertices
  };
  Kind kind = Kind::kDefault;
  std::string attribute;        // kAttribute, kLevels
  double unit_m = 1.0;          // kAttribute: metres per unit of the attribute
  double level_height_m = 3.0;  // kLevels
  // The point kinds (kPoints, kRoofPoints, kFacadeTop, kGroundAround, kInterpolated):
  double percentile = 50.0;  // of the points' heights (kFacadeTop: of the bins' tops)
  double buffer_m = 0.0;     // kPoints: grow the polygon by this much; kGroundAround: the ring
  int min_points = 5;        // fewer points give no value
  std::vector<int> classes;  // LAS classes to use among classified points (empty: all)
  // Which points: classified (lidar, by `classes`), unclassified (SfM), or both.
  enum class Cloud { kAny, kClassified, kUnclassified } cloud = Cloud::kAny;
  // Unclassified points inside a building footprint or within this of one are left out (0: none
  // are): facade points of ground-level SfM, which must not lift the ground.
  double away_from_buildings_m = 0.0;
  double cell_m = 1.0;            // kRoofPoints: coverage cells
  double min_coverage = 0.5;      // kRoofPoints: share of the cells inside that see the roof
  double max_cell_range_m = 2.0;  // kRoofPoints: a cell's points span at most this (roof, not wall)
  double min_height_m = 2.0;      // kRoofPoints: only points this far above the base estimate
  double edge_m = 1.0;            // kFacadeTop: points within this of the footprint's edges
  double bin_m = 2.0;             // kFacadeTop: bins of about this length along each edge
  int min_bin_points = 3;         // kFacadeTop: a bin with fewer points gives no top
  int min_bins = 3;               // kFacadeTop: fewer bins with a top give no value
  double max_distance_m = 100.0;  // kInterpolated: ground cells farther than this are not used
  double value_m = 0.0;           // kDefault
};

struct Match {
  std::vector<std::string> labels;                             // any of (empty: any)
  std::vector<std::string> layers;                             // any of (empty: any)
  std::map<std::string, std::vector<std::string>> attributes;  // each attribute one of its values
};

enum class LiftKind { kBuilding, kGround, kStairs, kSkip };
enum class SurfaceMode {
  kFlat,      // one height
  kTilted,    // a robust plane through the points (ramps)
  kVertices,  // each vertex at the points around it (radius vertex_radius_m)
  kTin,  // kVertices plus interior points where the surface departs by more than tin_tolerance_m
};

struct Rule {
  std::string name;
  Match match;
  LiftKind kind = LiftKind::kGround;
  // Buildings: the roof (relative to the base unless from points) and the base.
  std::vector<HeightSource> roof;
  std::vector<HeightSource> base;
  // Ground and stairs: the surface height (absolute).
  std::vector<HeightSource> height;
  SurfaceMode surface = SurfaceMode::kFlat;
  double vertex_radius_m = 1.0;
  double tin_tolerance_m = 0.1;
  int max_tin_points = 5000;
  // A TIN's interior point is the median of the points of a 2 m cell, of at least this many: a
  // lone point of a sparse, noisy cloud is no evidence of a bump.
  int tin_min_points = 3;
  // Joined to its neighbours (ground-level); false for bridges and other elevated surfaces.
  bool stitch = true;
  double rise_m = 0.17;  // stairs: the height of one step
  double min_building_height_m = 1.0;
};

struct Rules {
  std::vector<Rule> rules;
  double stitch_threshold_m = 0.5;
  double terrain_default_m = 0.0;
  // Overlaps (lift/overlay.h): where stitched features overlap, the place is lifted once, by the
  // feature whose label comes first here (labels not listed come after), then the layer ingested
  // first, then the lower feature id. Slivers and gaps narrower than overlap_tolerance_m close.
  bool resolve_overlaps = true;
  std::vector<std::string> overlap_priority = {"building", "water", "pavement", "plants",
                                               "unknown"};
  double overlap_tolerance_m = 0.05;
  std::vector<std::string> point_sources;  // empty: every usable reconstruction
  std::string source;                      // where the rules came from, for messages

  // The names of the feature attributes the rules read: those they match and those their heights
  // come from (attribute, levels).
  std::set<std::string> AttributeNames() const;
  // The first rule that matches, or nullptr.
  const Rule* Find(const std::string& label, const std::string& layer,
                   const std::map<std::string, std::string>& attributes) const;
};

// Parses rules; errors name `where`, the line and the reason (unknown keys are errors).
Rules ParseRules(const std::string& yaml, const std::string& where);
Rules LoadRules(const std::string& path);
const std::string& DefaultRulesYaml();
Rules DefaultRules();

const char* LiftKindName(LiftKind kind);
const char* SurfaceModeName(SurfaceMode mode);

}  // namespace geolift::lift
