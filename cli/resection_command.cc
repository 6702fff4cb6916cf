// geolift resection PHOTO... --reconstruction NAME: pose new photos against an aligned
// reconstruction, with the lifted model vetoing poses that cannot be right (resect/).
#include <fmt/format.h>
#include <ogr_spatialref.h>
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <set>

#include "cli/context.h"
#include "cli/photo_files.h"
#include "core/camera_file.h"
#include "core/error.h"
#include "core/progress.h"
#include "query/raycaster.h"
#include "query/scene_db.h"
#include "resect/photo.h"
#include "resect/resection.h"
#include "resect/resection_db.h"
#include "sql/project.h"

namespace geolift::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct ResectionCommandOptions {
  std::vector<std::string> photos;
  std::string reconstruction;
  std::string camera_file;
  std::string same_camera;
  int clusters = 10;
  int jobs = 0;
  bool no_gis = false;
  bool no_gps = false;
  bool no_render_check = false;
  bool no_guided = false;
  bool no_twin_shifts = false;
  bool retry = false;
  bool json = false;
  resect::ResectionOptions resection;
  resect::FeatureOptions features;
  resect::MatchOptions match;

  void Check() const {
    if (photos.empty()) FailUsage("give photos (files or folders)");
    if (!camera_file.empty() && !same_camera.empty())
      FailUsage("give --camera or --same-camera, not both");
    if (clusters < 1 || clusters > 1000) FailUsage("--clusters must be 1..1000");
    if (jobs < 0) FailUsage("--jobs must be 0 (one per core) or more");
    resection.Check();
    features.Check();
    match.Check();
  }
};

// The camera file without a pose: name and pose members are optional there.
Camera CameraFromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot be read", path);
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::exception& e) {
    Fail("{}: not JSON: {}", path, e.what());
  }
  if (!doc.is_object()) Fail("{}: not a camera object", path);
  if (!doc.contains("name")) doc["name"] = "camera";
  if (!doc.contains("qvec")) doc["qvec"] = {1, 0, 0, 0};
  if (!doc.contains("tvec")) doc["tvec"] = {0, 0, 0};
  if (!doc.contains("crs")) doc["crs"] = "EPSG:4326";
  return ParseCameraJson(doc, path).camera;
}

// WGS 84 degrees -> the project CRS (x, y), through PROJ.
class GpsToProject {
 public:
  explicit GpsToProject(int srid) {
    wgs84_.importFromEPSG(4326);
    wgs84_.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
    project_.importFromEPSG(srid);
    project_.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
    transform_.reset(OGRCreateCoordinateTransformation(&wgs84_, &project_));
  }
  std::optional<Eigen::Vector2d> operator()(double lat, double lon) const {
    if (!transform_) return std::nullopt;
    double x = lon, y = lat;
    if (!transform_->Transform(1, &x, &y)) return std::nullopt;
    return Eigen::Vector2d(x, y);
  }

 private:
  struct Destroy {
    void operator()(OGRCoordinateTransformation* t) const {
      OGRCoordinateTransformation::DestroyCT(t);
    }
  };
  OGRSpatialReference wgs84_, project_;
  std::unique_ptr<OGRCoordinateTransformation, Destroy> transform_;
};

struct PhotoOutcome {
  fs::path path;
  std::optional<Camera> camera;
  resect::ResectionResult result;
  std::string error;  // the photo could not be read (nothing stored for it)
  double seconds = 0;
};

json CandidateJson(const resect::ClusterCandidate& c) {
  json j = {{"cluster", c.cluster},
            {"matches", c.matches},
            {"inliers", c.inliers},
            {"verdict", c.verdict},
            {"reason", c.reason},
            {"mean_error_px", c.mean_error_px},
            {"contradicted_share", c.contradicted_share}};
  if (c.pose_found) {
    const Eigen::Vector3d centre = c.cam_from_local.Origin();
    j["center_local"] = {centre.x(), centre.y(), centre.z()};
  }
  if (c.verified_matches) j["verified_matches"] = *c.verified_matches;
  if (c.twin_shift_local) {
    const Eigen::Vector3d& d = *c.twin_shift_local;
    j["twin_shift_m"] = {d.x(), d.y(), d.z()};
  }
  return j;
}

json OutcomeJson(const PhotoOutcome& o, const Eigen::Vector3d& origin_map) {
  json j = {
      {"photo", o.path.filename().string()}, {"path", o.path.string()}, {"seconds", o.seconds}};
  if (!o.error.empty()) {
    j["status"] = "error";
    j["reason"] = o.error;
    return j;
  }
  j["status"] = o.result.posed ? "posed" : "refused";
  j["keypoints"] = o.result.keypoints;
  if (o.result.posed) {
    const Eigen::Vector3d c = o.result.cam_from_local.Origin() + origin_map;
    j["inliers"] = o.result.inliers;
    j["mean_error_px"] = o.result.mean_error_px;
    j["cluster"] = o.result.cluster;
    j["center"] = {c.x(), c.y(), c.z()};
    // cam_from_map, as a camera file has it: x_cam = R(qvec) x_map + tvec.
    const Eigen::Quaterniond q = o.result.cam_from_local.rotation;
    const Eigen::Vector3d t = o.result.cam_from_local.translation - q * origin_map;
    j["qvec"] = {q.w(), q.x(), q.y(), q.z()};
    j["tvec"] = {t.x(), t.y(), t.z()};
  } else {
    j["reason"] = o.result.reason;
  }
  json cands = json::array();
  for (const auto& c : o.result.candidates) cands.push_back(CandidateJson(c));
  j["candidates"] = cands;
  return j;
}

// Everything a photo needs that the run shares.
struct RunState {
  const resect::ResectionModel* model = nullptr;
  const query::RayScene* scene = nullptr;
  std::set<int> building_labels;
  std::optional<Camera> fixed_camera;
  fs::path camera_dir;  // --camera DIR: DIR/<photo stem>.json per photo
  std::unique_ptr<GpsToProject> gps;
  Eigen::Vector3d origin_map = Eigen::Vector3d::Zero();
};

PhotoOutcome ResectOne(const fs::path& path, const RunState& run,
                       const ResectionCommandOptions& o) {
  PhotoOutcome out;
  out.path = path;
  const auto start = std::chrono::steady_clock::now();
  try {
    const resect::PhotoInfo info = resect::ReadPhotoInfo(path);
    std::optional<Camera> camera = run.fixed_camera;
    if (!run.camera_dir.empty())
      camera = CameraFromFile((run.camera_dir / (path.stem().string() + ".json")).string());
    if (!camera) camera = resect::CameraFromExif(info);
    if (!camera)
      Fail("{}: no EXIF focal length and no camera given: use --camera FILE or --same-camera NAME",
           path.string());
    if (camera->width != info.width || camera->height != info.height) {
      Fail("{}: the photo is {} x {} but the camera is {} x {}", path.string(), info.width,
           info.height, camera->width, camera->height);
    }
    resect::ResectionOptions options = o.resection;
    if (run.gps && info.gps_lat_deg && info.gps_lon_deg) {
      if (const auto xy = (*run.gps)(*info.gps_lat_deg, *info.gps_lon_deg))
        options.prior_local = *xy - run.origin_map.head<2>();
    }
    const resect::PhotoFeatures features = resect::ExtractPhotoFeatures(info, o.features);
    out.result =
        resect::Resect(*run.model, *camera, features, run.scene, run.building_labels, options);
    out.camera = camera;
  } catch (const Error& e) {
    out.error = e.what();
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

void PrintOutcome(const PhotoOutcome& o) {
  const std::string name = o.path.filename().string();
  if (!o.error.empty()) {
    std::cout << fmt::format("{}: not resectioned: {}\n", name, o.error);
  } else if (o.result.posed) {
    std::cout << fmt::format("{}: posed, {} inliers, {:.2f} px, cluster {} ({:.2f} s)\n", name,
                             o.result.inliers, o.result.mean_error_px, o.result.cluster, o.seconds);
  } else {
    std::cout << fmt::format("{}: refused: {}\n", name, o.result.reason);
    for (const auto& c : o.result.candidates) {
      if (c.pose_found)
        std::cout << fmt::format("  cluster {}: {}: {}\n", c.cluster, c.verdict, c.reason);
    }
  }
}

int RunResection(const Context& ctx, ResectionCommandOptions& o) {
  o.Check();
  const std::vector<fs::path> photos = ExpandPhotos(o.photos);
  sql::Connection conn = ctx.Connect();
  const auto project = sql::LoadProject(conn);
  if (!project || !project->origin)
    Fail("the project has no CRS and origin yet: ingest a map first");
  RunState run;
  run.origin_map = *project->origin;
  const resect::ReconstructionPoints recon =
      resect::LoadReconstructionPoints(conn, o.reconstruction, run.origin_map);
  if (!o.camera_file.empty()) {
    if (fs::is_directory(o.camera_file))
      run.camera_dir = o.camera_file;
    else
      run.fixed_camera = CameraFromFile(o.camera_file);
  }
  if (!o.same_camera.empty())
    run.fixed_camera = resect::ReconstructionCamera(conn, recon.recon_id, o.same_camera);
  const resect::ResectionModel model(recon.points, o.clusters, o.match);
  run.model = &model;
  std::unique_ptr<query::RayScene> scene;
  if (!o.resection.use_gis) {
    // The map's tests are off: nothing of the model is needed.
  } else {
    const query::LoadedScene loaded = query::LoadScene(conn, {});
    scene = std::make_unique<query::RayScene>(loaded.triangles);
    run.scene = scene.get();
    for (const auto& [id, name] : query::LoadLabelLegend(conn).names)
      if (name == "building") run.building_labels.insert(id);
  }
  if (!o.no_gps) run.gps = std::make_unique<GpsToProject>(project->srid);

  const std::map<std::string, std::string> done =
      o.retry ? std::map<std::string, std::string>{}
              : resect::StoredResections(conn, recon.recon_id);
  std::vector<fs::path> todo;
  for (const auto& p : photos)
    if (!done.count(p.filename().string())) todo.push_back(p);
  spdlog::info(
      "{} photo(s): {} to resection, {} done before ({} points with descriptors in {} "
      "clusters)",
      photos.size(), todo.size(), photos.size() - todo.size(), recon.points.points_local.size(),
      model.ClusterCount());

  std::unique_ptr<tbb::global_control> threads;
  if (o.jobs > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<size_t>(o.jobs));
  Progress progress("resection", todo.size(), "photos");
  json report = json::array();
  int posed = 0, refused = 0, errors = 0;
  double seconds = 0;
  // In chunks: the photos of a chunk in parallel, then each stored in its own transaction, so an
  // interrupted run keeps what it finished and a rerun carries on from there.
  constexpr size_t kChunk = 16;
  for (size_t begin = 0; begin < todo.size(); begin += kChunk) {
    const size_t end = std::min(todo.size(), begin + kChunk);
    std::vector<PhotoOutcome> outcomes(end - begin);
    tbb::parallel_for(begin, end,
                      [&](size_t i) { outcomes[i - begin] = ResectOne(todo[i], run, o); });
    for (const PhotoOutcome& out : outcomes) {
      seconds += out.seconds;
      const json j = OutcomeJson(out, run.origin_map);
      if (out.error.empty()) {
        sql::Transaction tx(conn);
        resect::StoreResection(conn, recon.recon_id, out.path.filename().string(),
                               out.path.string(), *out.camera, out.result, run.origin_map,
                               project->crs, j);
        tx.Commit();
        (out.result.posed ? posed : refused)++;
      } else {
        ++errors;
      }
      if (!o.json) PrintOutcome(out);
      report.push_back(j);
      progress.Add(1);
    }
  }
  progress.Finish();
  if (o.json) {
    PrintJson({{"reconstruction", o.reconstruction},
               {"photos", photos.size()},
               {"skipped", photos.size() - todo.size()},
               {"posed", posed},
               {"refused", refused},
               {"errors", errors},
               {"seconds_per_photo", todo.empty() ? 0.0 : seconds / todo.size()},
               {"results", report}});
  } else {
    std::cout << fmt::format("{} posed, {} refused, {} unreadable, {} done before\n", posed,
                             refused, errors, photos.size() - todo.size());
  }
  return errors > 0 ? 1 : 0;
}

}  // namespace

void RegisterResectionCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<ResectionCommandOptions>();
  CLI::App* c = app.add_subcommand(
      "resection", "Pose new photos against an aligned reconstruction, the map vetoing bad poses");
  c->footer(
      "\nEach photo's SIFT is matched to the reconstruction's points cluster by cluster (k-means "
      "of\nthe camera centres); a pose per cluster by RANSAC P3P; a pose below the ground, inside "
      "a\nbuilding, too high or too tilted, or whose inliers the rendered model hides, is "
      "refused.\nEach plausible pose is then matched again against the points the model lets it "
      "see\n(guided, near their projections: repeated facades no longer decide by which twin a "
      "cluster\nsees alone); the one with most such matches becomes a posed image (source "
      "resection) named by\nthe file name, ready for geolift render and context. Photos done "
      "before are "
      "skipped\n(--retry redoes them). Intrinsics: --camera FILE, --same-camera NAME or the "
      "photo's EXIF.\nExample:\n  geolift resection photos/ --reconstruction campus --json > "
      "resection.json\n");
  c->add_option("PHOTO", o->photos, "Photos (JPEG, PNG, TIFF) or folders of them")->required();
  c->add_option("--reconstruction", o->reconstruction, "The aligned reconstruction to match")
      ->required();
  c->add_option(
      "--camera", o->camera_file,
      "Intrinsics: a camera file (no pose needed), or a folder of them named by the photos' stems");
  c->add_option("--same-camera", o->same_camera,
                "Intrinsics: those of this reconstruction image's camera");
  c->add_option("--clusters", o->clusters, "Camera clusters (k-means of the centres)")
      ->capture_default_str();
  c->add_option("--max-height-m", o->resection.gis.max_height_m,
                "Refuse a pose higher above the ground than this")
      ->capture_default_str();
  c->add_option("--max-tilt-deg", o->resection.gis.max_tilt_deg,
                "Refuse a pose tilted more than this from level")
      ->capture_default_str();
  c->add_option("--inlier-px", o->resection.pose.max_error_px, "RANSAC inlier threshold")
      ->capture_default_str();
  c->add_option("--min-inliers", o->resection.pose.min_inliers, "Fewer inliers: no pose")
      ->capture_default_str();
  c->add_option("--ratio", o->match.ratio, "Lowe's ratio test")->capture_default_str();
  c->add_option("--repeats", o->match.max_repeats,
                "Where up to N points are equally near a descriptor (repeated facades), keep a "
                "match with each; 1: the ratio test alone")
      ->capture_default_str();
  c->add_option("--max-features", o->features.max_features, "SIFT keypoints per photo at most")
      ->capture_default_str();
  c->add_option("--gps-radius-m", o->resection.prior_radius_m,
                "With EXIF GPS, only clusters within this distance are tried")
      ->capture_default_str();
  c->add_flag("--no-gis", o->no_gis, "No map tests: the pose with most inliers wins");
  c->add_flag("--no-gps", o->no_gps, "Ignore the photos' EXIF GPS");
  c->add_flag("--no-render-check", o->no_render_check,
              "Skip the check of inliers against the rendered model (and the guided matching)");
  c->add_flag("--no-guided", o->no_guided,
              "Choose among plausible poses by inliers, without guided matching");
  c->add_flag("--no-twin-shifts", o->no_twin_shifts,
              "Do not propose the poses a facade period away from each candidate (repeated "
              "facades) for the map to choose among");
  c->add_option("--guided-radius-px", o->resection.guided_radius_px,
                "Guided matching: a point is a candidate within this many pixels of a keypoint")
      ->capture_default_str();
  c->add_flag("--retry", o->retry, "Resection photos done before again");
  c->add_option("--jobs", o->jobs, "Threads (0: one per core)")->capture_default_str();
  c->add_flag("--json", o->json, "Print a JSON report");
  c->callback([&ctx, o] {
    ctx.action = [&ctx, o] {
      o->resection.use_gis = !o->no_gis;
      o->resection.render_check = !o->no_render_check;
      o->resection.guided_verification = !o->no_guided;
      o->resection.twin_shifts = !o->no_twin_shifts;
      return RunResection(ctx, *o);
    };
  });
}

}  // namespace geolift::cli
