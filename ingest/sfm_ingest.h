// Ingest of SfM reconstructions and point clouds into the sfm_* tables.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "ingest/sfm/reconstruction.h"
#include "sql/connection.h"

namespace geolift::ingest {

struct SfmIngestOptions {
  std::filesystem::path path;
  std::string name;  // the reconstruction's name in the project (unique)
  SfmFormat format = SfmFormat::kAuto;
  // Marks a cloud (e.g. lidar) as already in map coordinates of this CRS; its points are
  // reprojected to the project CRS if it differs.
  std::optional<std::string> crs;
  // Swap an earlier reconstruction of the same name or content for this one.
  bool replace = false;
  // Points per COPY batch.
  size_t batch_points = 1 << 16;
  // COLMAP: the database.db whose keypoints and SIFT descriptors give the points' descriptors
  // (sql/point_descriptors.h). Unset: database.db beside the model when there is one
  // (FindColmapDatabase). Other formats have no database: `geolift features` computes theirs.
  std::optional<std::filesystem::path> database;
  bool descriptors = true;  // false: no descriptors, whatever database there is

  void Check() const;
};

struct SfmDescriptorReport {
  std::string database;  // the file read
  int64_t points = 0;    // points given a descriptor
  int64_t averaged = 0;  // observations' descriptors averaged into them
};

struct SfmIngestReport {
  std::string name;
  std::string format;
  int64_t recon_id = 0;
  int64_t cameras = 0;
  int64_t images = 0;
  int64_t points = 0;
  int64_t observations = 0;
  std::optional<std::string> crs;  // set when the points are in map coordinates
  std::optional<int64_t> replaced_id;
  std::vector<std::string> warnings;
  std::optional<SfmDescriptorReport> descriptors;  // set when the ingest stored descriptors
  double read_and_load_s = 0;  // wall time of reading + COPY (the caller's commit not included)
};

// Reads options.path and stores it. Runs inside the caller's transaction: on error it throws and
// nothing remains after the caller rolls back.
// `on_points`, when set, sees every batch of points as stored (in project CRS coordinates for a
// cloud with a CRS, else in the reconstruction's frame), with the number of points the file
// declares (0 when it does not say).
using PointBatchSink = std::function<void(const std::vector<SfmPoint>& batch, uint64_t total)>;
SfmIngestReport IngestSfm(sql::Connection& conn, const SfmIngestOptions& options,
                          const PointBatchSink& on_points = {});

}  // namespace geolift::ingest
