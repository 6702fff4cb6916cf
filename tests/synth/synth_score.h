// Scoring a geolift pipeline run against a synthetic campus's exact truth (issue 12's acceptance):
// the alignment at the site's edges, every lifted ground mesh and roof against the true heights,
// and the rendered context maps against exact ray casts of the true scene (RenderTruth).
#pragma once

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "sql/connection.h"
#include "tests/synth/synthetic_campus.h"

namespace geolift::synth {

// The current alignment of reconstruction `recon` (geolift.alignments) as map_from_sfm; nullopt
// when it has none.
std::optional<Similarity3> CurrentAlignment(sql::Connection& conn, const std::string& recon);

struct AlignmentScore {
  // The site's four corners and four edge midpoints at ground level (z = 0), each taken to the
  // SfM frame by the true sfm_from_map and back by the estimated map_from_sfm.
  double edge_max_m = 0.0;
  double edge_mean_m = 0.0;
  double rotation_deg = 0.0;  // the angle of R_estimated * R_true^T
  double scale_ratio = 1.0;   // estimated / true
};
AlignmentScore ScoreAlignment(const SynthScene& scene, const Similarity3& estimated_map_from_sfm);

struct MeshScore {
  // Ground: every non-vertical face of every non-building mesh against the true ground height at
  // the face's centroid (TrueGroundHeightAt); per mesh its worst vertex.
  int ground_meshes = 0;
  int ground_faces = 0;
  double ground_max_m = 0.0;
  int ground_meshes_over_5cm = 0;
  int ground_meshes_over_10cm = 0;
  std::string worst_ground;  // "source id (class): error"
  // Buildings: the mesh's top against base + true height, relative to the true height, split by
  // whether the map gave the height (attribute) or not (point-derived); the mesh's bottom against
  // the true ground.
  int attribute_roofs = 0;
  double attribute_roof_max_rel = 0.0;
  int point_roofs = 0;
  double point_roof_max_rel = 0.0;
  double point_roof_median_rel = 0.0;
  int buildings_without_mesh = 0;
  double base_max_m = 0.0;
  std::string worst_base;
};
// The meshes of the features of map layer `layer` whose source id (attributes->>'id') is a polygon
// id of the scene.
MeshScore ScoreMeshes(sql::Connection& conn, const SynthScene& scene, const std::string& layer);

struct ImageScore {
  int images = 0;
  int64_t pixels = 0;
  int64_t truth_depth_pixels = 0;    // pixels where the true scene is hit
  int64_t missing_depth_pixels = 0;  // ... and the render has no depth (counted as failures)
  double delta_1_25 = 0.0;           // share of truth_depth_pixels with max(p/g, g/p) < 1.25
  double median_abs_rel = 0.0;       // median |p - g| / g over truth_depth_pixels
  double label_agreement = 0.0;      // share of all pixels with the true label id
  // Per true label id (0 unknown, 1 building, 2 plants, 3 pavement, 4 water, 5 sky): its pixels
  // and the share of them the render labels alike.
  std::map<int, std::pair<int64_t, double>> label_agreement_by_truth;
  // geolift eval's (query::EvaluateDepth) over the pixels valid in both maps, for reference.
  std::optional<double> eval_delta_1_25;
  std::optional<double> eval_abs_rel;
};
// Reads context_dir/<image name>/{depth,labels}.npy (geolift context's output) for every camera
// of the scene and compares them with RenderTruth. Error when a camera's maps are missing or
// have another size.
ImageScore ScoreImages(const SynthScene& scene, const std::filesystem::path& context_dir);

// The acceptance targets of issue 12.
struct Targets {
  double delta_1_25 = 0.99;      // at least
  double median_abs_rel = 0.01;  // at most
  double labels = 0.98;          // at least
  double ground_m = 0.05;        // at most
  double point_roof_rel = 0.02;  // at most
  double edge_m = 0.05;          // at most, after ICP
  double rotation_deg = 0.05;    // at most, after ICP
};

struct PipelineScore {
  std::optional<AlignmentScore> after_gcp;
  std::optional<AlignmentScore> after_icp;
  MeshScore meshes;
  std::optional<ImageScore> images;
};
// A table for people: every metric, its target and PASS/FAIL.
std::string FormatScore(const PipelineScore& score, const Targets& targets = {});
nlohmann::json ScoreJson(const PipelineScore& score);

}  // namespace geolift::synth
