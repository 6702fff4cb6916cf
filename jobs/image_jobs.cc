#include "jobs/image_jobs.h"

#include <fmt/format.h>

#include <map>
#include <mutex>

#include "core/error.h"
#include "query/context_batch.h"
#include "query/raycaster.h"
#include "query/scene_db.h"
#include "query/visibility.h"

namespace fs = std::filesystem;

namespace geolift::jobs {

nlohmann::json ContextJobArguments::ToJson() const {
  return {{"out", out.string()}, {"force", force}, {"settings", settings.ToJson()}};
}

ContextJobArguments ContextJobArguments::FromJson(const nlohmann::json& json) {
  ContextJobArguments a;
  try {
    a.out = json.at("out").get<std::string>();
    a.force = json.at("force").get<bool>();
    a.settings = query::ContextSettings::FromJson(json.at("settings"));
  } catch (const nlohmann::json::exception& e) {
    Fail("the context job's arguments {} are not what geolift wrote: {}", json.dump(), e.what());
  }
  if (!a.out.is_absolute())
    Fail("the context job's output folder {} is not absolute", a.out.string());
  return a;
}

fs::path WorkFolder(const fs::path& out) { return out / ".geolift-work"; }

// The unit's folder under the shared work folder. Another worker's cleanup takes the work folder
// away when it is empty, and may do so between the two mkdirs of create_directories: then try
// again. Once this folder exists the work folder is not empty, and no cleanup removes it.
void MakeUnitFolder(const fs::path& dir) {
  constexpr int kTries = 10;
  std::error_code ec;
  for (int i = 0; i < kTries; ++i) {
    fs::create_directories(dir, ec);
    if (fs::is_directory(dir)) return;
  }
  Fail("cannot create the unit's folder {}: {}", dir.string(), ec.message());
}

std::vector<UnitSpec> ContextUnits(const std::vector<sql::PosedImageRecord>& records) {
  const std::vector<query::ContextJob> jobs = query::ContextJobsOf(records);
  std::vector<UnitSpec> units;
  units.reserve(jobs.size());
  for (size_t i = 0; i < jobs.size(); ++i)
    units.push_back({jobs[i].folder,
                     {{"posed_image_id", records[i].id}, {"name", records[i].QualifiedName()}}});
  return units;
}

std::vector<UnitSpec> IndexUnits(const std::vector<sql::PosedImageRecord>& records) {
  std::vector<UnitSpec> units;
  units.reserve(records.size());
  for (const auto& r : records)
    units.push_back({r.QualifiedName(), {{"posed_image_id", r.id}, {"name", r.QualifiedName()}}});
  return units;
}

namespace {

// The job's posed images by id and the scene they look at, loaded as the one-process command
// loads it (the meshes within range of every camera of the job), so that each image's files are
// the command's.
class ImageJobScene {
 public:
  ImageJobScene(sql::Connection& conn, int64_t job_id, double range_m) {
    std::map<int64_t, bool> wanted;
    for (const nlohmann::json& a : LoadUnitArguments(conn, job_id))
      wanted[a.at("posed_image_id").get<int64_t>()] = true;
    query::SceneLoadOptions load;
    load.range_m = range_m;
    for (sql::PosedImageRecord& r : sql::ListPosedImages(conn)) {
      if (!wanted.count(r.id)) continue;
      load.camera_centres_map.push_back(r.camera.cam_from_map.Origin());
      images_.emplace(r.id, std::move(r));
    }
    scene_ = query::LoadScene(conn, load);
    bvh_ = std::make_unique<query::RayScene>(scene_.triangles);
  }

  const sql::PosedImageRecord& Image(const Claim& claim) const {
    const int64_t id = claim.arguments.at("posed_image_id").get<int64_t>();
    const auto it = images_.find(id);
    if (it == images_.end())
      Fail("the posed image {} (id {}) is no longer in the database",
           claim.arguments.value("name", claim.key), id);
    return it->second;
  }
  const query::RayScene& bvh() const { return *bvh_; }
  const Eigen::Vector3d& origin_map() const { return scene_.origin_map; }

 private:
  std::map<int64_t, sql::PosedImageRecord> images_;
  query::LoadedScene scene_;
  std::unique_ptr<query::RayScene> bvh_;
};

class ContextRunner : public UnitRunner {
 public:
  ContextRunner(sql::Connection& conn, const JobRecord& job)
      : args_(ContextJobArguments::FromJson(job.arguments)),
        scene_(conn, job.id, args_.settings.range_m),
        legend_(query::LoadLabelLegend(conn)) {
    batch_.write = args_.settings.WriteOptions();
    batch_.render = args_.settings.RenderOptionsFor(batch_.write, legend_);
    // What each image sees comes out of the same rays, as with geolift context.
    batch_.render.depth = batch_.render.feature_ids = true;
    batch_.force = true;  // the unit's own folder under .geolift-work is always new
  }

  UnitOutcome Run(sql::Connection&, const Claim& claim) override {
    const sql::PosedImageRecord& image = scene_.Image(claim);
    const fs::path final_dir = args_.out / claim.key;
    UnitOutcome outcome;
    if (!args_.force && query::ContextComplete(final_dir)) {
      outcome.skipped = true;
      return outcome;
    }
    // Attempts of this unit before this one were lost with their workers: their folders go.
    const fs::path unit_dir = WorkFolder(args_.out) / fmt::format("unit-{}", claim.unit_id);
    std::error_code ec;
    fs::remove_all(unit_dir, ec);
    outcome.cleanup = [unit_dir, work = WorkFolder(args_.out)] {
      std::error_code e;
      fs::remove_all(unit_dir, e);
      fs::remove(work, e);  // when it is empty: the last unit's cleanup takes it away
    };
    query::ContextBatchOptions batch = batch_;
    batch.out_dir = unit_dir / fmt::format("attempt-{}", claim.attempt);
    MakeUnitFolder(batch.out_dir);
    auto seen = std::make_shared<query::ImageVisibility>();
    batch.on_maps = [seen](const query::ContextJob&, const query::ContextMaps& maps) {
      *seen = query::VisibilityOf(maps);
    };
    const query::ContextJob job = query::ContextJobOf(image, claim.key);
    query::ContextBatchReport report;
    try {
      report = query::RenderContextBatch(scene_.bvh(), scene_.origin_map(), legend_, {job}, batch);
    } catch (...) {
      outcome.cleanup();
      throw;
    }
    if (!report.failed.empty()) {
      outcome.cleanup();
      Fail("image {}: {}", report.failed.front().name, report.failed.front().reason);
    }
    const fs::path finished = batch.out_dir / job.folder;
    const int64_t image_id = image.id;
    outcome.commit = [seen, finished, final_dir, image_id](sql::Connection& conn) {
      query::StoreVisibility(conn, image_id, *seen);
      query::MoveIntoPlace(finished, final_dir);
    };
    return outcome;
  }

 private:
  ContextJobArguments args_;
  ImageJobScene scene_;
  query::LabelLegend legend_;
  query::ContextBatchOptions batch_;
};

class IndexRunner : public UnitRunner {
 public:
  IndexRunner(sql::Connection& conn, const JobRecord& job)
      : scene_(conn, job.id, job.arguments.value("range_m", 0.0)) {}

  UnitOutcome Run(sql::Connection&, const Claim& claim) override {
    const sql::PosedImageRecord& image = scene_.Image(claim);
    auto seen = std::make_shared<query::ImageVisibility>(
        query::RenderVisibility(scene_.bvh(), scene_.origin_map(), image.camera));
    UnitOutcome outcome;
    outcome.commit = [seen, image_id = image.id](sql::Connection& conn) {
      query::StoreVisibility(conn, image_id, *seen);
    };
    return outcome;
  }

 private:
  ImageJobScene scene_;
};

}  // namespace

std::unique_ptr<UnitRunner> MakeImageJobRunner(sql::Connection& conn, const JobRecord& job) {
  if (job.kind == "context") return std::make_unique<ContextRunner>(conn, job);
  if (job.kind == "index") return std::make_unique<IndexRunner>(conn, job);
  Fail(
      "job {} is a {} job: geolift worker runs context, index and lift jobs (sharded {} is not "
      "done yet)",
      job.id, job.kind, job.kind);
}

}  // namespace geolift::jobs
