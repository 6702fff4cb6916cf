// A writer of COLMAP's SQLite feature database (database.db), in COLMAP 3.8's schema exactly (as
// `colmap database_creator` makes it): tables cameras, images, keypoints, descriptors, matches and
// two_view_geometries, blobs in COLMAP's layouts (keypoints float32 rows x 6: x, y, a11, a12, a21,
// a22; descriptors uint8 rows x 128; matches uint32 rows x 2, point2D indices of the pair's first
// and second image; 3x3 matrices as 9 float64 row-major; qvec float64 w, x, y, z; tvec float64 x3).
// A pair's id is image_id1 * 2147483647 + image_id2 with image_id1 < image_id2.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace geolift::synth {

// COLMAP's camera model ids.
inline constexpr int kColmapSimplePinhole = 0, kColmapPinhole = 1, kColmapSimpleRadial = 2;
// COLMAP's TwoViewGeometry::CALIBRATED: a pair related by a known essential matrix.
inline constexpr int kColmapCalibrated = 2;

struct ColmapDbCamera {
  int64_t camera_id = 0;
  int model_id = kColmapPinhole;
  int width = 0;
  int height = 0;
  std::vector<double> params;
  bool prior_focal_length = true;
};

struct ColmapDbImage {
  int64_t image_id = 0;
  std::string name;
  int64_t camera_id = 0;
  std::vector<float> keypoints;      // rows x 6
  std::vector<uint8_t> descriptors;  // rows x 128, the same rows
  size_t Rows() const { return keypoints.size() / 6; }
};

struct ColmapDbPair {
  int64_t image_id1 = 0;  // less than image_id2
  int64_t image_id2 = 0;
  std::vector<std::array<uint32_t, 2>> matches;  // (point2D index in image 1, in image 2)
  int config = kColmapCalibrated;
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  Eigen::Quaterniond cam2_from_cam1_rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d cam2_from_cam1_translation = Eigen::Vector3d::Zero();
};

// COLMAP's pair id of two image ids (in either order).
int64_t ColmapPairId(int64_t image_id1, int64_t image_id2);

// Creates `path` (replacing a file there) with the schema and these rows: every pair's matches go
// to both `matches` and `two_view_geometries` (they are verified). Throws geolift::Error naming the
// file and SQLite's message, or the row that is inconsistent (descriptor rows unlike keypoint rows,
// a match index out of range, unordered pair ids).
void WriteColmapDatabase(const std::filesystem::path& path,
                         const std::vector<ColmapDbCamera>& cameras,
                         const std::vector<ColmapDbImage>& images,
                         const std::vector<ColmapDbPair>& pairs);

}  // namespace geolift::synth
