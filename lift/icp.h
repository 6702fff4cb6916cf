// Refining an alignment against the lifted model: robust point-to-plane ICP of a reconstruction's
// points on the model's triangles, estimating a similarity (rotation, translation and scale).
//
// ICP must not align a reconstruction to surfaces that were lifted from its own points: those
// surfaces carry the misalignment they were lifted with, and ICP against them confirms it.
// SelectIcpTargets says which triangles are targets (see there for the rule); RefineByIcp assigns
// every point to its nearest triangle of the whole model and counts only the points whose nearest
// triangle is a target, so that a point on a point-derived surface (a lawn, a roof from the facade
// tops) is left out instead of being pulled onto the nearest target.
#pragma once

#include <Eigen/Core>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.h"
#include "lift/model.h"

namespace geolift::lift {

// ---- Target selection.

// Where a mesh's height came from, judged from meshes.height_source.
enum class HeightOrigin {
  kMeasured,  // "attribute NAME", "height field", "LEVELS x 3 m", "override": from the map or a
              // user
  kDefault,   // "default", "terrain default", "fallback ...": a fixed value from the rules
  kPoints,  // anything else ("points p50", "facade top ...", "ground interpolated ...", ...): read
            // from the points of the lift's point sources. A source this function does not know
            // is taken as read from the points (the safe side: it is not a target then).
};
HeightOrigin HeightOriginOf(const std::string& height_source);

struct IcpTargets {
  // Per mesh of the model (same order), per triangle: 1 for a target, 0 for a triangle left out.
  std::vector<std::vector<double>> weights;
  // Triangles per kind name (SurfaceKindName: ground, roof, wall, floor, riser, tread).
  std::map<std::string, int64_t> used, left_out;
  // Whether the lift read the reconstruction's points (then point-derived surfaces are left out).
  bool lifted_from_recon = true;
};

// The rule, per mesh and triangle kind. `derived` below means: the mesh's height origin is kPoints
// and the lift that made the model read the points of `recon` (it is in `lift_point_sources`, or
// those are not known: nullopt). Heights from other clouds (a lidar survey lifted with
// point_sources that leave `recon` out) are not derived.
//   wall of a building (a solid, or label "building"): target, whatever the height source: the
//     facade's plane is the footprint's edge, from the map; only its vertical extent comes from the
//     heights, and ICP's point-to-plane residual of a facade point does not depend on that extent.
//   roof: target unless derived or from a default (a default roof height is a placeholder, not a
//     measurement). A roof from an attribute sits on the building's base, which may come from the
//     ground around (then from the points): it constrains the scale (height above the ground) but
//     the vertical offset only as far as the base is independent; the refine/re-lift loop makes
//     that harmless (each re-lift moves the base with the points, and the fixed point is where
//     the independent targets agree).
//   ground, tread, riser, and the walls of ground surfaces (which close height jumps between
//     surfaces): target unless derived (defaults included: the terrain is taken to be at the
//     height the rules give it).
//   floor (a building's bottom, facing down): never a target (points do not see it).
IcpTargets SelectIcpTargets(const LiftedModel& model, const std::string& recon,
                            const std::optional<std::vector<std::string>>& lift_point_sources);

// ---- ICP.

struct IcpOptions {
  int max_iterations = 60;
  // Points farther than this from the model are left out; the distance shrinks as the fit
  // converges, to 3 robust standard deviations of the distances, but not below min_distance_m.
  double initial_distance_m = 10.0;
  double min_distance_m = 0.25;
  double huber_m = 0.1;         // residuals beyond this get Huber weights
  double convergence_m = 1e-4;  // stop when no point moves more than this in an iteration
  int min_points = 30;
  // A point whose nearest target is a wall counts only if it lies at least this far above the
  // wall's foot: the ground points at the foot of a facade are nearer the wall than anything
  // else when the ground there is not a target (or is lifted wrong), and would pull the facade
  // onto them.
  double wall_foot_margin_m = 0.5;
  // A point whose nearest target is a roof counts only if it lies at least this far from every
  // wall: the points at the top of a facade are as near the roof's edge as the wall, and would
  // tie the vertical to a roof whose base may come from the points.
  double roof_edge_margin_m = 0.5;

  void Check() const;
};

struct IcpResult {
  Sim3d map_from_sfm;  // refined, x_map in project CRS coordinates
  int iterations = 0;
  bool converged = false;
  int64_t points = 0;          // points given
  int64_t used = 0;            // points near a target in the last iteration
  double median_before_m = 0;  // median distance of the points to the targets, before and after
  double median_after_m = 0;
  // RMS distance of the points within min_distance_m * 4 of the targets, before and after
  double rms_before_m = 0;
  double rms_after_m = 0;
  // The points used in the last iteration per kind of their target triangle.
  std::map<std::string, int64_t> used_per_kind;
  // Whether the targets pinned the vertical offset down (horizontal targets with points on
  // them). When not (walls only), the vertical offset at the ground under the points is kept
  // as the initial alignment had it: see RefineByIcp.
  bool vertical_constrained = false;
};

// `model` in its local frame (vertices + model.origin = CRS coordinates); `weights` per mesh and
// triangle as SelectIcpTargets gives them (0: not a target; the triangle still claims the points
// nearest it); `points_sfm` in the reconstruction's frame; `initial` maps them into the CRS.
//
// Each iteration solves the linearised point-to-plane problem for a small rotation, translation
// and scale about a centre in the ground under the points (the centroid of the points nearest
// ground triangles, at their median height; the used points' centroid when there are none).
// Directions of the similarity that the targets do not constrain (the vertical offset when all
// targets are walls, whose normals are horizontal) are left as they are: the update is the
// least-squares solution of smallest norm (eigen-decomposition of the normal equations scaled to a
// unit diagonal; eigenvalues below 1e-9 of the largest count as zero), so the ground under the
// points stays at the height the initial alignment gave it. Walls of several orientations constrain
// the rotation (tilt included: a tilted facade's points depart from the vertical plane with
// height), the scale and the horizontal translation; only horizontal surfaces with independent
// heights constrain the vertical offset, and only when at least min_points points lie on them.
// Throws Error when too few points come near the targets.
IcpResult RefineByIcp(const LiftedModel& model, const std::vector<std::vector<double>>& weights,
                      const std::vector<Eigen::Vector3d>& points_sfm, const Sim3d& initial,
                      const IcpOptions& options = {});
// Every triangle a target.
IcpResult RefineByIcp(const LiftedModel& model, const std::vector<Eigen::Vector3d>& points_sfm,
                      const Sim3d& initial, const IcpOptions& options = {});

}  // namespace geolift::lift
