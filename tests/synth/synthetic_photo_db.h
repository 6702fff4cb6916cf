// The photo database of a synthetic campus from its exact geometry (issue 15), without an SfM run:
// the database cameras' photos are rendered (synthetic_photos.h) and written as JPEG, SIFT
// keypoints are detected in the decoded files (OpenCV), each keypoint is back-projected through the
// exact scene to its 3D point, and keypoints of different images whose 3D points coincide become
// tracks. Written as COLMAP writes a project: images/, database.db (COLMAP 3.8's schema:
// colmap_database.h) and sparse/{cameras,images,points3D}.txt in the scene's SfM frame, where 2D
// point i of an image is keypoint i of database.db.
//
// Keypoints follow COLMAP's conventions: the centre of the top-left pixel is (0.5, 0.5) (OpenCV's
// keypoint + 0.5); the affine shape (a11, a12; a21, a22) = scale * [cos o, -sin o; sin o, cos o]
// with scale = OpenCV's size / 2 (the blob's sigma) and o = OpenCV's angle in radians (clockwise
// in the image, as y points down). Descriptors are OpenCV's SIFT descriptors normalised as COLMAP
// stores its own (L1_ROOT: L1-normalised, square-rooted, then 512 * value rounded and clamped to
// 255, uint8).
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <opencv2/core.hpp>
#include <utility>
#include <vector>

#include "tests/synth/synthetic_campus.h"
#include "tests/synth/synthetic_photos.h"

namespace geolift::synth {

struct SiftOptions {
  int max_features = 8192;
  int octave_layers = 3;
  // OpenCV's threshold is on contrast / octave_layers: 0.02 is COLMAP's default peak threshold
  // (0.02 / 3), so that about as many keypoints are found as COLMAP's extractor finds.
  double contrast_threshold = 0.02;
  double edge_threshold = 10.0;
  void Check() const;
};

struct SiftFeatures {
  std::vector<std::array<float, 6>> keypoints;  // x, y, a11, a12, a21, a22 (COLMAP)
  cv::Mat descriptors;                          // CV_8U, rows x 128 (COLMAP's L1_ROOT bytes)
  size_t Size() const { return keypoints.size(); }
  Eigen::Vector2d Pixel(size_t i) const { return {keypoints[i][0], keypoints[i][1]}; }
  double ScalePx(size_t i) const;  // the blob's sigma in pixels
};

// SIFT on an 8-bit grey or BGR image.
SiftFeatures DetectSift(const cv::Mat& image, const SiftOptions& options = {});

// Descriptor matches (index in a, index in b) that pass Lowe's ratio test and are mutual nearest
// neighbours (L2 on the bytes), as COLMAP's matcher finds them.
std::vector<std::pair<int, int>> MatchSift(const SiftFeatures& a, const SiftFeatures& b,
                                           double max_ratio = 0.8);

// When keypoints of two images are one track.
struct TrackOptions {
  double max_point_distance_m = 0.03;      // their back-projected 3D points are this close
  double max_reprojection_px = 1.5;        // each 3D point projects this near the other keypoint
  double max_scale_ratio = 2.0;            // their blob sizes on the surface agree this well
  double max_track_reprojection_px = 1.0;  // the track's point projects this near every member
  int min_track_length = 2;
  int min_pair_matches = 15;  // image pairs with fewer shared tracks get no matches rows
  void Check() const;
};

struct PhotoDatabaseOptions {
  PhotoOptions photo;
  SiftOptions sift;
  TrackOptions tracks;
  int jpeg_quality = 95;
  void Check() const;
};

// Where a keypoint is on the exact scene: the patch its pixel sees and the point there, or invalid
// when the pixel's neighbourhood (one pixel around) sees more than one plane (an occluding edge:
// the point would depend on the view).
struct KeypointTruth {
  bool valid = false;
  int patch = -1;
  int plane = -1;  // patches on one plane share it (the ground polygons at one height)
  Eigen::Vector3d xyz_map = Eigen::Vector3d::Zero();
  double scale_m = 0.0;  // the blob's sigma on the surface
};

struct PhotoDatabaseImage {
  std::vector<uchar> jpeg;           // the photo as written to images/
  SiftFeatures features;             // detected in the decoded JPEG
  std::vector<KeypointTruth> truth;  // per keypoint
};

struct PhotoDatabase {
  std::vector<PhotoDatabaseImage> images;  // per scene camera
  // The scene with the tracks for points (observations: camera index, keypoint index, keypoint
  // pixel; xyz_map the mean of the members' exact points).
  SynthScene model;
  std::vector<std::vector<Eigen::Vector2d>> Points2d() const;  // per image, every keypoint
  // Per image pair (i < j, camera indices), the keypoint pairs of their shared tracks.
  std::vector<std::pair<std::pair<int, int>, std::vector<std::array<uint32_t, 2>>>> Matches(
      int min_matches) const;
};

// Back-projects the keypoints of one photo of `camera` through the exact scene.
std::vector<KeypointTruth> KeypointTruths(const PhotoScene& scene, const SynthCamera& camera,
                                          const Photo& photo, const SiftFeatures& features);
// Tracks from the keypoints of every image (by camera index), as SynthPoints with observations.
std::vector<SynthPoint> BuildTracks(const PhotoScene& scene,
                                    const std::vector<PhotoDatabaseImage>& images,
                                    const TrackOptions& options);

PhotoDatabase BuildPhotoDatabase(const PhotoScene& scene, const PhotoDatabaseOptions& options = {});
// Writes dir/images/<name>, dir/database.db and dir/sparse/{cameras,images,points3D}.txt.
void WritePhotoDatabase(const PhotoDatabase& database, const std::filesystem::path& dir,
                        int min_pair_matches = 15);

// Renders every test camera's photo to dir/<name> (JPEG).
void WriteTestPhotos(const PhotoScene& scene, const std::filesystem::path& dir,
                     const PhotoOptions& options = {}, int jpeg_quality = 95);

// The JPEG bytes of a rendered photo.
std::vector<uchar> EncodeJpeg(const cv::Mat& image, int quality);

}  // namespace geolift::synth
