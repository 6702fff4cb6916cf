// The camera file: one posed image as JSON, in COLMAP's conventions, read by `geolift image add`
// and `geolift render`, written by `geolift image export`:
//   {"name": ..., "width": W, "height": H, "model": "PINHOLE"|"SIMPLE_PINHOLE"|"SIMPLE_RADIAL"|
//    "RADIAL"|"OPENCV", "params": [...COLMAP order...], "qvec": [qw, qx, qy, qz],
//    "tvec": [tx, ty, tz], "crs": "EPSG:N"}
// with x_cam = R(qvec) * x_map + tvec, x_map in project CRS coordinates; camera x right, y down,
// z forward.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/camera.h"
#include "core/geometry.h"

namespace geolift {

struct PosedCamera {
  std::string name;
  Camera camera;
  Rigid3d cam_from_map;  // map = project CRS coordinates (not shifted by the local origin)
  std::string crs;       // "EPSG:N"
};

// Parses and checks a camera document; errors say `where` (the file) and which member is wrong:
// missing, of the wrong type, non-finite, a zero image size, a quaternion that is not unit (|q|
// more than 1e-6 from 1), an unknown model or a wrong parameter count.
PosedCamera ParseCameraJson(const nlohmann::json& doc, const std::string& where);
PosedCamera ReadCameraFile(const std::filesystem::path& path);
nlohmann::json CameraToJson(const PosedCamera& camera);

}  // namespace geolift
