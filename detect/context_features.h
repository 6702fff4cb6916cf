// The geometric and geosemantic context of a detection box in a posed image, from the lifted
// model (the paper's section 4): where its foot ray meets the model and how tall the object must
// then be; how far an object of the prior height would stand and what is beneath its head there;
// the model's labels and normals over the thirds of the box; assembled as F = [s, F_i, F_o, F_b].
// docs/detection_context.md documents every field.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "detect/detections.h"
#include "query/context_maps.h"
#include "query/raycaster.h"

namespace geolift::detect {

struct ContextOptions {
  double prior_height_m = 1.7;     // h_mu, the average pedestrian
  double prior_height_sd_m = 0.1;  // its spread
  // The head at the prior depth is behind the model when the model is nearer, along the ray
  // through the box's top centre, than an object prior_height - prior_sds * sd tall would stand.
  double prior_sds = 2;
  // Image height of the full-body box per mixture component: the paper's full body, upper half
  // and head are 1, 2 and 3 times the box height. Their number is the number of components.
  std::vector<double> component_height_factors = {1, 2, 3};
  double horizontal_max_tilt_deg = 20;  // a normal within this of up: horizontal (ground)
  double wall_max_tilt_deg = 20;        // within this of the horizon: vertical (a wall)
  double frontal_half_angle_deg = 30;   // a wall facing the camera within this (else left/right)
  // (h - h_mu)^2 is capped at this squared, so that one grazing hit 300 m away does not dominate
  // a standardised feature; 0 leaves it uncapped (the paper's).
  double max_height_error_m = 10;
  int max_foot_hits = 16;          // intersections collected along the foot ray
  double max_ray_m = 100'000;      // rays end here
  double below_head_max_m = 1000;  // the search for the ground below the head ends here

  void Check() const;
  int Components() const { return static_cast<int>(component_height_factors.size()); }
  // 1 + 4 + 4 + 3 regions x (5 labels + 4 normal classes) x components: 90 for 3 components.
  int Dimensions() const { return 9 + kRegionBins * 3 * Components(); }

  static constexpr int kLabelBins = 5;   // building, plants, pavement, water, sky
  static constexpr int kNormalBins = 4;  // up, wall facing left, facing the camera, facing right
  static constexpr int kRegionBins = kLabelBins + kNormalBins;
};

// A posed camera in the model's local frame.
struct LocalView {
  Camera camera;
  Rigid3d cam_from_local;
};

// Where a ray meets the model.
struct SurfaceHit {
  double range_m = 0;  // along the ray from the camera centre (or the ray's origin)
  double depth_m = 0;  // z in the camera frame
  Eigen::Vector3d point_local = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_local = Eigen::Vector3d::Zero();  // unit, facing the ray's origin
  uint8_t label_id = 0;
  int64_t feature_id = -1;
};

// The feet: every intersection of the ray through the bottom centre of the full-body box, the
// height each implies (h = z * h_im / f_y), and the one nearest the prior height (the paper's
// choice: a low wall hides the feet, the ground behind it holds them).
struct FootEstimate {
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  std::vector<SurfaceHit> hits;  // nearest first
  std::vector<double> heights_m;
  int chosen = -1;  // index into hits; -1 when the ray meets nothing (v_i = 0)
  bool Valid() const { return chosen >= 0; }
  const SurfaceHit& Contact() const { return hits[static_cast<size_t>(chosen)]; }
  double HeightM() const { return heights_m[static_cast<size_t>(chosen)]; }
};

// The prior: z_o = h_mu * f_y / h_im; the head at depth z_o on the ray through the box's top
// centre; h_o its height above the first surface below it.
struct PriorEstimate {
  double depth_m = 0;                        // z_o
  double depth_near_m = 0, depth_far_m = 0;  // for h_mu -+ prior_sds * sd
  std::optional<SurfaceHit> top_ray_hit;     // what the model holds along the top ray
  bool behind_model = false;                 // the top ray meets the model nearer than depth_near
  Eigen::Vector3d head_local = Eigen::Vector3d::Zero();
  std::optional<SurfaceHit> below_head;  // straight down from the head
  bool Valid() const { return !behind_model && below_head.has_value(); }
  double HeightM() const { return below_head ? below_head->range_m : 0; }
};

// Shares of a region's in-image pixels: labels (building, plants, pavement, water, sky; unknown
// counts in no bin) and normal classes (up, wall facing left, facing the camera, facing right;
// other normals and no surface count in no bin).
struct RegionHistogram {
  std::array<double, ContextOptions::kLabelBins> labels{};
  std::array<double, ContextOptions::kNormalBins> normals{};
  int64_t pixels = 0;  // pixels of the region inside the image
};

struct DetectionContext {
  Detection detection;
  double image_height_px = 0;  // h_im: the box height times its component's factor
  Box full_body;               // the box extended down to h_im
  FootEstimate foot;
  PriorEstimate prior;
  std::array<RegionHistogram, 3> regions;  // top, centre, bottom thirds of full_body
};

// The context of one detection. `maps` are the image rendered from `view` (labels and normals,
// RayScene::Render). Fails when the detection's component has no height factor.
DetectionContext ComputeDetectionContext(const query::RayScene& scene, const LocalView& view,
                                         const query::ContextMaps& maps, const Detection& d,
                                         const ContextOptions& options);

// Every intersection of the ray from origin_local along direction, nearest first, up to
// max_hits, each found by casting again just past the previous one.
std::vector<SurfaceHit> CastThrough(const query::RayScene& scene,
                                    const Eigen::Vector3d& origin_local,
                                    const Eigen::Vector3d& direction_local, int max_hits,
                                    double max_distance_m);

// F = [s, F_i, F_o, F_b] (ContextOptions::Dimensions() values):
//   s; F_i = [v_i (h_i - h_mu)^2, w_i, n_i, 1 - v_i]; F_o the same for the prior estimate;
//   F_b = [delta(m = 0) H_b, delta(m = 1) H_b, ...], H_b = [H_top, H_centre, H_bottom] and each
//   H = [5 label shares, 4 normal-class shares].
std::vector<float> AssembleFeatures(const DetectionContext& c, const ContextOptions& options);

// The name of each of AssembleFeatures' values ("score", "foot.height_sq_error_m2", ...,
// "c0.top.label.building", ...).
std::vector<std::string> FeatureNames(const ContextOptions& options);

// Whether a surface is walkable: pavement or plants (w) and horizontal (n), as the features use
// them.
bool IsWalkableLabel(uint8_t label_id);
bool IsHorizontal(const Eigen::Vector3d& normal_local, const ContextOptions& options);

}  // namespace geolift::detect
