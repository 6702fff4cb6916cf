// An SfM reconstruction or point cloud as read from disk, before it goes into the database.
// Readers (one per format) fill it; ingest/sfm_ingest.cc writes it. Poses follow COLMAP's
// convention: x_cam = R(cam_from_world_rotation) * x_world + cam_from_world_translation, camera x
// right, y down, z forward; pixel coordinates have their origin at the top-left corner of the
// top-left pixel.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace geolift::ingest {

struct SfmCamera {
  int64_t camera_id = 0;
  std::string
      model;  // a COLMAP model name: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, ...
  std::optional<int> width;  // pixels; unknown for some Bundler inputs
  std::optional<int> height;
  std::vector<double> params;  // in COLMAP's order for `model`
};

struct SfmImage {
  int64_t image_id = 0;
  std::string name;
  int64_t camera_id = 0;
  Eigen::Quaterniond cam_from_world_rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d cam_from_world_translation = Eigen::Vector3d::Zero();
  // GPS position (degrees, degrees, metres) where the format carries one.
  std::optional<Eigen::Vector3d> gps_lat_lon_alt;
};

// One 2D observation of a 3D point (an element of the point's track).
struct SfmObservation {
  int64_t image_id = 0;
  int32_t point2d_idx = 0;  // index of the keypoint in its image
  double x_px = 0;
  double y_px = 0;
  int64_t point_id = 0;
};

struct SfmPoint {
  int64_t point_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  std::optional<std::array<uint8_t, 3>> rgb;
  std::optional<float> error;  // reprojection error, pixels
  int32_t track_length = 0;
  std::optional<uint8_t> classification;  // LAS class
  std::optional<uint16_t> intensity;      // LAS intensity
};

// OpenSfM's reference_lla: the origin of a local east-north-up frame.
struct GeoReference {
  double latitude_deg = 0;
  double longitude_deg = 0;
  double altitude_m = 0;
};

// Points arrive in batches so that clouds larger than memory stream through.
class PointSource {
 public:
  virtual ~PointSource() = default;
  // The number of points if the header says so.
  virtual std::optional<uint64_t> TotalHint() const = 0;
  // Appends up to `max_points` points to `out` (which the caller clears) and returns how many;
  // 0 means the end. Throws Error naming the file, the point and the reason on bad data.
  virtual size_t Read(std::vector<SfmPoint>& out, size_t max_points) = 0;
};

// A PointSource over points already in memory.
class VectorPointSource : public PointSource {
 public:
  explicit VectorPointSource(std::vector<SfmPoint> points) : points_(std::move(points)) {}
  std::optional<uint64_t> TotalHint() const override { return points_.size(); }
  size_t Read(std::vector<SfmPoint>& out, size_t max_points) override {
    const size_t n = std::min(max_points, points_.size() - next_);
    out.insert(out.end(), points_.begin() + next_, points_.begin() + next_ + n);
    next_ += n;
    return n;
  }

 private:
  std::vector<SfmPoint> points_;
  size_t next_ = 0;
};

struct Reconstruction {
  std::string format;  // "colmap", "openmvg", "opensfm", "bundler", "ply", "las"
  std::vector<SfmCamera> cameras;
  std::vector<SfmImage> images;  // registered images only
  std::vector<SfmObservation> observations;
  std::unique_ptr<PointSource> points;
  std::optional<GeoReference> reference_lla;
  // A CRS the file itself declares (LAS GeoKeys or WKT record), as "EPSG:N" or WKT.
  std::optional<std::string> declared_crs;
  // Every file read, in a fixed order: their content hash identifies the source.
  std::vector<std::filesystem::path> source_files;
  // COLMAP: the directory the model was read from (its database.db is looked for from there).
  std::filesystem::path model_dir;
  // Things worth telling the user that do not stop the ingest.
  std::vector<std::string> warnings;
};

enum class SfmFormat { kAuto, kColmap, kOpenMvg, kOpenSfm, kBundler, kPly, kLas };

// "colmap" -> kColmap, ...; throws UsageError on an unknown name.
SfmFormat ParseSfmFormat(const std::string& name);
const char* SfmFormatName(SfmFormat format);

// Guesses the format from what PATH is: a COLMAP model directory (cameras/images/points3D .txt or
// .bin), an OpenMVG sfm_data.json, an OpenSfM reconstruction.json, a Bundler bundle.out (with
// list.txt beside it), a .ply or a .las file. Looks at the content, not only the name. Throws Error
// naming PATH when it is none of these.
SfmFormat DetectSfmFormat(const std::filesystem::path& path);

// Reads PATH in the given format (kAuto: detect). Cameras, images and observations are read and
// cross-checked eagerly; points are eager for SfM formats and streamed for PLY and LAS.
Reconstruction ReadReconstruction(const std::filesystem::path& path, SfmFormat format);

// The number of parameters of a COLMAP camera model, or nullopt for an unknown model name.
std::optional<int> ColmapModelParamCount(const std::string& model);
// COLMAP's numeric model id (as in cameras.bin) to its name; nullopt when unknown.
std::optional<std::string> ColmapModelName(int model_id);

}  // namespace geolift::ingest
