// The map's veto on a camera pose (the paper's GIS plausibility test): a photo is taken by a
// person standing on the ground, so a pose below the ground, inside a building, high above the
// ground under it, or steeply tilted from level cannot be right, however many inliers it has.
// Tested against the lifted model in memory (query::RayScene): a ray down from above the camera
// finds the top surface under it.
#pragma once

#include <optional>
#include <set>
#include <string>

#include "core/geometry.h"
#include "query/raycaster.h"

namespace geolift::resect {

struct GisCheckOptions {
  double max_height_m = 4.0;        // above the ground under the camera
  double max_tilt_deg = 30.0;       // of the camera's "down" axis from the vertical
  double ground_tolerance_m = 0.5;  // how far below the surface still counts as on it

  void Check() const;
};

enum class PoseVerdict { kPlausible, kBelowGround, kInsideBuilding, kTooHigh, kTilted };
const char* PoseVerdictName(PoseVerdict verdict);  // "plausible", "below_ground", ...

struct GisCheck {
  PoseVerdict verdict = PoseVerdict::kPlausible;
  std::optional<double> surface_height_m;  // of the top surface under the camera (local frame z)
  std::optional<int> surface_label;        // its label id; none off the map
  double height_above_surface_m = 0;
  double tilt_deg = 0;
  std::string reason;  // for a report: "3.2 m under the roof of feature 17"
};

// `building_labels`: the label ids that are buildings (a camera under their top surface is inside).
GisCheck CheckPoseAgainstMap(const query::RayScene& scene, const Rigid3d& cam_from_local,
                             const std::set<int>& building_labels,
                             const GisCheckOptions& options = {});

}  // namespace geolift::resect
