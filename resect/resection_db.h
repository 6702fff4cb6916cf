// What a resection reads of the project: a reconstruction's points in the local frame (its current
// alignment applied) with their descriptors (point_descriptors, migration 0013) and the cameras
// that see them; and where it writes: posed images of source "resection" with their inliers,
// error and cluster (resections, migration 0014), and the photos it refused with the reason.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/camera_file.h"
#include "resect/resection.h"
#include "sql/connection.h"

namespace geolift::resect {

struct ReconstructionPoints {
  int64_t recon_id = 0;
  std::string name;
  ResectionPoints points;          // local frame
  std::vector<int64_t> point_ids;  // per point, sfm point id
  std::vector<int64_t> image_ids;  // per camera of `points`, sfm_images.image_id
  int64_t points_without_descriptor = 0;
  std::string descriptor_source;  // "colmap-database", "opencv-sift"
};

// The reconstruction's id, with the checks of LoadReconstructionPoints but without loading its
// points: an Error when it does not exist, has no descriptors or is not aligned.
int64_t CheckResectable(sql::Connection& conn, const std::string& name);

// Throws Error naming the reconstruction when it does not exist (listing those that do), is not
// aligned to the map, or has no descriptors (saying how to get them).
ReconstructionPoints LoadReconstructionPoints(sql::Connection& conn, const std::string& name,
                                              const Eigen::Vector3d& origin_map);

// The intrinsics of a reconstruction image's camera (--same-camera NAME).
Camera ReconstructionCamera(sql::Connection& conn, int64_t recon_id, const std::string& image_name);

struct StoredResection {
  std::string photo;   // file name: the posed image's name
  std::string status;  // "posed" or "refused"
};

// The photos already resectioned (posed or refused) against this reconstruction, by file name.
std::map<std::string, std::string> StoredResections(sql::Connection& conn, int64_t recon_id);

// Stores one photo's result in the caller's transaction: a posed image (source "resection",
// replacing one of the same name) and its row in `resections`, or the refusal.
void StoreResection(sql::Connection& conn, int64_t recon_id, const std::string& photo_name,
                    const std::string& photo_path, const Camera& camera,
                    const ResectionResult& result, const Eigen::Vector3d& origin_map,
                    const std::string& crs, const nlohmann::json& report);

}  // namespace geolift::resect
