// The descriptors of a reconstruction's 3D points, from the descriptors of their observations:
// the aggregate (the mean of a track's, byte by byte, rounded half up), and its source in a COLMAP
// model's database.db.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <vector>

#include "ingest/sfm/reconstruction.h"
#include "sql/point_descriptors.h"

namespace geolift::ingest {

// Sums the descriptors given for observations, point by point, into their means. Memory: 516
// bytes per point observed (the sums) and a few per observation.
class DescriptorAccumulator {
 public:
  // The points are those `observations` name; Add refers to an observation by its index here.
  explicit DescriptorAccumulator(std::span<const SfmObservation> observations);

  // Adds observation `o`'s 128-byte descriptor (each observation at most once).
  void Add(size_t o, const uint8_t* descriptor);
  int64_t added() const { return added_count_; }

  // The points with at least one descriptor, in point id order: the rounded mean, and the images
  // of the observations added. Image ids must fit 32 bits (they do for every reader: COLMAP's and
  // OpenMVG's are 32-bit, the others count images).
  sql::PointDescriptors Finish() const;

 private:
  std::span<const SfmObservation> observations_;
  std::vector<int64_t> point_ids_;  // ascending, unique
  std::vector<uint32_t> point_of_;  // per observation: its index in point_ids_
  std::vector<uint32_t> sums_;      // 128 per point
  std::vector<uint32_t> counts_;    // per point
  std::vector<bool> added_;         // per observation
  int64_t added_count_ = 0;
};

// Where a COLMAP model's database is looked for when none is named: database.db in the model's
// directory, its parent and grandparent (COLMAP's layout: project/database.db beside
// project/sparse/0), and in the path given and its parent. The first that exists, or nullopt.
std::optional<std::filesystem::path> FindColmapDatabase(const std::filesystem::path& given,
                                                        const std::filesystem::path& model_dir);

// The descriptors of the reconstruction's points from COLMAP's database.db, whose images are
// matched to the model's by name and whose keypoints correspond to the model's points2D by index.
// A model image the database does not have, or an observation whose keypoint is missing or lies
// more than 1e-3 px from the model's point2D, means another model's database: an error naming the
// file and the image. `descriptor_count` gets the number of observations averaged.
sql::PointDescriptors DescriptorsFromColmapDatabase(const Reconstruction& rec,
                                                    const std::filesystem::path& database,
                                                    int64_t& descriptor_count);

}  // namespace geolift::ingest
