// Query photos: their size and EXIF (focal length, 35 mm equivalent, GPS) read through GDAL
// without decoding the pixels, intrinsics from EXIF, and SIFT keypoints and descriptors (OpenCV)
// in COLMAP's conventions. Errors name the file: not an image, a JPEG cut short, too large.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "core/camera.h"
#include "resect/resection.h"

namespace geolift::resect {

struct PhotoInfo {
  std::filesystem::path path;
  int width = 0;
  int height = 0;
  std::optional<double> focal_35mm;                // EXIF FocalLengthIn35mmFilm
  std::optional<double> focal_mm;                  // EXIF FocalLength
  std::optional<double> focal_plane_px_per_mm;     // from FocalPlaneXResolution and its unit
  std::optional<double> gps_lat_deg, gps_lon_deg;  // EXIF GPS, WGS 84
  std::optional<double> gps_alt_m;
};

// Throws Error naming the file when it is not a regular file or not an image GDAL can read.
PhotoInfo ReadPhotoInfo(const std::filesystem::path& photo);

// SIMPLE_RADIAL (k = 0) from the EXIF focal length: the 35 mm equivalent (36 mm across the long
// side), else the focal length in mm and the focal plane resolution; nullopt without either.
std::optional<Camera> CameraFromExif(const PhotoInfo& info);

struct FeatureOptions {
  int max_features = 8000;      // the strongest SIFT keypoints kept
  double max_megapixels = 100;  // larger photos are refused before they are decoded
  int max_side_px = 1600;       // larger photos are downscaled for detection (coordinates kept)

  void Check() const;
};

// SIFT on the photo (grey), keypoints in COLMAP's image coordinates (the top-left pixel's centre
// at (0.5, 0.5)) of the full-size photo, descriptors as uint8 RootSIFT (ToRootSiftBytes).
PhotoFeatures ExtractPhotoFeatures(const PhotoInfo& info, const FeatureOptions& options = {});

}  // namespace geolift::resect
