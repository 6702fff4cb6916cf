// The lifter: map features (2D polygons with labels and attributes) and points become one 3D mesh
// per feature, by the rules: LoD1 building solids, ground surfaces stitched into a crack-free sheet
// (vertical walls where neighbours' heights jump), stairs. Pure computation; lift_db.h feeds it
// from the database and stores what it makes.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "lift/model.h"
#include "lift/rules.h"

namespace geolift::lift {

// Rings of one polygon: the exterior first, then holes; open (first vertex not repeated).
using Ring = std::vector<Eigen::Vector2d>;
using PolygonRings = std::vector<Ring>;

struct LiftFeature {
  int64_t id = 0;
  std::string source_id;
  std::string layer;
  std::string label;
  // The attributes the lift may read (from the database: only those the rules name,
  // Rules::AttributeNames; the meshes carry these, the exports read all from the database).
  nlohmann::json attributes = nlohmann::json::object();
  std::optional<double> height_m;   // ingest --height-field
  std::vector<PolygonRings> parts;  // local frame
};

// A manual correction (geolift lift set): wins over every rule.
struct LiftOverride {
  std::optional<double> height_m;   // buildings: roof above the base; ground: the surface height
  std::optional<double> base_m;     // buildings: the base (absolute)
  std::optional<std::string> rule;  // lift with this rule instead
};

// Points in the local frame; class -1 for unclassified (SfM) points.
struct PointCloud {
  std::vector<Eigen::Vector3d> xyz;
  std::vector<int16_t> classification;
};

// The lattice of the lift's point grid (lift/points.h, cells of kPointGridCellM from `origin`, nx
// by ny): the whole cloud's. A lift of part of the map (a tile of a sharded lift, with part of the
// cloud) gives its grid the whole cloud's frame, so that every point falls into the cell it falls
// into in the one-process lift, and the cells are visited in the same order.
inline constexpr double kPointGridCellM = 2.0;
struct PointGridFrame {
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();
  int nx = 0, ny = 0;
};

struct LiftInput {
  std::vector<LiftFeature> features;
  PointCloud points;
  std::map<int64_t, LiftOverride> overrides;  // by feature id
  // Part of a larger lift (a tile's features and points): the whole cloud's grid frame, and the
  // overlay rank of every layer (lift/overlay.h: by the first feature id that names it in the whole
  // map). Empty: these come from this input, as for the whole map.
  std::optional<PointGridFrame> point_frame;
  std::map<std::string, int> layer_rank;
};

// What resolving overlaps changed (lift/overlay.h).
struct OverlayReport {
  int64_t features_cut = 0;      // features that lost area to higher ones (or were snapped)
  int64_t features_covered = 0;  // features left with no area: lifted nowhere
  // By rule name: the area the rule's features lost to higher ones (square metres) and gained by
  // closing gaps.
  std::map<std::string, double> area_lost_m2;
  std::map<std::string, double> area_gained_m2;
};

struct LiftReport {
  std::map<std::string, int64_t> features_per_rule;
  std::map<std::string, int64_t> height_sources;  // "points p50", "default", "override", ...
  int64_t features = 0;
  int64_t not_matched = 0;  // no rule matched
  int64_t skipped = 0;      // a rule said skip
  int64_t buildings = 0;
  int64_t closed_solids = 0;
  int64_t open_solids = 0;
  int64_t crack_edges = 0;
  int64_t walls = 0;        // wall triangles closing height jumps between ground surfaces
  int64_t stairs = 0;       // stairs lifted with steps
  int64_t stair_steps = 0;  // their treads, in all
  int64_t triangles = 0;
  OverlayReport overlaps;
  std::vector<std::string> problems;  // per-feature issues that did not stop the lift
};

// Lifts every feature a rule matches. The origin of the local frame is the caller's (the
// project's). LiftMeshes, then CheckModel.
LiftedModel Lift(const LiftInput& input, const Rules& rules, LiftReport& report);

// The lift without the checks of its result: the meshes, and in `report` everything but
// triangles, buildings, closed_solids, open_solids and crack_edges. `sheet_features` gets the ids
// of the features stitched into the ground sheet (for CheckModel).
// `sink`, when given, receives each mesh once, final, in the order the meshes became final (a
// building's after its last face, the others after the walls), once the pass has welded all of
// them together (lift/weld.h: no edge under 2 mm).
using MeshSink = std::function<void(const FeatureMesh&)>;
LiftedModel LiftMeshes(const LiftInput& input, const Rules& rules, LiftReport& report,
                       std::vector<int64_t>& sheet_features, const MeshSink& sink = {});

// The checks of a lifted model, as a report of its own (triangles, buildings, closed_solids,
// open_solids, crack_edges, and a problem per open solid): every building's solid closed and
// outward (IsClosedOutwardShell); no crack in the ground sheet (the ground meshes of
// `sheet_features`, their walls and the floors of their buildings: boundary edges whose plan view
// another boundary edge shares). Reads the model only: it may run beside the model's storage.
LiftReport CheckModel(const LiftedModel& model, const std::vector<int64_t>& sheet_features);
// Adds the checks to the lift's report.
void AddChecks(const LiftReport& checks, LiftReport& report);

// The closedness check used for the report: after merging vertices equal to the micrometre, no
// degenerate triangle, every undirected edge used by exactly two triangles, in opposite
// directions; and a positive volume.
bool IsClosedOutwardShell(const std::vector<Eigen::Vector3d>& vertices,
                          const std::vector<std::array<int, 3>>& triangles);

}  // namespace geolift::lift
