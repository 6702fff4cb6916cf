// Issue 16's acceptance data: pedestrians in the synthetic campus's test photos, their exact boxes,
// the photos' exact per-pixel labels, and the output of a simulated pedestrian detector.
//
// Pedestrians are figures (synthetic_photos.h) that are not part of the map: a person-like union
// of convex parts (two legs, a torso, two arms, a neck and a head of two frustums), 1.5 to 1.9 m
// tall, in random clothing colours, standing on walkable ground (pavement or plants: a road,
// sidewalk, plaza, footway or lawn; the whole footprint on one such surface at one height, never a
// building, water or the ground outside the map), placed in front of each test camera. They are
// rendered into the test photos by the same Embree renderer as the rest, so the renderer's patch
// ids give their exact pixels: a truth box is the tight box of the samples (rays) that hit the
// figure, in pixels at the samples' resolution (x right, y down, the image's top-left corner at
// (0, 0); a sample (su, sv) covers [su, su + 1) / supersample).
//
// The simulated detector finds most true pedestrians (their boxes jittered) and adds false boxes
// of five kinds: person-shaped boxes standing on facades (the height a person would have at the
// wall's depth), boxes in the sky, boxes standing on walkable ground but too large or too small
// for a person at that depth, and plausible boxes on walkable ground where nobody stands (which no
// context can tell from a pedestrian). Scores of true and false boxes come from overlapping
// logistic-normal distributions, so the raw scores rank them poorly and the context (where the
// foot is, how tall the box is for its depth, whether it is in the sky) tells most apart.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "tests/synth/synthetic_campus.h"
#include "tests/synth/synthetic_photos.h"

namespace geolift::synth {

struct PedestrianOptions {
  int per_test_camera = 0;  // pedestrians placed in front of each test camera
  double min_height_m = 1.5;
  double max_height_m = 1.9;
  double min_distance_m = 4.0;  // from the camera, along the ground
  double max_distance_m = 30.0;
  double min_spacing_m = 1.2;        // between two pedestrians' feet
  double footprint_radius_m = 0.45;  // the walkable ground around the foot point
  int max_attempts = 500;            // per test camera
  uint64_t seed = 1;                 // the placement's own stream (with the scene's seed)
  void Check() const;                // throws geolift::Error naming the bad option
};

struct Pedestrian {
  int id = 0;  // 1-based
  Eigen::Vector3d foot_map = Eigen::Vector3d::Zero();
  double height_m = 1.7;
  double heading_rad = 0.0;  // the way it faces, counter-clockwise from east
  int ground_polygon_id = 0;
  int test_camera_index = 0;  // placed in front of this test camera
  Eigen::Vector3d shirt_rgb, trousers_rgb, skin_rgb, hair_rgb;
};

// Whether a canonical label is ground a person may stand on (pavement, plants).
bool IsWalkableLabel(std::string_view label);
// Pedestrians in front of every test camera of the scene, deterministic for the scene and seed:
// each stands in the camera's horizontal field of view at a distance in [min, max], on walkable
// ground, at least min_spacing_m from the others and 1.5 m from every test camera, its middle
// seen from the camera (no building in between) and its foot and head inside the image. Fewer
// than per_test_camera where max_attempts do not find room.
std::vector<Pedestrian> PlacePedestrians(const SynthScene& scene, const PedestrianOptions& options);
// The figure a pedestrian is rendered as.
Figure PedestrianFigure(const Pedestrian& pedestrian);

struct TruthOptions {
  double min_box_height_px = 20.0;       // visible boxes lower than this are ignored
  double min_visible_fraction = 0.3;     // of the samples the figure alone would cover in the image
  double occluded_below_fraction = 0.8;  // marked occluded when less of it is visible
  void Check() const;
};

// One pedestrian as a photo shows it.
struct PedestrianView {
  int pedestrian_id = 0;
  std::array<double, 4> box{};       // tight box of its visible samples, pixels
  std::array<double, 4> full_box{};  // box of its projected vertices (unoccluded, unclipped)
  int visible_samples = 0;
  int unoccluded_samples = 0;  // the samples in the image that see it when nothing else is there
  bool truncated = false;      // full_box leaves the image (or the figure reaches behind it)
  bool occluded = false;       // visible_samples < occluded_below_fraction * unoccluded_samples
  bool ignored = false;        // below min_box_height_px or min_visible_fraction
};

// Every pedestrian with at least one visible sample in the photo (rendered by `scene`, whose
// figures are PedestrianFigure(pedestrians[i]) in order), by pedestrian id.
std::vector<PedestrianView> ViewPedestrians(const PhotoScene& scene, const SynthCamera& camera,
                                            const Photo& photo,
                                            const std::vector<Pedestrian>& pedestrians,
                                            const TruthOptions& options);

// The photo's per-pixel labels (CV_8UC1, core/labels.h ids): 0 where any of the pixel's samples
// sees a figure (pedestrians are unknown, to be ignored), else the label most of its samples see
// (on a tie the one seen first in the samples' row-major order).
cv::Mat PixelLabels(const PhotoScene& scene, const Photo& photo);

enum class DetectionKind { kPedestrian, kWall, kSky, kTooLarge, kTooSmall, kGround };
std::string_view DetectionKindName(DetectionKind kind);  // "pedestrian", "wall", "sky", ...

struct DetectorOptions {
  uint64_t seed = 1;
  double recall = 0.9;   // the chance that a pedestrian's box is detected
  double jitter = 0.05;  // sigma of each box edge's shift, times the box's width or height
  // Scores are logistic(N(mean, sigma)): pedestrians' and false boxes' means.
  double true_logit_mean = 0.3;
  double false_logit_mean = -0.2;
  double logit_sigma = 1.0;
  // False boxes per photo, by kind: wall, sky, too large, too small, plausible ground.
  int wall = 8, sky = 3, too_large = 3, too_small = 4, ground = 3;
  double min_box_height_px = 20.0;
  double too_large_min = 1.8, too_large_max = 3.0;  // times a person's height at that depth
  double too_small_min = 0.3, too_small_max = 0.55;
  void Check() const;
};

struct SimulatedDetection {
  std::array<double, 4> box{};  // x0, y0, x1, y1 in pixels, within the image
  double score = 0.0;
  int component = 0;  // AspectComponent of the box
  DetectionKind kind = DetectionKind::kPedestrian;
  int pedestrian_id = 0;  // kPedestrian: whose box it is
};

// A mixture component by the box's width / height: 0 below 0.25, 1 below 0.38, 2 otherwise.
int AspectComponent(const std::array<double, 4>& box);
// Intersection over union of two boxes.
double BoxIou(const std::array<double, 4>& a, const std::array<double, 4>& b);

// The simulated detector on one photo, deterministic for options.seed and the camera's image id.
// False boxes overlap no pedestrian's box (IoU < 0.2).
std::vector<SimulatedDetection> SimulateDetections(const PhotoScene& scene,
                                                   const SynthCamera& camera, const Photo& photo,
                                                   const std::vector<PedestrianView>& views,
                                                   const DetectorOptions& options);

struct RecognitionOptions {
  PedestrianOptions pedestrians;
  TruthOptions truth;
  DetectorOptions detector;
  PhotoOptions photo;
  int jpeg_quality = 95;
  // Photometric jitter of the test photos (0: none), as different cameras and light make it: each
  // photo's exposure times exp(U(-j, j)), each colour channel times exp(U(-j / 2, j / 2)), and
  // Gaussian sensor noise of sigma 10 j grey levels; seeded by the detector's seed and the image.
  // The labels and boxes do not change.
  double photo_jitter = 0.0;
  void Check() const;
};

// The photometric jitter of RecognitionOptions::photo_jitter on an 8-bit BGR or grey image.
void JitterPhoto(cv::Mat& image, double jitter, uint64_t seed);

// Renders every test photo with the pedestrians into out_dir/test_photos/images/ and writes
// out_dir/recognition/: truth.json, detections.json, detections_truth.json, pedestrians.json,
// labels/<stem>.png and .npy, labels.json and README.md (recognition/README.md describes them).
// Returns the counts for a summary line.
struct RecognitionStats {
  int pedestrians = 0;
  int boxes = 0;    // truth boxes over all photos (not ignored)
  int ignored = 0;  // ignored truth boxes
  int detections = 0;
  int true_detections = 0;
};
RecognitionStats WriteRecognitionData(const SynthScene& scene, const std::filesystem::path& out_dir,
                                      const RecognitionOptions& options);

}  // namespace geolift::synth
