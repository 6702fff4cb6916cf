// The settings of a context run that decide its files (format, outputs, pictures, compression, the
// scene's range, the ray API): what `geolift context` takes as flags and what a context job keeps
// in the database (jobs.arguments), so that a worker renders exactly what the command would.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "query/context_batch.h"
#include "query/context_output.h"
#include "query/raycaster.h"
#include "query/scene_db.h"
#include "sql/posed_images.h"

namespace geolift::query {

struct ContextSettings {
  std::string format = "npy";  // npy or tiff
  std::string outputs = "depth,range,normals,labels,feature_ids,png";
  bool contact_sheet = false;
  bool compress = false;
  double range_m = 0;          // 0: the whole model
  std::string api = "stream";  // stream, packet or single

  // A UsageError naming the setting that is wrong.
  void Check() const;
  ContextWriteOptions WriteOptions() const;
  RenderOptions RenderOptionsFor(const ContextWriteOptions& write, const LabelLegend& legend) const;

  nlohmann::json ToJson() const;
  // The settings ToJson wrote; an Error naming the key that is missing or mistyped.
  static ContextSettings FromJson(const nlohmann::json& json);
};

// The image's context job: folder DIR/`folder`, its name, camera, and the source and posed image id
// its context.json records.
ContextJob ContextJobOf(const sql::PosedImageRecord& record, const std::string& folder);

// A job per image, in order; folders are the image names, SOURCE__NAME where two images share a
// name (SafeFolderName).
std::vector<ContextJob> ContextJobsOf(const std::vector<sql::PosedImageRecord>& records);

}  // namespace geolift::query
