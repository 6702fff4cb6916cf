#pragma once
// SIFT descriptors of a reconstruction's 3D points (tables point_descriptor_sets and
// point_descriptors, migration 0013): one 128-byte descriptor per point, the mean of its track's,
// with the images whose descriptors went into it. Written by `geolift ingest sfm` (COLMAP's
// database.db) and `geolift features`; read whole by a resection.

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "sql/connection.h"

namespace geolift::sql {

constexpr size_t kDescriptorBytes = 128;
// Points per stored block (a row of point_descriptors).
constexpr size_t kDescriptorBlockPoints = 4096;

// The descriptors of a reconstruction's points, in point id order.
struct PointDescriptors {
  std::vector<int64_t> point_ids;      // ascending
  std::vector<uint8_t> descriptors;    // kDescriptorBytes per point, row-major
  std::vector<uint32_t> track_ends;    // point i's images: track_images[end(i - 1), end(i))
  std::vector<uint32_t> track_images;  // image ids, ascending per point

  size_t size() const { return point_ids.size(); }
  const uint8_t* Descriptor(size_t i) const { return descriptors.data() + i * kDescriptorBytes; }
  std::span<const uint32_t> Images(size_t i) const {
    const uint32_t begin = i == 0 ? 0 : track_ends[i - 1];
    return {track_images.data() + begin, track_ends[i] - begin};
  }
  // Throws Error (naming `what`) unless the arrays fit together: sizes, ascending point ids,
  // non-decreasing track ends that end at track_images.size().
  void Check(const std::string& what) const;
};

// Where a set came from, as point_descriptor_sets records it.
struct DescriptorSetInfo {
  std::string source;            // "colmap-database" or "opencv-sift"
  std::string source_path;       // the database.db, or the image folder
  int64_t descriptor_count = 0;  // track elements averaged
  nlohmann::json options = nlohmann::json::object();
};

// Stores `points` as the reconstruction's descriptors, in the caller's transaction: a fresh
// partition written by one COPY, and its point_descriptor_sets row. The reconstruction must have
// none (DeletePointDescriptors first to replace them).
void StorePointDescriptors(Connection& conn, int64_t recon_id, const PointDescriptors& points,
                           const DescriptorSetInfo& info);

// Drops the reconstruction's descriptors, if it has any; true when it had.
bool DeletePointDescriptors(Connection& conn, int64_t recon_id);

// The reconstruction's descriptors. A reconstruction without any is an error that names it
// (`name`) and says how to get them; so is a stored block that does not fit together.
PointDescriptors LoadPointDescriptors(Connection& conn, int64_t recon_id, const std::string& name);

}  // namespace geolift::sql
