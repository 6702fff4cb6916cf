#include "jobs/image_jobs.h"

#include <fmt/format.h>

#include <map>
#include <mutex>

#include "core/error.h"
#include "query/context_batch.h"
#include "query/raycaster.h"
#include "query/scene_db.h"
#include "query/visibility.h"
#include "segment/seg_context.h"

namespace fs = std::filesystem;

namespace geolift::jobs {

nlohmann::json ContextJobArguments::ToJson() const {
  return {{"out", out.string()},
          {"force", force},
          {"settings", settings.ToJson()},
          {"detections", detections},
          {"seg_dtype", seg_dtype}};
}

ContextJobArguments ContextJobArguments::FromJson(const nlohmann::json& json) {
  ContextJobArguments a;
  try {
    a.out = json.at("out").get<std::string>();
    a.force = json.at("force").get<bool>();
    a.settings = query::ContextSettings::FromJson(json.at("settings"));
    // (Jobs made before seg_features was an output of jobs have neither.)
    a.detections = json.value("detections", false);
    a.seg_dtype = json.value("seg_dtype", std::string("float16"));
  } catch (const nlohmann::json::exception& e) {
    Fail("the context job's arguments {} are not what geolift wrote: {}", json.dump(), e.what());
  }
  if (!a.out.is_absolute())
    Fail("the context job's output folder {} is not absolute", a.out.string());
  if (a.seg_dtype != "float16" && a.seg_dtype != "float32")
    Fail("the context job's seg_dtype '{}' is neither float16 nor float32", a.seg_dtype);
  return a;
}

fs::path AttemptFolder(const fs::path& out, int64_t unit_id, int attempt) {
  return out / fmt::format(".geolift-work-{}-{}", unit_id, attempt);
}

namespace {

nlohmann::json DetectionsJson(const std::vector<segment::Detection>& detections) {
  nlohmann::json out = nlohmann::json::array();
  for (const segment::Detection& d : detections)
    out.push_back({{"box", d.box}, {"score", d.score}, {"component", d.component}});
  return out;
}

}  // namespace

std::vector<UnitSpec> ContextUnits(const std::vector<sql::PosedImageRecord>& records,
                                   const segment::DetectionsByImage* detections) {
  const std::vector<query::ContextJob> jobs = query::ContextJobsOf(records);
  std::vector<UnitSpec> units;
  units.reserve(jobs.size());
  for (size_t i = 0; i < jobs.size(); ++i) {
    UnitSpec unit{jobs[i].folder,
                  {{"posed_image_id", records[i].id}, {"name", records[i].QualifiedName()}}};
    if (detections) {
      const auto listed = detections->find(jobs[i].name);
      if (listed != detections->end())
        unit.arguments["detections"] = DetectionsJson(listed->second);
    }
    units.push_back(std::move(unit));
  }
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
    batch_.force = true;  // the attempt's own folder is always new
  }

  UnitOutcome Run(sql::Connection&, const Claim& claim) override {
    const sql::PosedImageRecord& image = scene_.Image(claim);
    const fs::path final_dir = args_.out / claim.key;
    UnitOutcome outcome;
    if (!args_.force && query::ContextComplete(final_dir)) {
      outcome.skipped = true;
      return outcome;
    }
    // Attempts of this unit before this one were lost with their workers (or handed back): their
    // folders go. Each attempt has a folder of its own directly in OUT, so no worker ever removes
    // a folder that another one is making its own in.
    std::error_code ec;
    for (int earlier = 1; earlier < claim.attempt; ++earlier)
      fs::remove_all(AttemptFolder(args_.out, claim.unit_id, earlier), ec);
    query::ContextBatchOptions batch = batch_;
    batch.out_dir = AttemptFolder(args_.out, claim.unit_id, claim.attempt);
    outcome.cleanup = [dir = batch.out_dir] {
      std::error_code e;
      fs::remove_all(dir, e);
    };
    fs::create_directories(batch.out_dir, ec);
    if (!fs::is_directory(batch.out_dir))
      Fail("cannot create the unit's folder {}: {}", batch.out_dir.string(), ec.message());
    if (batch.write.outputs.seg_features)
      batch.write.seg_features_writer = SegFeaturesWriterOf(claim, image.camera.name);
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
  // The seg_features output of the unit's image `name`, with the detections its unit carries (as
  // geolift context gives it those of --detections).
  std::function<std::vector<std::string>(const fs::path&, const query::ContextMaps&, const Camera&,
                                         const std::string&, bool)>
  SegFeaturesWriterOf(const Claim& claim, const std::string& name) const {
    std::shared_ptr<const segment::DetectionsByImage> detections;
    if (args_.detections) {
      segment::DetectionsByImage listed;
      const auto it = claim.arguments.find("detections");
      if (it != claim.arguments.end()) {
        const nlohmann::json image = {{"image", name}, {"detections", *it}};
        const nlohmann::json doc = {{"images", nlohmann::json::array({image})}};
        listed = segment::ParseDetections(doc.dump(),
                                          fmt::format("the detections of unit {}", claim.key));
      }
      detections = std::make_shared<const segment::DetectionsByImage>(std::move(listed));
    }
    return segment::MakeSegFeaturesWriter(std::move(detections), args_.seg_dtype == "float32"
                                                                     ? NpyDtype::kFloat32
                                                                     : NpyDtype::kFloat16);
  }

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
      "job {} is a {} job: the image runners run context and index jobs (lift and resection "
      "jobs have runners of their own)",
      job.id, job.kind, job.kind);
}

}  // namespace geolift::jobs
