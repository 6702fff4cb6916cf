#include "resect/photo.h"

#include <fmt/format.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <regex>

#include "core/error.h"
#include "ingest/gdal_util.h"

namespace geolift::resect {
namespace {

namespace fs = std::filesystem;

// EXIF rationals as GDAL prints them: "(4.5)" or "(52) (0) (30.5)".
std::vector<double> ExifNumbers(const char* text) {
  std::vector<double> out;
  if (!text) return out;
  static const std::regex number(R"(\(\s*([-+0-9.eE]+)\s*\))");
  const std::string s = text;
  for (auto it = std::sregex_iterator(s.begin(), s.end(), number); it != std::sregex_iterator();
       ++it) {
    char* end = nullptr;
    const std::string m = (*it)[1].str();
    const double v = std::strtod(m.c_str(), &end);
    if (end == m.c_str() + m.size() && std::isfinite(v)) out.push_back(v);
  }
  if (out.empty()) {  // a bare number ("28")
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (end != s.c_str() && std::isfinite(v)) out.push_back(v);
  }
  return out;
}

std::optional<double> ExifValue(GDALDataset& ds, const char* key) {
  const auto v = ExifNumbers(ds.GetMetadataItem(key));
  if (v.empty() || !(v[0] > 0)) return std::nullopt;
  return v[0];
}

std::optional<double> ExifDegrees(GDALDataset& ds, const char* key, const char* ref) {
  const auto v = ExifNumbers(ds.GetMetadataItem(key));
  if (v.size() != 3) return std::nullopt;
  double deg = v[0] + v[1] / 60 + v[2] / 3600;
  const char* r = ds.GetMetadataItem(ref);
  if (r && (r[0] == 'S' || r[0] == 'W')) deg = -deg;
  return deg;
}

// A JPEG ends with the EOI marker (FF D9), perhaps followed by padding; a file cut short does not,
// and OpenCV would decode it with a grey bottom and only a warning.
void CheckJpegComplete(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char magic[2] = {0, 0};
  in.read(reinterpret_cast<char*>(magic), 2);
  if (magic[0] != 0xFF || magic[1] != 0xD8) return;  // not a JPEG
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  const std::streamoff tail = std::min<std::streamoff>(size, 4096);
  std::string bytes(static_cast<size_t>(tail), '\0');
  in.seekg(size - tail);
  in.read(bytes.data(), tail);
  size_t end = bytes.size();
  while (end > 0 && (bytes[end - 1] == '\0' || bytes[end - 1] == '\n' || bytes[end - 1] == ' '))
    --end;
  if (end < 2 || static_cast<unsigned char>(bytes[end - 2]) != 0xFF ||
      static_cast<unsigned char>(bytes[end - 1]) != 0xD9) {
    Fail("{}: the JPEG is cut short (no end-of-image marker): copy it again", path.string());
  }
}

}  // namespace

PhotoInfo ReadPhotoInfo(const fs::path& photo) {
  struct stat st {};
  if (::stat(photo.c_str(), &st) != 0) Fail("{}: no such photo", photo.string());
  if (!S_ISREG(st.st_mode)) Fail("{}: not a regular file", photo.string());
  ingest::InitGdal();
  ingest::GdalErrorCapture errors;
  const char* const raster_only[] = {"JPEG", "PNG", "GTiff", "WEBP", "BMP", nullptr};
  ingest::DatasetPtr ds(GDALDataset::FromHandle(
      GDALOpenEx(photo.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY, raster_only, nullptr, nullptr)));
  if (!ds || ds->GetRasterCount() < 1) {
    Fail("{}: not an image (JPEG, PNG or TIFF){}", photo.string(),
         errors.Failures().empty() ? "" : ": " + errors.Failures());
  }
  PhotoInfo info;
  info.path = photo;
  info.width = ds->GetRasterXSize();
  info.height = ds->GetRasterYSize();
  info.focal_35mm = ExifValue(*ds, "EXIF_FocalLengthIn35mmFilm");
  info.focal_mm = ExifValue(*ds, "EXIF_FocalLength");
  if (const auto res = ExifValue(*ds, "EXIF_FocalPlaneXResolution")) {
    const auto unit = ExifValue(*ds, "EXIF_FocalPlaneResolutionUnit");  // 2 inch, 3 cm, 4 mm
    const double per_mm = unit && *unit == 3 ? 0.1 : unit && *unit == 4 ? 1.0 : 1.0 / 25.4;
    info.focal_plane_px_per_mm = *res * per_mm;
  }
  info.gps_lat_deg = ExifDegrees(*ds, "EXIF_GPSLatitude", "EXIF_GPSLatitudeRef");
  info.gps_lon_deg = ExifDegrees(*ds, "EXIF_GPSLongitude", "EXIF_GPSLongitudeRef");
  if (const auto alt = ExifNumbers(ds->GetMetadataItem("EXIF_GPSAltitude")); !alt.empty())
    info.gps_alt_m = alt[0];
  return info;
}

std::optional<Camera> CameraFromExif(const PhotoInfo& info) {
  double focal_px = 0;
  const double long_side = std::max(info.width, info.height);
  if (info.focal_35mm) {
    focal_px = *info.focal_35mm / 36.0 * long_side;
  } else if (info.focal_mm && info.focal_plane_px_per_mm) {
    focal_px = *info.focal_mm * *info.focal_plane_px_per_mm;
  } else {
    return std::nullopt;
  }
  Camera camera;
  camera.model = CameraModel::kSimpleRadial;
  camera.width = info.width;
  camera.height = info.height;
  camera.params = {focal_px, info.width / 2.0, info.height / 2.0, 0.0};
  camera.Check();
  return camera;
}

void FeatureOptions::Check() const {
  if (max_features < 16) FailUsage("--max-features must be at least 16");
  if (!(max_megapixels > 0)) FailUsage("the largest photo must be a positive size");
  if (max_side_px < 64) FailUsage("--max-side-px must be at least 64");
}

PhotoFeatures ExtractPhotoFeatures(const PhotoInfo& info, const FeatureOptions& options) {
  options.Check();
  const double megapixels = static_cast<double>(info.width) * info.height / 1e6;
  if (megapixels > options.max_megapixels) {
    Fail("{}: {} x {} is {:.0f} megapixels, more than the {:.0f} this reads", info.path.string(),
         info.width, info.height, megapixels, options.max_megapixels);
  }
  CheckJpegComplete(info.path);
  const cv::Mat grey = cv::imread(info.path.string(), cv::IMREAD_GRAYSCALE);
  if (grey.empty()) Fail("{}: the image cannot be decoded", info.path.string());
  if (grey.cols != info.width || grey.rows != info.height) {
    Fail("{}: decoded as {} x {}, but its header says {} x {}", info.path.string(), grey.cols,
         grey.rows, info.width, info.height);
  }
  const double scale =
      std::min(1.0, options.max_side_px / static_cast<double>(std::max(grey.cols, grey.rows)));
  cv::Mat work = grey;
  if (scale < 1) cv::resize(grey, work, cv::Size(), scale, scale, cv::INTER_AREA);
  const cv::Ptr<cv::SIFT> sift = cv::SIFT::create(options.max_features);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  sift->detectAndCompute(work, cv::noArray(), keypoints, descriptors);
  PhotoFeatures out;
  out.keypoints_px.reserve(keypoints.size());
  out.descriptors.resize(keypoints.size() * kSiftDims);
  for (size_t i = 0; i < keypoints.size(); ++i) {
    // OpenCV puts the top-left pixel's centre at (0, 0), COLMAP at (0.5, 0.5).
    out.keypoints_px.emplace_back((keypoints[i].pt.x + 0.5) / scale,
                                  (keypoints[i].pt.y + 0.5) / scale);
    ToRootSiftBytes(descriptors.ptr<float>(static_cast<int>(i)),
                    out.descriptors.data() + i * kSiftDims);
  }
  return out;
}

}  // namespace geolift::resect
