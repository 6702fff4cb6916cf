// `geolift align`: fits a reconstruction's map_from_sfm (GCPs or its geographic reference), stores
// it as the current alignment, poses its images in the map frame and gives its points their
// map-frame position.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "ingest/align.h"
#include "sql/connection.h"

namespace geolift::ingest {

struct AlignRequest {
  std::string name;                                 // the reconstruction
  std::optional<std::filesystem::path> gcp;         // --gcp FILE.csv
  bool from_georef = false;                         // --from-georef
  std::optional<std::filesystem::path> gps;         // --gps FILE.csv: name,lat,lon,alt per image
  std::optional<std::filesystem::path> images_dir;  // where to read EXIF GPS from
  AlignOptions options;

  void Check() const;
};

struct CameraResidual {
  std::string image;
  Eigen::Vector3d gps_map = Eigen::Vector3d::Zero();     // the GPS position in the map frame
  Eigen::Vector3d centre_map = Eigen::Vector3d::Zero();  // the aligned camera centre
  double error_m = 0;
  bool used = true;
};

struct AlignReport {
  Alignment alignment;
  int64_t alignment_id = 0;
  int64_t posed_images = 0;
  int64_t points_positioned = 0;
  std::vector<CameraResidual> cameras;  // GPS residuals, where cameras carry GPS
  std::vector<std::string> skipped_images;
};

// Runs inside the caller's transaction.
AlignReport AlignReconstruction(sql::Connection& conn, const AlignRequest& request);

// GPS from a JPEG's EXIF (via GDAL), as latitude, longitude (degrees) and altitude (metres).
std::optional<Eigen::Vector3d> ReadExifGps(const std::filesystem::path& image);

}  // namespace geolift::ingest
