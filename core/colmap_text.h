// A COLMAP sparse model as its three text files hold it (cameras.txt, images.txt, points3D.txt),
// written from plain values: what `geolift export colmap` hands to COLMAP and OpenMVS.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace geolift {

struct ColmapCameraRow {
  int64_t camera_id = 0;
  std::string model;  // COLMAP's name: PINHOLE, SIMPLE_RADIAL, OPENCV, ...
  int width_px = 0;
  int height_px = 0;
  std::vector<double> params;  // in COLMAP's order for `model`
};

struct ColmapPoint2D {
  double x_px = 0;  // origin at the top-left corner of the top-left pixel
  double y_px = 0;
  int64_t point3d_id = -1;  // -1: not triangulated
};

struct ColmapImageRow {
  int64_t image_id = 0;
  // cam_from_world: x_cam = R(qvec) * x_world + tvec; qvec = (qw, qx, qy, qz).
  std::array<double, 4> qvec{1, 0, 0, 0};
  Eigen::Vector3d tvec = Eigen::Vector3d::Zero();
  int64_t camera_id = 0;
  std::string name;  // no white space: COLMAP's text format splits on it
  std::vector<ColmapPoint2D> points2d;
};

struct ColmapTrackElement {
  int64_t image_id = 0;
  int32_t point2d_idx = 0;  // index into that image's points2d
};

struct ColmapPoint3DRow {
  int64_t point_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  std::array<uint8_t, 3> rgb{};
  double error_px = -1;  // mean reprojection error; -1 unknown (COLMAP's own convention)
  std::vector<ColmapTrackElement> track;
};

struct ColmapTextModel {
  std::vector<ColmapCameraRow> cameras;
  std::vector<ColmapImageRow> images;
  std::vector<ColmapPoint3DRow> points;
};

// Writes dir/cameras.txt, dir/images.txt and dir/points3D.txt (dir is created if missing), each to
// a temporary file renamed into place. Doubles are written with 17 significant digits, so that a
// reader gets back exactly the values given. Throws Error naming the file and the record when
// dir is not a directory, an image name holds white space, a value is not finite or a file
// cannot be written.
void WriteColmapText(const std::filesystem::path& dir, const ColmapTextModel& model);

// Writes `text` to a temporary file beside `path` and renames it onto `path`; throws Error naming
// `path` on failure, leaving no temporary file.
void WriteTextFileAtomically(const std::filesystem::path& path, const std::string& text);

}  // namespace geolift
