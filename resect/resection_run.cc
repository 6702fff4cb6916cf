#include "resect/resection_run.h"

#include <fmt/format.h>
#include <ogr_spatialref.h>

#include <Eigen/Geometry>
#include <chrono>
#include <fstream>

#include "core/camera_file.h"
#include "core/error.h"
#include "query/scene_db.h"
#include "sql/project.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace geolift::resect {

void ResectionRunOptions::Check() const {
  if (reconstruction.empty()) FailUsage("give the reconstruction to match: --reconstruction NAME");
  if (!camera.empty() && !same_camera.empty())
    FailUsage("give --camera or --same-camera, not both");
  if (clusters < 1 || clusters > 1000) FailUsage("--clusters must be 1..1000");
  if (resection.prior_local)
    Fail("internal: the GPS prior is the photo's own, not an option of the run");
  resection.Check();
  features.Check();
  match.Check();
}

json ResectionRunOptions::ToJson() const {
  const ResectionOptions& r = resection;
  return {
      {"reconstruction", reconstruction},
      {"camera", camera.empty() ? std::string() : fs::absolute(camera).lexically_normal().string()},
      {"same_camera", same_camera},
      {"clusters", clusters},
      {"use_gps", use_gps},
      {"pose",
       {{"max_error_px", r.pose.max_error_px},
        {"max_iterations", r.pose.max_iterations},
        {"confidence", r.pose.confidence},
        {"min_inliers", r.pose.min_inliers},
        {"refine_rounds", r.pose.refine_rounds}}},
      {"gis",
       {{"max_height_m", r.gis.max_height_m},
        {"max_tilt_deg", r.gis.max_tilt_deg},
        {"ground_tolerance_m", r.gis.ground_tolerance_m}}},
      {"use_gis", r.use_gis},
      {"render_check", r.render_check},
      {"max_contradicted_share", r.max_contradicted_share},
      {"behind_wall_margin_m", r.behind_wall_margin_m},
      {"render_width_px", r.render_width_px},
      {"guided_verification", r.guided_verification},
      {"twin_shifts", r.twin_shifts},
      {"guided_radius_px", r.guided_radius_px},
      {"prior_radius_m", r.prior_radius_m},
      {"features",
       {{"max_features", features.max_features},
        {"max_megapixels", features.max_megapixels},
        {"max_side_px", features.max_side_px}}},
      {"match",
       {{"ratio", match.ratio},
        {"max_repeats", match.max_repeats},
        {"repeat_max_distance", match.repeat_max_distance},
        {"trees", match.trees},
        {"checks", match.checks}}}};
}

ResectionRunOptions ResectionRunOptions::FromJson(const json& j) {
  ResectionRunOptions o;
  ResectionOptions& r = o.resection;
  try {
    o.reconstruction = j.at("reconstruction").get<std::string>();
    o.camera = j.at("camera").get<std::string>();
    o.same_camera = j.at("same_camera").get<std::string>();
    o.clusters = j.at("clusters").get<int>();
    o.use_gps = j.at("use_gps").get<bool>();
    const json& pose = j.at("pose");
    r.pose.max_error_px = pose.at("max_error_px").get<double>();
    r.pose.max_iterations = pose.at("max_iterations").get<int>();
    r.pose.confidence = pose.at("confidence").get<double>();
    r.pose.min_inliers = pose.at("min_inliers").get<int>();
    r.pose.refine_rounds = pose.at("refine_rounds").get<int>();
    const json& gis = j.at("gis");
    r.gis.max_height_m = gis.at("max_height_m").get<double>();
    r.gis.max_tilt_deg = gis.at("max_tilt_deg").get<double>();
    r.gis.ground_tolerance_m = gis.at("ground_tolerance_m").get<double>();
    r.use_gis = j.at("use_gis").get<bool>();
    r.render_check = j.at("render_check").get<bool>();
    r.max_contradicted_share = j.at("max_contradicted_share").get<double>();
    r.behind_wall_margin_m = j.at("behind_wall_margin_m").get<double>();
    r.render_width_px = j.at("render_width_px").get<int>();
    r.guided_verification = j.at("guided_verification").get<bool>();
    r.twin_shifts = j.at("twin_shifts").get<bool>();
    r.guided_radius_px = j.at("guided_radius_px").get<double>();
    r.prior_radius_m = j.at("prior_radius_m").get<double>();
    const json& f = j.at("features");
    o.features.max_features = f.at("max_features").get<int>();
    o.features.max_megapixels = f.at("max_megapixels").get<double>();
    o.features.max_side_px = f.at("max_side_px").get<int>();
    const json& m = j.at("match");
    o.match.ratio = m.at("ratio").get<double>();
    o.match.max_repeats = m.at("max_repeats").get<int>();
    o.match.repeat_max_distance = m.at("repeat_max_distance").get<double>();
    o.match.trees = m.at("trees").get<int>();
    o.match.checks = m.at("checks").get<int>();
  } catch (const json::exception& e) {
    Fail("the resection options {} are not what geolift wrote: {}", j.dump(), e.what());
  }
  o.Check();
  return o;
}

Camera CameraFromFile(const fs::path& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot be read", path.string());
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::exception& e) {
    Fail("{}: not JSON: {}", path.string(), e.what());
  }
  if (!doc.is_object()) Fail("{}: not a camera object", path.string());
  if (!doc.contains("name")) doc["name"] = "camera";
  if (!doc.contains("qvec")) doc["qvec"] = {1, 0, 0, 0};
  if (!doc.contains("tvec")) doc["tvec"] = {0, 0, 0};
  if (!doc.contains("crs")) doc["crs"] = "EPSG:4326";
  return ParseCameraJson(doc, path.string()).camera;
}

// WGS 84 degrees -> the project CRS (x, y), through PROJ.
class ResectionRun::GpsToProject {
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

namespace {

sql::Project LoadProjectWithOrigin(sql::Connection& conn) {
  const auto project = sql::LoadProject(conn);
  if (!project || !project->origin)
    Fail("the project has no CRS and origin yet: ingest a map first");
  return *project;
}

}  // namespace

void CheckResectionRun(sql::Connection& conn, const ResectionRunOptions& options) {
  options.Check();
  LoadProjectWithOrigin(conn);
  const int64_t recon_id = CheckResectable(conn, options.reconstruction);
  if (!options.camera.empty() && !fs::is_directory(options.camera)) CameraFromFile(options.camera);
  if (!options.same_camera.empty()) ReconstructionCamera(conn, recon_id, options.same_camera);
}

ResectionRun::ResectionRun(sql::Connection& conn, const ResectionRunOptions& options)
    : options_(options) {
  options_.Check();
  const sql::Project project = LoadProjectWithOrigin(conn);
  origin_map_ = *project.origin;
  crs_ = project.crs;
  ReconstructionPoints recon = LoadReconstructionPoints(conn, options_.reconstruction, origin_map_);
  recon_id_ = recon.recon_id;
  if (!options_.camera.empty()) {
    if (fs::is_directory(options_.camera))
      camera_dir_ = options_.camera;
    else
      fixed_camera_ = CameraFromFile(options_.camera);
  }
  if (!options_.same_camera.empty())
    fixed_camera_ = ReconstructionCamera(conn, recon_id_, options_.same_camera);
  model_ =
      std::make_unique<ResectionModel>(std::move(recon.points), options_.clusters, options_.match);
  if (options_.resection.use_gis) {  // else the map's tests are off: nothing of the model is needed
    const query::LoadedScene loaded = query::LoadScene(conn, {});
    scene_ = std::make_unique<query::RayScene>(loaded.triangles);
    for (const auto& [id, name] : query::LoadLabelLegend(conn).names)
      if (name == "building") building_labels_.insert(id);
  }
  if (options_.use_gps) gps_ = std::make_unique<GpsToProject>(project.srid);
}

ResectionRun::~ResectionRun() = default;

PhotoResection ResectionRun::Resect(const fs::path& path) const {
  PhotoResection out;
  out.path = path;
  const auto start = std::chrono::steady_clock::now();
  try {
    const PhotoInfo info = ReadPhotoInfo(path);
    std::optional<Camera> camera = fixed_camera_;
    if (!camera_dir_.empty())
      camera = CameraFromFile(camera_dir_ / (path.stem().string() + ".json"));
    if (!camera) camera = CameraFromExif(info);
    if (!camera)
      Fail("{}: no EXIF focal length and no camera given: use --camera FILE or --same-camera NAME",
           path.string());
    if (camera->width != info.width || camera->height != info.height) {
      Fail("{}: the photo is {} x {} but the camera is {} x {}", path.string(), info.width,
           info.height, camera->width, camera->height);
    }
    ResectionOptions options = options_.resection;
    if (gps_ && info.gps_lat_deg && info.gps_lon_deg) {
      if (const auto xy = (*gps_)(*info.gps_lat_deg, *info.gps_lon_deg))
        options.prior_local = *xy - origin_map_.head<2>();
    }
    const PhotoFeatures features = ExtractPhotoFeatures(info, options_.features);
    out.result =
        resect::Resect(*model_, *camera, features, scene_.get(), building_labels_, options);
    out.camera = camera;
  } catch (const Error& e) {
    out.error = e.what();
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

namespace {

json CandidateJson(const ClusterCandidate& c) {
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

}  // namespace

json ResectionRun::Report(const PhotoResection& o) const {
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
    const Eigen::Vector3d c = o.result.cam_from_local.Origin() + origin_map_;
    j["inliers"] = o.result.inliers;
    j["mean_error_px"] = o.result.mean_error_px;
    j["cluster"] = o.result.cluster;
    j["center"] = {c.x(), c.y(), c.z()};
    // cam_from_map, as a camera file has it: x_cam = R(qvec) x_map + tvec.
    const Eigen::Quaterniond q = o.result.cam_from_local.rotation;
    const Eigen::Vector3d t = o.result.cam_from_local.translation - q * origin_map_;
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

void ResectionRun::Store(sql::Connection& conn, const PhotoResection& photo) const {
  if (!photo.error.empty() || !photo.camera)
    Fail("internal: {} was not resectioned ({}): nothing to store", photo.path.string(),
         photo.error);
  StoreResection(conn, recon_id_, photo.path.filename().string(), photo.path.string(),
                 *photo.camera, photo.result, origin_map_, crs_, Report(photo));
}

std::map<std::string, std::string> ResectionRun::Stored(sql::Connection& conn) const {
  return StoredResections(conn, recon_id_);
}

bool ResectionRun::Done(sql::Connection& conn, const std::string& photo_name) const {
  return conn.Query("SELECT 1 FROM resections WHERE recon_id = $1 AND photo = $2", recon_id_,
                    photo_name)
             .Rows() > 0;
}

}  // namespace geolift::resect
