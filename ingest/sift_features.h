// `geolift features`: SIFT descriptors of a stored reconstruction's points, computed with OpenCV on
// its images at the stored observations, for models that come without them (OpenMVG, OpenSfM,
// Bundler, COLMAP without its database.db).
//
// Per image: OpenCV's SIFT detector finds its keypoints; each observation takes the scale,
// orientation and octave of the nearest detection within match_radius_px (the detector that made
// the model found a keypoint there, and SIFT finds it again), at the observation's own position;
// an observation with none near gets the image's median detection scale, upright (angle 0), and
// is counted as a fallback. The descriptors are converted as COLMAP's extraction does by default
// (L1-root, "RootSIFT": L1-normalised, square-rooted, times 512, rounded, at most 255), so that
// they compare with those a COLMAP database gives, and averaged per point
// (DescriptorAccumulator).
#pragma once

#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <string>
#include <vector>

#include "sql/connection.h"

namespace geolift::ingest {

struct FeaturesOptions {
  std::string name;                  // the reconstruction
  std::filesystem::path images_dir;  // its images, by the names the reconstruction stores
  int jobs = 1;                      // images at once (1: OpenCV's threads work within an image)
  bool replace = false;              // recompute descriptors the reconstruction has
  double match_radius_px = 2.0;      // how far a detection may be from its observation

  void Check() const;
};

struct FeaturesReport {
  std::string name;
  int64_t recon_id = 0;
  int64_t images = 0;
  int64_t observations = 0;  // descriptors computed and averaged
  int64_t points = 0;        // points given a descriptor
  int64_t matched = 0;       // observations with a detection within the radius
  int64_t fallback = 0;      // observations without (median scale, upright)
  int64_t outside = 0;       // observations outside their image, left out
  bool replaced = false;
};

// Computes and stores the descriptors of reconstruction options.name, in the caller's
// transaction. Every image must be in images_dir and readable (JPEG, PNG, TIFF, ... as OpenCV
// reads them) at the size its camera says; a missing, unreadable or truncated image is an error
// naming the file, and nothing is stored.
FeaturesReport ComputePointFeatures(sql::Connection& conn, const FeaturesOptions& options);

// The 8-bit grey image at `path` (EXIF orientation ignored: observations are in the stored
// pixels). Throws Error naming the file when it is missing, not an image, or truncated.
cv::Mat ReadGreyImage(const std::filesystem::path& path);

// COLMAP's conversion of a float SIFT descriptor (one row of 128) to bytes, L1-root.
void SiftToL1RootBytes(const float* descriptor, uint8_t* out);

// The keypoints at which `observations_px` (COLMAP pixel convention) are described in `image`:
// the nearest of `detections` within radius_px (its size, angle and octave; of equally near ones
// the first in `detections`), else the median detection's size and octave, upright. `matched` gets,
// per keypoint, whether a detection was near.
std::vector<cv::KeyPoint> KeypointsAtObservations(const std::vector<cv::KeyPoint>& detections,
                                                  const std::vector<cv::Point2d>& observations_px,
                                                  double radius_px, std::vector<bool>& matched);

}  // namespace geolift::ingest
