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

// The current alignment of a reconstruction, and (a sample of up to 50,000 of) its points in the
// SfM frame: what ICP refines.
struct CurrentAlignment {
  int64_t recon_id = 0;
  std::string method;
  Sim3d map_from_sfm;
  std::vector<Eigen::Vector3d> points_sfm;
};
CurrentAlignment LoadCurrentAlignment(sql::Connection& conn, const std::string& name);

// Stores `alignment` as the reconstruction's current one, poses its images and positions its
// points, as AlignReconstruction does after fitting.
AlignReport StoreAlignment(sql::Connection& conn, const std::string& name,
                           const Alignment& alignment);

// GPS from a JPEG's EXIF (via GDAL), as latitude, longitude (degrees) and altitude (metres).
std::optional<Eigen::Vector3d> ReadExifGps(const std::filesystem::path& image);

}  // namespace geolift::ingest
