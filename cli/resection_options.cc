#include "cli/resection_options.h"

namespace geolift::cli {

resect::ResectionRunOptions ResectionFlags::Resolved() const {
  resect::ResectionRunOptions o = run;
  o.resection.use_gis = !no_gis;
  o.resection.render_check = !no_render_check;
  o.resection.guided_verification = !no_guided;
  o.resection.twin_shifts = !no_twin_shifts;
  o.use_gps = !no_gps;
  o.Check();
  return o;
}

void AddResectionFlags(CLI::App* c, ResectionFlags& f) {
  resect::ResectionRunOptions& o = f.run;
  c->add_option("--reconstruction", o.reconstruction, "The aligned reconstruction to match")
      ->required();
  c->add_option(
      "--camera", o.camera,
      "Intrinsics: a camera file (no pose needed), or a folder of them named by the photos' stems");
  c->add_option("--same-camera", o.same_camera,
                "Intrinsics: those of this reconstruction image's camera");
  c->add_option("--clusters", o.clusters, "Camera clusters (k-means of the centres)")
      ->capture_default_str();
  c->add_option("--max-height-m", o.resection.gis.max_height_m,
                "Refuse a pose higher above the ground than this")
      ->capture_default_str();
  c->add_option("--max-tilt-deg", o.resection.gis.max_tilt_deg,
                "Refuse a pose tilted more than this from level")
      ->capture_default_str();
  c->add_option("--inlier-px", o.resection.pose.max_error_px, "RANSAC inlier threshold")
      ->capture_default_str();
  c->add_option("--min-inliers", o.resection.pose.min_inliers, "Fewer inliers: no pose")
      ->capture_default_str();
  c->add_option("--ratio", o.match.ratio, "Lowe's ratio test")->capture_default_str();
  c->add_option("--repeats", o.match.max_repeats,
                "Where up to N points are equally near a descriptor (repeated facades), keep a "
                "match with each; 1: the ratio test alone")
      ->capture_default_str();
  c->add_option("--max-features", o.features.max_features, "SIFT keypoints per photo at most")
      ->capture_default_str();
  c->add_option("--gps-radius-m", o.resection.prior_radius_m,
                "With EXIF GPS, only clusters within this distance are tried")
      ->capture_default_str();
  c->add_flag("--no-gis", f.no_gis, "No map tests: the pose with most inliers wins");
  c->add_flag("--no-gps", f.no_gps, "Ignore the photos' EXIF GPS");
  c->add_flag("--no-render-check", f.no_render_check,
              "Skip the check of inliers against the rendered model (and the guided matching)");
  c->add_flag("--no-guided", f.no_guided,
              "Choose among plausible poses by inliers, without guided matching");
  c->add_flag("--no-twin-shifts", f.no_twin_shifts,
              "Do not propose the poses a facade period away from each candidate (repeated "
              "facades) for the map to choose among");
  c->add_option("--guided-radius-px", o.resection.guided_radius_px,
                "Guided matching: a point is a candidate within this many pixels of a keypoint")
      ->capture_default_str();
}

}  // namespace geolift::cli
