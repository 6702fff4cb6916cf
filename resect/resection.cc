#include "resect/resection.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "resect/guided_matching.h"

namespace geolift::resect {

void ResectionPoints::Check() const {
  const size_t n = points_local.size();
  if (descriptors.size() != n * kSiftDims)
    Fail("resection: {} points but {} descriptor bytes (want {} each)", n, descriptors.size(),
         kSiftDims);
  if (cameras_of_point.size() != n)
    Fail("resection: {} points but {} camera lists", n, cameras_of_point.size());
  for (const auto& cams : cameras_of_point) {
    for (int c : cams) {
      if (c < 0 || static_cast<size_t>(c) >= camera_centres_local.size())
        Fail("resection: a point names camera {} of {}", c, camera_centres_local.size());
    }
  }
}

void ResectionOptions::Check() const {
  pose.Check();
  gis.Check();
  if (!(max_contradicted_share >= 0 && max_contradicted_share <= 1))
    FailUsage("the contradicted share must be in [0, 1]");
  if (!(behind_wall_margin_m >= 0)) FailUsage("the behind-wall margin must be 0 or more metres");
  if (render_width_px < 16 || render_width_px > 4096)
    FailUsage("the check's render width must be 16..4096 pixels");
  if (!(prior_radius_m > 0)) FailUsage("the prior's radius must be positive");
  if (!(guided_radius_px > 0 && guided_radius_px <= 100))
    FailUsage("the guided match radius must be in (0, 100] pixels");
}

namespace {
ResectionPoints Checked(ResectionPoints points) {
  points.Check();
  return points;
}
}  // namespace

ResectionModel::ResectionModel(ResectionPoints points, int clusters, const MatchOptions& match)
    : points_(Checked(std::move(points))) {
  clusters_ = ClusterCameras(points_.camera_centres_local, clusters);
  points_of_.assign(clusters_.Count(), {});
  for (size_t p = 0; p < points_.points_local.size(); ++p) {
    std::vector<bool> in(clusters_.Count(), false);
    for (int cam : points_.cameras_of_point[p]) in[clusters_.cluster_of_camera[cam]] = true;
    for (int c = 0; c < clusters_.Count(); ++c)
      if (in[c]) points_of_[c].push_back(static_cast<int>(p));
  }
  indexes_.reserve(clusters_.Count());
  for (int c = 0; c < clusters_.Count(); ++c) {
    std::vector<uint8_t> d;
    d.reserve(points_of_[c].size() * kSiftDims);
    for (int p : points_of_[c]) {
      const auto* src = points_.descriptors.data() + static_cast<size_t>(p) * kSiftDims;
      d.insert(d.end(), src, src + kSiftDims);
    }
    indexes_.emplace_back(d, match);
  }
  // Last: FLANN builds its randomised trees from the process's rand(), so an index built before
  // the clusters' would change their trees, and with them the approximate matches.
  repeats_ = RepeatOffsets(points_.points_local, points_.descriptors,
                           DescriptorIndex(points_.descriptors, match));
}

namespace {

// The camera with its image scaled by `s` (focal lengths and principal point; distortion lives in
// normalised coordinates and stays).
Camera Scaled(const Camera& camera, double s) {
  Camera out = camera;
  out.width = std::max(1, static_cast<int>(std::lround(camera.width * s)));
  out.height = std::max(1, static_cast<int>(std::lround(camera.height * s)));
  const size_t scaled_params =
      camera.model == CameraModel::kPinhole || camera.model == CameraModel::kOpenCv ? 4 : 3;
  for (size_t i = 0; i < scaled_params && i < out.params.size(); ++i) out.params[i] *= s;
  return out;
}

// The model's depth and labels rendered into a pose, at render_width_px across.
struct RenderedView {
  query::ContextMaps maps;
  double scale = 1.0;  // of the photo's pixels
  ModelView View() const { return {&maps, scale}; }
};

RenderedView RenderAtPose(const query::RayScene& scene, const Camera& camera,
                          const Rigid3d& cam_from_local, const ResectionOptions& options,
                          const query::RenderOptions& render) {
  RenderedView view;
  view.scale = std::min(1.0, options.render_width_px / static_cast<double>(camera.width));
  const query::PixelRays rays(Scaled(camera, view.scale));
  scene.Render(rays, cam_from_local, view.maps, render);
  return view;
}

// The share of the inliers that the model hides (further than the rendered surface along their
// pixel's ray by the margin, behind a building) and the share of all keypoints that fall where the
// model shows sky.
struct Contradiction {
  double hidden_inliers = 0;
  double keypoints_in_sky = 0;
};

Contradiction RenderCheck(const ModelView& view, const Rigid3d& cam_from_local,
                          const PhotoFeatures& photo,
                          const std::vector<Eigen::Vector3d>& inlier_points,
                          const std::vector<Eigen::Vector2d>& inlier_pixels, uint8_t sky_label,
                          const ResectionOptions& options) {
  Contradiction c;
  int hidden = 0;
  for (size_t i = 0; i < inlier_points.size(); ++i) {
    const double z = (cam_from_local * inlier_points[i]).z();
    hidden += view.Hides(inlier_pixels[i], z, options.behind_wall_margin_m);
  }
  int in_sky = 0;
  for (const auto& kp : photo.keypoints_px) {
    const auto at = view.PixelOf(kp);
    in_sky += at && !std::isfinite(view.maps->depth_m[*at]) && view.maps->labels[*at] == sky_label;
  }
  if (!inlier_points.empty()) c.hidden_inliers = hidden / static_cast<double>(inlier_points.size());
  if (!photo.keypoints_px.empty())
    c.keypoints_in_sky = in_sky / static_cast<double>(photo.keypoints_px.size());
  return c;
}

// The candidate's score: its guided matches, at its pose, to the points the model lets it see.
// (Re-estimating the pose from them as well was tried: the median error fell by a fifth, but one
// photo of thirty went from 0.06 m to 0.35 m off, so the pose stays RANSAC's.)
void VerifyByGuidedMatching(const ResectionModel& model, const Camera& camera,
                            const PhotoFeatures& photo, const ResectionOptions& options,
                            const RenderedView& view, ClusterCandidate& cand) {
  GuidedMatchOptions guided;
  guided.radius_px = options.guided_radius_px;
  guided.hidden_margin_m = options.behind_wall_margin_m;
  const GuidedMatches g =
      MatchGuided(model.points(), camera, cand.cam_from_local, photo, view.View(), guided);
  cand.verified_matches = static_cast<int>(g.points.size());
}

// A candidate with the correspondences of its inliers (photo keypoint, model point).
struct Hypothesis {
  ClusterCandidate cand;
  std::vector<int> inlier_keypoints;
  std::vector<int> inlier_points;
  std::vector<Eigen::Vector2d> inlier_pixels;
  std::vector<Eigen::Vector3d> inlier_xyz;
};

// Matches against cluster c and the pose from them.
Hypothesis PoseFromCluster(const ResectionModel& model, int c, const Camera& camera,
                           const PhotoFeatures& photo, const ResectionOptions& options) {
  Hypothesis h;
  ClusterCandidate& cand = h.cand;
  cand.cluster = c;
  const std::vector<DescriptorMatch> matches = model.IndexOf(c).Match(photo.descriptors);
  cand.matches = static_cast<int>(matches.size());
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  for (const DescriptorMatch& m : matches) {
    pixels.push_back(photo.keypoints_px[m.query]);
    points.push_back(model.points().points_local[model.PointsOf(c)[m.point]]);
  }
  const AbsolutePoseResult pose = EstimateAbsolutePose(camera, pixels, points, options.pose);
  if (!pose.found) {
    cand.verdict = "no pose";
    cand.reason = fmt::format("{} matches, fewer than {} agree on a pose", cand.matches,
                              options.pose.min_inliers);
    return h;
  }
  cand.pose_found = true;
  cand.inliers = static_cast<int>(pose.inliers.size());
  cand.mean_error_px = pose.mean_error_px;
  cand.cam_from_local = pose.cam_from_world;
  cand.verdict = "plausible";
  for (int i : pose.inliers) {
    h.inlier_keypoints.push_back(matches[i].query);
    h.inlier_points.push_back(model.PointsOf(c)[matches[i].point]);
    h.inlier_pixels.push_back(pixels[i]);
    h.inlier_xyz.push_back(points[i]);
  }
  return h;
}

// The map's tests on a candidate with a pose: plausibility, the render check, guided matching.
void Judge(const ResectionModel& model, const Camera& camera, const PhotoFeatures& photo,
           const query::RayScene& scene, const std::set<int>& building_labels,
           const ResectionOptions& options, const Hypothesis& h, ClusterCandidate& cand) {
  cand.gis = CheckPoseAgainstMap(scene, cand.cam_from_local, building_labels, options.gis);
  if (cand.gis->verdict != PoseVerdict::kPlausible) {
    cand.verdict = PoseVerdictName(cand.gis->verdict);
    cand.reason = cand.gis->reason;
    return;
  }
  cand.verdict = "plausible";
  if (options.render_check) {
    query::RenderOptions render;
    render.range = render.normals = render.feature_ids = false;
    render.parallel = false;  // photos are resectioned in parallel already
    const RenderedView view = RenderAtPose(scene, camera, cand.cam_from_local, options, render);
    const Contradiction k = RenderCheck(view.View(), cand.cam_from_local, photo, h.inlier_xyz,
                                        h.inlier_pixels, render.sky_label, options);
    cand.contradicted_share = std::max(k.hidden_inliers, k.keypoints_in_sky / 2);
    if (k.hidden_inliers > options.max_contradicted_share ||
        k.keypoints_in_sky > 2 * options.max_contradicted_share) {
      cand.verdict = "contradicted by the model";
      cand.reason = fmt::format(
          "{:.0f}% of its inliers lie behind the model's walls, {:.0f}% of the photo's keypoints "
          "in its sky",
          100 * k.hidden_inliers, 100 * k.keypoints_in_sky);
      return;
    }
    if (options.guided_verification)
      VerifyByGuidedMatching(model, camera, photo, options, view, cand);
  }
  cand.reason = cand.gis->reason;
}

// The candidate moved by `d` as a whole, its inliers with it: the twin a repeat offset away is
// assumed to have the same points where the offset puts them, and the map and guided matching at
// the moved pose judge the assumption.
Hypothesis Translated(const Hypothesis& h, const Eigen::Vector3d& d) {
  Hypothesis s;
  s.cand.cluster = h.cand.cluster;
  s.cand.matches = h.cand.matches;
  s.cand.pose_found = true;
  s.cand.inliers = h.cand.inliers;
  s.cand.mean_error_px = h.cand.mean_error_px;
  s.cand.cam_from_local = h.cand.cam_from_local;
  s.cand.cam_from_local.translation -= h.cand.cam_from_local.rotation * d;
  s.cand.twin_shift_local = d;
  s.inlier_pixels = h.inlier_pixels;
  for (const Eigen::Vector3d& x : h.inlier_xyz) s.inlier_xyz.push_back(x + d);
  return s;
}

// Every candidate moved by each of the model's repeat offsets either way, judged by the map; one
// candidate per spot (a pose within a metre of a candidate already there adds nothing).
std::vector<ClusterCandidate> TwinShifted(const ResectionModel& model, const Camera& camera,
                                          const PhotoFeatures& photo, const query::RayScene& scene,
                                          const std::set<int>& building_labels,
                                          const ResectionOptions& options,
                                          const std::vector<Hypothesis>& hypotheses) {
  constexpr double kSameSpotM = 1.0;
  std::vector<Eigen::Vector3d> spots;
  for (const Hypothesis& h : hypotheses)
    if (h.cand.pose_found) spots.push_back(h.cand.cam_from_local.Origin());
  auto taken = [&](const Eigen::Vector3d& at) {
    return std::any_of(spots.begin(), spots.end(),
                       [&](const Eigen::Vector3d& s) { return (s - at).norm() < kSameSpotM; });
  };
  // The candidates with most inliers first: their poses are the surest, and a spot goes to the
  // first candidate moved there.
  std::vector<const Hypothesis*> by_inliers;
  for (const Hypothesis& h : hypotheses)
    if (h.cand.pose_found) by_inliers.push_back(&h);
  std::stable_sort(
      by_inliers.begin(), by_inliers.end(),
      [](const Hypothesis* a, const Hypothesis* b) { return a->cand.inliers > b->cand.inliers; });
  std::vector<ClusterCandidate> shifted;
  for (const Hypothesis* hp : by_inliers) {
    const Hypothesis& h = *hp;
    for (const Eigen::Vector3d& offset : model.Repeats()) {
      for (const double sign : {1.0, -1.0}) {
        const Eigen::Vector3d d = sign * offset;
        if (taken(h.cand.cam_from_local.Origin() + d)) continue;
        Hypothesis s = Translated(h, d);
        spots.push_back(s.cand.cam_from_local.Origin());
        Judge(model, camera, photo, scene, building_labels, options, s, s.cand);
        s.cand.reason = fmt::format("cluster {}'s pose moved by ({:.1f}, {:.1f}, {:.1f}) m: {}",
                                    h.cand.cluster, d.x(), d.y(), d.z(), s.cand.reason);
        shifted.push_back(std::move(s.cand));
      }
    }
  }
  return shifted;
}

}  // namespace

ResectionResult Resect(const ResectionModel& model, const Camera& camera,
                       const PhotoFeatures& photo, const query::RayScene* scene,
                       const std::set<int>& building_labels, const ResectionOptions& options) {
  options.Check();
  camera.Check();
  if (options.use_gis && !scene) Fail("resection: the map test needs the lifted model");
  if (photo.descriptors.size() != photo.keypoints_px.size() * kSiftDims)
    Fail("resection: {} keypoints but {} descriptor bytes", photo.keypoints_px.size(),
         photo.descriptors.size());
  ResectionResult result;
  result.keypoints = static_cast<int>(photo.keypoints_px.size());
  std::vector<Hypothesis> hypotheses;
  for (int c = 0; c < model.ClusterCount(); ++c) {
    if (options.prior_local &&
        (model.clusters().centres[c].head<2>() - *options.prior_local).norm() >
            options.prior_radius_m) {
      ClusterCandidate skipped;
      skipped.cluster = c;
      skipped.verdict = "too far from the prior";
      skipped.reason =
          fmt::format("its cameras stand {:.0f} m from the photo's GPS position",
                      (model.clusters().centres[c].head<2>() - *options.prior_local).norm());
      result.candidates.push_back(skipped);
      continue;
    }
    Hypothesis h = PoseFromCluster(model, c, camera, photo, options);
    if (options.use_gis && h.cand.pose_found)
      Judge(model, camera, photo, *scene, building_labels, options, h, h.cand);
    result.candidates.push_back(h.cand);
    hypotheses.push_back(std::move(h));
  }
  if (options.use_gis && options.twin_shifts) {
    for (ClusterCandidate& cand :
         TwinShifted(model, camera, photo, *scene, building_labels, options, hypotheses))
      result.candidates.push_back(std::move(cand));
  }
  // Verified candidates by their guided matches first, then by inliers.
  auto score = [](const ClusterCandidate& c) {
    return std::pair(c.verified_matches.value_or(-1), c.inliers);
  };
  ClusterCandidate* best = nullptr;
  for (auto& cand : result.candidates) {
    if (cand.verdict == "plausible" && (!best || score(cand) > score(*best))) best = &cand;
  }
  if (!best) {
    int with_pose = 0;
    for (const auto& cand : result.candidates) with_pose += cand.pose_found;
    result.reason = with_pose == 0 ? "too few matches agree on a pose in any cluster"
                                   : fmt::format(
                                         "no plausible pose: all {} candidate(s) failed "
                                         "the map's tests",
                                         with_pose);
    return result;
  }
  best->verdict = "chosen";
  result.posed = true;
  result.cluster = best->cluster;
  result.cam_from_local = best->cam_from_local;
  result.inliers = best->inliers;
  result.mean_error_px = best->mean_error_px;
  return result;
}

}  // namespace geolift::resect
