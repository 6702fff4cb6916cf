// Writing one image's context into a folder: depth.npy, range.npy, normals.npy, labels.npy,
// labels.json, feature_ids.npy (or .tif, or one context.npz), labels.png, depth.png, an optional
// contact sheet, and context.json (camera, scene, timings) written last: a folder with a
// context.json is complete.
#pragma once

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "query/context_maps.h"
#include "query/raycaster.h"
#include "query/scene_db.h"

namespace geolift::query {

// What to compute and write: arrays depth, range, normals, labels (labels.npy + labels.json),
// feature_ids; pictures `png` (labels.png and depth.png) and `contact_sheet` (contact_sheet.png:
// depth | normals | labels with a legend); `seg_features` (seg_features.npy + seg_features.json,
// the segmentation context of segment/seg_context.h, written by ContextWriteOptions's
// seg_features_writer; not part of "all").
struct OutputSelection {
  bool depth = true;
  bool range = true;
  bool normals = true;
  bool labels = true;
  bool feature_ids = true;
  bool png = true;
  bool contact_sheet = false;
  bool seg_features = false;

  // "depth,labels,png": exactly these; unknown names are a UsageError listing the valid ones.
  static OutputSelection Parse(const std::string& comma_separated);
  std::string Text() const;
  // The maps the renderer must compute for these outputs (pictures need depth, normals, labels;
  // seg_features all three).
  RenderOptions ToRenderOptions(RenderOptions base = {}) const;
};

enum class ArrayFormat { kNpy, kTiff };

struct ContextWriteOptions {
  ArrayFormat format = ArrayFormat::kNpy;
  bool compress = false;  // one compressed context.npz instead of the .npy files
  OutputSelection outputs;
  // fsync every .npy / .npz file before its rename. A batch turns this off and syncs the file
  // system once at its end (RenderContextBatch); the renames stay atomic either way.
  bool sync_files = true;
  // Writes the seg_features output into the folder and returns the names of the files it wrote
  // (query does not depend on the segment library: the command that offers seg_features sets it).
  std::function<std::vector<std::string>(const std::filesystem::path& dir, const ContextMaps& maps,
                                         const Camera& camera, const std::string& title, bool sync)>
      seg_features_writer;

  void Check() const;
};

// The legend's label names as labels.json has them: {"0": "unknown", "1": "building", ...}.
nlohmann::json LabelsJson(const LabelLegend& legend);

// Writes the selected outputs of `maps` into `dir` (created if needed), each file atomically, and
// then dir/context.json (`context` plus the list of files, their sizes in bytes and the write
// time). Returns the seconds spent writing. `camera` (the image's intrinsics) is needed for the
// seg_features output only.
double WriteContextFiles(const std::filesystem::path& dir, const ContextMaps& maps,
                         const LabelLegend& legend, nlohmann::json context,
                         const ContextWriteOptions& options, const std::string& title,
                         const Camera* camera = nullptr);

// True when `dir` holds a finished context: its context.json, readable, and every file it lists
// with the size it records (so that files cut short by a power loss before they reached the disk
// are not taken for a finished context).
bool ContextComplete(const std::filesystem::path& dir);

}  // namespace geolift::query
