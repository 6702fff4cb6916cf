// Jobs over posed images: `context` (the files of `geolift context`, one unit per image, written
// into the job's shared output folder) and `index` (what each image sees, as `geolift index`).
// A context unit renders through query::RenderContextBatch into a folder of its own under
// OUT/.geolift-work/ and moves the finished image folder into OUT/ in the transaction that
// completes the unit, so that OUT/ holds exactly the folders of completed units (each replaced
// atomically) and two workers that held the same unit one after the other never write into the
// same folder.
#pragma once

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "jobs/queue.h"
#include "jobs/worker.h"
#include "query/context_settings.h"
#include "sql/posed_images.h"

namespace geolift::jobs {

struct ContextJobArguments {
  std::filesystem::path out;  // made absolute: workers run in other folders and on other hosts
  bool force = false;         // redo images whose folder is complete
  query::ContextSettings settings;

  nlohmann::json ToJson() const;
  static ContextJobArguments FromJson(const nlohmann::json& json);
};

// The job's units, one per image: the key is its output folder (query::ContextJobsOf), the
// arguments its posed image id and SOURCE/NAME.
std::vector<UnitSpec> ContextUnits(const std::vector<sql::PosedImageRecord>& records);
// One per image, keyed by SOURCE/NAME.
std::vector<UnitSpec> IndexUnits(const std::vector<sql::PosedImageRecord>& records);

// The runners of context and index jobs; an Error for any other kind.
std::unique_ptr<UnitRunner> MakeImageJobRunner(sql::Connection& conn, const JobRecord& job);

// Where context units stage their folders: OUT/.geolift-work.
std::filesystem::path WorkFolder(const std::filesystem::path& out);

}  // namespace geolift::jobs
