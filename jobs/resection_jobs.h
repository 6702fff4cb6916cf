// Resection jobs (`geolift jobs submit resection PHOTO... --reconstruction NAME`): one unit per
// photo, keyed by its file name (the name of its posed image). A worker resections the photo as
// `geolift resection` does (resect::ResectionRun, made once per worker and job: the points, their
// descriptors and clusters and the lifted model are loaded once) and stores the result in the
// transaction that completes the unit. A photo the map's tests refuse is a done unit: its refusal
// is stored in resections with the reason, as the command stores it, and the worker reports
// "done: refused: REASON". A photo that cannot be read (not an image, no camera for it) fails its
// unit with the reason, and nothing is stored for it, as with the command. Photos resectioned
// before against the reconstruction are skipped unless the job was made with --retry.
#pragma once

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "jobs/queue.h"
#include "jobs/worker.h"
#include "resect/resection_run.h"

namespace geolift::jobs {

struct ResectionJobArguments {
  resect::ResectionRunOptions run;
  bool retry = false;  // resection photos done before again

  nlohmann::json ToJson() const;
  static ResectionJobArguments FromJson(const nlohmann::json& json);
};

// One unit per photo: the key its file name, the arguments its absolute path.
std::vector<UnitSpec> ResectionUnits(const std::vector<std::filesystem::path>& photos);

// The runner of resection jobs; an Error for any other kind.
std::unique_ptr<UnitRunner> MakeResectionJobRunner(sql::Connection& conn, const JobRecord& job);

}  // namespace geolift::jobs
