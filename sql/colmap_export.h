// An aligned reconstruction, read from the database as a COLMAP model in map coordinates: what
// `geolift export colmap` writes, so that COLMAP and OpenMVS users go on from the georeferenced
// model. Poses are the posed images' (the alignment applied: metric, map-frame cam_from_world),
// points their map-frame geometry, intrinsics and tracks as ingested.
#pragma once

#include <Eigen/Core>
#include <string>

#include "core/colmap_text.h"
#include "sql/connection.h"

namespace geolift::sql {

enum class ColmapExportFrame {
  // The project's local frame: project CRS coordinates minus the project origin (as OBJ, PLY and
  // glTF have them). Small numbers: nothing is lost where a tool works in float (OpenMVS, COLMAP's
  // viewer).
  kLocal,
  // Project CRS coordinates as they are (easting, northing, height).
  kCrs,
};

struct ColmapExportOptions {
  std::string reconstruction;  // reconstructions.name
  ColmapExportFrame frame = ColmapExportFrame::kLocal;

  // Throws UsageError when no reconstruction is named.
  void Check() const;
};

struct ColmapExport {
  ColmapTextModel model;
  std::string crs;  // the project CRS, "EPSG:N"
  // What was subtracted from project CRS coordinates (zero for kCrs).
  Eigen::Vector3d origin_m = Eigen::Vector3d::Zero();
  int64_t observations_dropped = 0;  // of points or images that have no map position
};

// Reads the reconstruction's cameras, posed images, map-frame points and tracks. Each image's
// POINTS2D are its observations in keypoint order, renumbered 0..n-1 (keypoints without a 3D point
// are not stored); the tracks use the new numbers. Throws Error when there is no such
// reconstruction, it is not aligned, or a camera has no image size.
ColmapExport LoadColmapExport(Connection& conn, const ColmapExportOptions& options);

}  // namespace geolift::sql
