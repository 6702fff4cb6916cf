// A resection run: what `geolift resection` and a resection job's worker share. Made once per run
// (per worker and job), it loads the project's origin, the reconstruction's points with their
// descriptors and camera clusters, the lifted model for the map's tests and the intrinsics; then
// resections photos one at a time (from any thread) and stores each result in the caller's
// transaction, so that the command and the job store exactly the same rows for a photo.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>

#include "core/camera.h"
#include "query/raycaster.h"
#include "resect/photo.h"
#include "resect/resection.h"
#include "resect/resection_db.h"
#include "sql/connection.h"

namespace geolift::resect {

// The options of `geolift resection` that decide a photo's result (all but the photos, --retry,
// --jobs and --json). A resection job keeps them in jobs.arguments.
struct ResectionRunOptions {
  std::string reconstruction;
  // --camera: a camera file (no pose needed) for every photo, or a folder of them named by the
  // photos' stems; empty: --same-camera or the photo's EXIF.
  std::string camera;
  std::string same_camera;  // the intrinsics of this reconstruction image's camera
  int clusters = 10;        // camera clusters (k-means of the centres)
  bool use_gps = true;      // the photos' EXIF GPS as a prior
  ResectionOptions resection;
  FeatureOptions features;
  MatchOptions match;

  // A UsageError naming the option that is wrong.
  void Check() const;
  // The options a job stores; the camera path made absolute (workers run in other folders).
  nlohmann::json ToJson() const;
  // What ToJson wrote; an Error naming the key that is missing or mistyped.
  static ResectionRunOptions FromJson(const nlohmann::json& json);
};

// One photo's resection: the result, or why the photo could not be read (nothing is stored then).
struct PhotoResection {
  std::filesystem::path path;
  std::optional<Camera> camera;
  ResectionResult result;
  std::string error;
  double seconds = 0;
};

class ResectionRun {
 public:
  // Errors name what is missing: the project's CRS, the reconstruction (or its alignment, its
  // descriptors), the camera file or image.
  ResectionRun(sql::Connection& conn, const ResectionRunOptions& options);
  ~ResectionRun();
  ResectionRun(const ResectionRun&) = delete;
  ResectionRun& operator=(const ResectionRun&) = delete;

  // Resections one photo (safe from several threads at once).
  PhotoResection Resect(const std::filesystem::path& photo) const;
  // The photo's report, as `geolift resection --json` lists it (and `resections.report` keeps).
  nlohmann::json Report(const PhotoResection& photo) const;
  // Stores a readable photo's result in the caller's transaction: the posed image (source
  // resection) or the refusal, with its report.
  void Store(sql::Connection& conn, const PhotoResection& photo) const;

  // The photos resectioned before against this reconstruction (posed or refused), by file name.
  std::map<std::string, std::string> Stored(sql::Connection& conn) const;
  // Whether this photo (by file name) was resectioned before against the reconstruction.
  bool Done(sql::Connection& conn, const std::string& photo_name) const;

  int64_t recon_id() const { return recon_id_; }
  size_t points() const { return model_->points().points_local.size(); }
  int clusters() const { return model_->ClusterCount(); }

 private:
  class GpsToProject;

  ResectionRunOptions options_;
  int64_t recon_id_ = 0;
  Eigen::Vector3d origin_map_ = Eigen::Vector3d::Zero();
  std::string crs_;
  std::unique_ptr<ResectionModel> model_;
  std::unique_ptr<query::RayScene> scene_;  // null with --no-gis
  std::set<int> building_labels_;
  std::optional<Camera> fixed_camera_;
  std::filesystem::path camera_dir_;  // --camera DIR: DIR/<photo stem>.json per photo
  std::unique_ptr<GpsToProject> gps_;
};

// What a ResectionRun would refuse at once, checked without loading the points (a job's submit
// checks it once instead of every worker failing every unit): the options, the project's origin,
// the reconstruction (it must exist, be aligned and have descriptors) and the intrinsics.
void CheckResectionRun(sql::Connection& conn, const ResectionRunOptions& options);

// The camera file without a pose (its name and pose members are optional); an Error naming the
// file when it cannot be read or is not a camera.
Camera CameraFromFile(const std::filesystem::path& path);

}  // namespace geolift::resect
