#include "resect/plausibility.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace geolift::resect {

void GisCheckOptions::Check() const {
  if (!(max_height_m > 0) || !std::isfinite(max_height_m))
    FailUsage("--max-height-m must be a positive number of metres");
  if (!(max_tilt_deg > 0 && max_tilt_deg <= 180)) FailUsage("--max-tilt-deg must be in (0, 180]");
  if (!(ground_tolerance_m >= 0) || !std::isfinite(ground_tolerance_m))
    FailUsage("the ground tolerance must be 0 or more metres");
}

const char* PoseVerdictName(PoseVerdict verdict) {
  switch (verdict) {
    case PoseVerdict::kPlausible:
      return "plausible";
    case PoseVerdict::kBelowGround:
      return "below_ground";
    case PoseVerdict::kInsideBuilding:
      return "inside_building";
    case PoseVerdict::kTooHigh:
      return "too_high";
    case PoseVerdict::kTilted:
      return "tilted";
  }
  return "?";
}

GisCheck CheckPoseAgainstMap(const query::RayScene& scene, const Rigid3d& cam_from_local,
                             const std::set<int>& building_labels, const GisCheckOptions& options) {
  GisCheck check;
  const Eigen::Vector3d centre = cam_from_local.Origin();
  // The camera's "down" (image +y) in the world, against the world's down.
  const Eigen::Vector3d down = cam_from_local.rotation.conjugate() * Eigen::Vector3d::UnitY();
  check.tilt_deg =
      std::acos(std::clamp(-down.normalized().z(), -1.0, 1.0)) * 180.0 / 3.14159265358979323846;

  // Down from high above, then again from just above what that found: a float ray's distance is
  // as precise as its length allows (1 km: 0.1 mm; 1 m: sub-micrometre).
  constexpr double kAbove_m = 1000;
  auto top =
      scene.Cast(centre + Eigen::Vector3d(0, 0, kAbove_m), -Eigen::Vector3d::UnitZ(), 2 * kAbove_m);
  double start_z = centre.z() + kAbove_m;
  if (top) {
    const double near_z = start_z - top->distance_m + 1.0;
    if (auto close = scene.Cast({centre.x(), centre.y(), near_z}, -Eigen::Vector3d::UnitZ(), 2.0)) {
      top = close;
      start_z = near_z;
    }
  }
  if (top) {
    const double surface = start_z - top->distance_m;
    check.surface_height_m = surface;
    check.surface_label = top->label_id;
    check.height_above_surface_m = centre.z() - surface;
    const bool building = building_labels.count(top->label_id) > 0;
    if (building && centre.z() < surface - options.ground_tolerance_m) {
      check.verdict = PoseVerdict::kInsideBuilding;
      check.reason = fmt::format("{:.1f} m under the roof of feature {}", surface - centre.z(),
                                 top->feature_id);
      return check;
    }
    if (!building && centre.z() < surface - options.ground_tolerance_m) {
      check.verdict = PoseVerdict::kBelowGround;
      check.reason = fmt::format("{:.1f} m below the surface of feature {}", surface - centre.z(),
                                 top->feature_id);
      return check;
    }
    if (check.height_above_surface_m > options.max_height_m) {
      check.verdict = PoseVerdict::kTooHigh;
      check.reason = fmt::format("{:.1f} m above the surface under it (at most {:.1f})",
                                 check.height_above_surface_m, options.max_height_m);
      return check;
    }
  }
  if (check.tilt_deg > options.max_tilt_deg) {
    check.verdict = PoseVerdict::kTilted;
    check.reason = fmt::format("tilted {:.0f} deg from level (at most {:.0f})", check.tilt_deg,
                               options.max_tilt_deg);
    return check;
  }
  check.reason = top ? fmt::format("{:.1f} m above the surface, tilted {:.0f} deg",
                                   check.height_above_surface_m, check.tilt_deg)
                     : "no map under the camera: only its tilt was tested";
  return check;
}

}  // namespace geolift::resect
