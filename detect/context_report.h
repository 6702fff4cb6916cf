// The context of every detection of a posed image (the image rendered once for its label and
// normal maps), and the JSON that `geolift detect-context --json` prints and its legend holds.
#pragma once

#include <Eigen/Core>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/camera_file.h"
#include "detect/context_features.h"
#include "detect/detections.h"
#include "query/raycaster.h"

namespace geolift::detect {

// Renders the image's labels and normals and computes each detection's context, in order. Fails
// (naming `where`, the image and the detection) when a box is not inside the image.
std::vector<DetectionContext> ComputeImageContexts(
    const query::RayScene& scene, const Eigen::Vector3d& origin_map, const PosedCamera& camera,
    const ImageDetections& detections, const ContextOptions& options, const std::string& where);

// Named fields of one detection's context; points in map (CRS) coordinates, labels by name.
nlohmann::json ContextToJson(const DetectionContext& c, const ContextOptions& options,
                             const Eigen::Vector3d& origin_map,
                             const std::map<int, std::string>& label_names);

// The options as JSON (for the legend and the model), and back.
nlohmann::json ContextOptionsToJson(const ContextOptions& options);

// The features' legend: the layout, the name of every column, the options, and which rows belong
// to which image.
struct LegendImage {
  std::string image;
  size_t first_row = 0, rows = 0;
};
nlohmann::json FeatureLegend(const ContextOptions& options, const std::string& detections_file,
                             const std::vector<LegendImage>& images,
                             const std::vector<std::string>& skipped_images);

// The columns of the layout (9 + 27 K columns) that make up a feature group: "score", "foot"
// (F_i), "prior" (F_o), "boxes" (F_b), "labels" or "normals" (the histograms' label or normal
// bins). Fails on an unknown group or a column count that is not the layout's.
std::vector<size_t> GroupColumns(const std::string& group, size_t dimensions);

}  // namespace geolift::detect
