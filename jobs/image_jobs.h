// Jobs over posed images: `context` (the files of `geolift context`, one unit per image, written
// into the job's shared output folder) and `index` (what each image sees, as `geolift index`).
// A context unit renders through query::RenderContextBatch into a folder of its attempt's own,
// OUT/.geolift-work-UNIT-ATTEMPT/, and moves the finished image folder into OUT/ in the transaction
// that completes the unit, so that OUT/ holds exactly the folders of completed units (each
// replaced atomically), two workers that held the same unit one after the other never write into
// the same folder, and no folder is shared by two workers (none removes one another is making its
// own in). With the seg_features output, each unit carries its image's detections (read from
// --detections when the job is made), so the workers need not read the file.
#pragma once

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "jobs/queue.h"
#include "jobs/worker.h"
#include "query/context_settings.h"
#include "segment/detections_file.h"
#include "sql/posed_images.h"

namespace geolift::jobs {

struct ContextJobArguments {
  std::filesystem::path out;  // made absolute: workers run in other folders and on other hosts
  bool force = false;         // redo images whose folder is complete
  query::ContextSettings settings;
  // seg_features: whether the job was given detections (each unit then has its image's, or none
  // when the file does not list the image) and the element type of seg_features.npy.
  bool detections = false;
  std::string seg_dtype = "float16";

  nlohmann::json ToJson() const;
  static ContextJobArguments FromJson(const nlohmann::json& json);
};

// The job's units, one per image: the key is its output folder (query::ContextJobsOf), the
// arguments its posed image id, SOURCE/NAME and, when `detections` is given and lists the image
// (by name, as geolift context looks it up), its detections.
std::vector<UnitSpec> ContextUnits(const std::vector<sql::PosedImageRecord>& records,
                                   const segment::DetectionsByImage* detections = nullptr);
// One per image, keyed by SOURCE/NAME.
std::vector<UnitSpec> IndexUnits(const std::vector<sql::PosedImageRecord>& records);

// The runners of context and index jobs; an Error for any other kind.
std::unique_ptr<UnitRunner> MakeImageJobRunner(sql::Connection& conn, const JobRecord& job);

// Where an attempt of a context unit stages its image folder: OUT/.geolift-work-UNIT-ATTEMPT.
std::filesystem::path AttemptFolder(const std::filesystem::path& out, int64_t unit_id, int attempt);

}  // namespace geolift::jobs
