// COLMAP's database.db (SQLite), as COLMAP 3.x writes it: per image, its keypoints (table
// keypoints: rows x cols float32, cols 2 = x y, 4 = x y scale orientation, 6 = x y and an affine
// shape) and their SIFT descriptors (table descriptors: rows x 128 uint8), keyed by the database's
// image id (table images: image_id, name). Keypoint positions are in COLMAP's pixel convention, as
// the model's points2D are.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "ingest/sqlite.h"

namespace geolift::ingest {

// One image's keypoints and descriptors.
struct ColmapImageFeatures {
  size_t count = 0;
  int keypoint_cols = 0;             // 2, 4 or 6
  std::vector<float> keypoints;      // count x keypoint_cols
  std::vector<uint8_t> descriptors;  // count x 128

  float X(size_t i) const { return keypoints[i * keypoint_cols]; }
  float Y(size_t i) const { return keypoints[i * keypoint_cols + 1]; }
  const uint8_t* Descriptor(size_t i) const { return descriptors.data() + i * 128; }
};

class ColmapDatabase {
 public:
  // Opens the file read-only and checks that it has COLMAP's tables images, keypoints and
  // descriptors; throws Error naming the file (not SQLite, no such table, corrupt) otherwise.
  explicit ColmapDatabase(const std::filesystem::path& path);

  // The database's image id of an image name; nullopt when it has no such image.
  std::optional<int64_t> ImageId(const std::string& name) const;
  // The keypoints and descriptors of an image (`name` for errors). An image without keypoints or
  // descriptors, blobs whose size does not match their rows and cols, descriptors of another
  // width than 128 or other than one per keypoint, and non-finite keypoints are errors naming the
  // file, the table and the image.
  ColmapImageFeatures Read(int64_t image_id, const std::string& name);

  const std::string& path() const { return db_.path(); }

 private:
  void ReadKeypoints(int64_t image_id, const std::string& name, ColmapImageFeatures& out);
  void ReadDescriptors(int64_t image_id, const std::string& name, ColmapImageFeatures& out);

  SqliteDatabase db_;
  std::unordered_map<std::string, int64_t> image_ids_;
  std::optional<SqliteStatement> keypoints_;  // prepared once the tables are checked
  std::optional<SqliteStatement> descriptors_;
};

}  // namespace geolift::ingest
