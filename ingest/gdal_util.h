// GDAL/OGR handles behind RAII, and GDAL's error messages captured instead of printed.
#pragma once

#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <memory>
#include <string>
#include <vector>

namespace geolift::ingest {

struct DatasetCloser {
  void operator()(GDALDataset* ds) const { GDALClose(GDALDataset::ToHandle(ds)); }
};
using DatasetPtr = std::unique_ptr<GDALDataset, DatasetCloser>;

struct SrsReleaser {
  void operator()(OGRSpatialReference* srs) const { srs->Release(); }
};
using SrsPtr = std::unique_ptr<OGRSpatialReference, SrsReleaser>;

struct TransformDeleter {
  void operator()(OGRCoordinateTransformation* ct) const {
    OGRCoordinateTransformation::DestroyCT(ct);
  }
};
using TransformPtr = std::unique_ptr<OGRCoordinateTransformation, TransformDeleter>;

// Registers GDAL's drivers once and turns off anything that would reach the network.
void InitGdal();

// While alive, GDAL's errors and warnings are recorded (warnings also go to the debug log) instead
// of being printed by GDAL. Nested captures stack.
class GdalErrorCapture {
 public:
  GdalErrorCapture();
  ~GdalErrorCapture();
  GdalErrorCapture(const GdalErrorCapture&) = delete;
  GdalErrorCapture& operator=(const GdalErrorCapture&) = delete;

  // The failures recorded so far, joined with "; " (empty when none).
  std::string Failures() const;
  const std::vector<std::string>& warnings() const { return warnings_; }
  void Clear();

 private:
  static void Handler(CPLErr level, CPLErrorNum code, const char* message);
  std::vector<std::string> failures_;
  std::vector<std::string> warnings_;
};

}  // namespace geolift::ingest
