// Posed images in the database: intrinsics and a map-frame pose, stored as cam_from_local (the
// project's local origin subtracted) in doubles, converted to and from map coordinates here.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/camera_file.h"
#include "sql/connection.h"

namespace geolift::sql {

struct PosedImageRecord {
  int64_t id = 0;
  std::string source;  // "sfm:NAME", "manual", "resection"
  PosedCamera camera;  // cam_from_map in project CRS coordinates
  std::optional<int64_t> recon_id;
  std::optional<int64_t> image_id;
  Eigen::Vector3d center_map = Eigen::Vector3d::Zero();

  // "SOURCE/NAME", which names the image even when another source has one of the same name.
  std::string QualifiedName() const { return source + "/" + camera.name; }
};

struct PosedImageLinks {
  std::optional<int64_t> recon_id;
  std::optional<int64_t> image_id;
  std::optional<int64_t> alignment_id;
};

// Inserts one posed image (the project must exist: its origin and SRID are used). Throws Error when
// (source, name) exists unless `replace`, which swaps it.
int64_t InsertPosedImage(Connection& conn, const PosedCamera& camera, const std::string& source,
                         const PosedImageLinks& links, bool replace);

std::vector<PosedImageRecord> ListPosedImages(Connection& conn);

// By "NAME" (when one source has it) or "SOURCE/NAME"; throws Error naming the candidates when the
// name is ambiguous, or saying there is none.
PosedImageRecord FindPosedImage(Connection& conn, const std::string& name);

// Every posed image (`all`; an Error when there is none) or those `names` give (FindPosedImage).
std::vector<PosedImageRecord> SelectPosedImages(Connection& conn, bool all,
                                                const std::vector<std::string>& names);

}  // namespace geolift::sql
