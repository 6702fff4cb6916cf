#include "ingest/gdal_util.h"

#include <cpl_conv.h>
#include <cpl_error.h>
#include <spdlog/spdlog.h>

#include <mutex>

namespace geolift::ingest {

void InitGdal() {
  static std::once_flag once;
  std::call_once(once, [] {
    CPLSetConfigOption("GDAL_HTTP_TIMEOUT", "1");
    CPLSetConfigOption("PROJ_NETWORK", "OFF");
    CPLSetConfigOption("OGR_GEOJSON_MAX_OBJ_SIZE", "0");  // no limit on big GeoJSON objects
    GDALAllRegister();
  });
}

GdalErrorCapture::GdalErrorCapture() { CPLPushErrorHandlerEx(&GdalErrorCapture::Handler, this); }
GdalErrorCapture::~GdalErrorCapture() { CPLPopErrorHandler(); }

void GdalErrorCapture::Handler(CPLErr level, CPLErrorNum /*code*/, const char* message) {
  auto* self = static_cast<GdalErrorCapture*>(CPLGetErrorHandlerUserData());
  if (!self || !message) return;
  if (level == CE_Failure || level == CE_Fatal) {
    self->failures_.emplace_back(message);
  } else if (level == CE_Warning) {
    self->warnings_.emplace_back(message);
    spdlog::debug("GDAL: {}", message);
  }
}

std::string GdalErrorCapture::Failures() const {
  std::string out;
  for (const auto& f : failures_) {
    if (!out.empty()) out += "; ";
    out += f;
  }
  return out;
}

void GdalErrorCapture::Clear() {
  failures_.clear();
  warnings_.clear();
}

}  // namespace geolift::ingest
