#include "ingest/crs.h"

#include <algorithm>
#include <charconv>
#include <cmath>

#include "core/error.h"

namespace geolift::ingest {

int ParseEpsgCode(const std::string& text) {
  std::string_view digits = text;
  for (const char* prefix : {"EPSG:", "epsg:", "Epsg:"}) {
    if (digits.starts_with(prefix)) digits.remove_prefix(std::string_view(prefix).size());
  }
  int code = 0;
  auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), code);
  if (digits.empty() || ec != std::errc() || ptr != digits.data() + digits.size() || code <= 0) {
    FailUsage("'{}' is not a CRS code; write it as EPSG:N (for example EPSG:28992)", text);
  }
  return code;
}

SrsPtr SrsFromEpsg(int epsg) {
  InitGdal();
  SrsPtr srs(new OGRSpatialReference());
  GdalErrorCapture capture;
  if (srs->importFromEPSG(epsg) != OGRERR_NONE) {
    FailUsage("EPSG:{} is not a CRS that PROJ knows{}", epsg,
              capture.Failures().empty() ? "" : " (" + capture.Failures() + ")");
  }
  srs->SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  return srs;
}

SrsPtr SrsFromUserText(const std::string& text) {
  if (text.rfind("EPSG:", 0) == 0 || text.rfind("epsg:", 0) == 0 ||
      text.find_first_not_of("0123456789") == std::string::npos) {
    return SrsFromEpsg(ParseEpsgCode(text));
  }
  InitGdal();
  SrsPtr srs(new OGRSpatialReference());
  GdalErrorCapture capture;
  if (srs->SetFromUserInput(text.c_str()) != OGRERR_NONE) {
    FailUsage("cannot understand the CRS '{}'", text.substr(0, 200));
  }
  srs->SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  return srs;
}

SrsPtr CloneSrs(const OGRSpatialReference& srs) {
  SrsPtr clone(srs.Clone());
  clone->SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  return clone;
}

std::optional<int> HorizontalEpsg(const OGRSpatialReference& srs) {
  SrsPtr horizontal = CloneSrs(srs);
  if (horizontal->IsCompound()) horizontal->StripVertical();
  GdalErrorCapture capture;
  auto code_of = [](const OGRSpatialReference& s) -> std::optional<int> {
    const char* name = s.GetAuthorityName(nullptr);
    const char* code = s.GetAuthorityCode(nullptr);
    if (name && code && std::string_view(name) == "EPSG") return std::atoi(code);
    return std::nullopt;
  };
  if (auto code = code_of(*horizontal)) return code;
  if (horizontal->AutoIdentifyEPSG() == OGRERR_NONE) {
    if (auto code = code_of(*horizontal)) return code;
  }
  // Last resort: ask PROJ for an equivalent registered CRS (ESRI-flavoured .prj files).
  int count = 0;
  int* confidences = nullptr;
  OGRSpatialReferenceH* matches = horizontal->FindMatches(nullptr, &count, &confidences);
  std::optional<int> found;
  for (int i = 0; i < count && !found; ++i) {
    if (confidences[i] >= 90) found = code_of(*OGRSpatialReference::FromHandle(matches[i]));
  }
  OSRFreeSRSArray(matches);
  CPLFree(confidences);
  return found;
}

int UtmEpsgFor(double longitude_deg, double latitude_deg) {
  int zone = static_cast<int>(std::floor((longitude_deg + 180.0) / 6.0)) + 1;
  zone = std::clamp(zone, 1, 60);
  // The exceptions around Norway and Svalbard.
  if (latitude_deg >= 56 && latitude_deg < 64 && longitude_deg >= 3 && longitude_deg < 12)
    zone = 32;
  if (latitude_deg >= 72 && latitude_deg < 84) {
    if (longitude_deg >= 0 && longitude_deg < 9)
      zone = 31;
    else if (longitude_deg >= 9 && longitude_deg < 21)
      zone = 33;
    else if (longitude_deg >= 21 && longitude_deg < 33)
      zone = 35;
    else if (longitude_deg >= 33 && longitude_deg < 42)
      zone = 37;
  }
  return (latitude_deg >= 0 ? 32600 : 32700) + zone;
}

void CheckProjectEpsg(int epsg) {
  SrsPtr srs = SrsFromEpsg(epsg);
  SrsPtr horizontal = CloneSrs(*srs);
  if (horizontal->IsCompound()) horizontal->StripVertical();
  if (horizontal->IsGeographic()) {
    FailUsage(
        "EPSG:{} is a geographic CRS (degrees); the project needs a projected, metric CRS "
        "such as the UTM zone of the site (geolift picks one when the first layer is "
        "geographic)",
        epsg);
  }
  if (!horizontal->IsProjected()) FailUsage("EPSG:{} is not a projected CRS", epsg);
  const double metres_per_unit = horizontal->GetLinearUnits();
  if (std::abs(metres_per_unit - 1.0) > 1e-9) {
    FailUsage("EPSG:{} measures in units of {} m; the project needs a CRS in metres", epsg,
              metres_per_unit);
  }
}

int ChooseProjectEpsg(const OGRSpatialReference& srs, double centre_x, double centre_y,
                      const std::string& what) {
  SrsPtr horizontal = CloneSrs(srs);
  if (horizontal->IsCompound()) horizontal->StripVertical();
  if (horizontal->IsGeographic()) {
    // Centre in lon/lat (traditional GIS order), whatever the geographic CRS.
    SrsPtr wgs84 = SrsFromEpsg(4326);
    double lon = centre_x, lat = centre_y;
    TransformPtr ct(OGRCreateCoordinateTransformation(horizontal.get(), wgs84.get()));
    if (ct) ct->Transform(1, &lon, &lat);
    if (!std::isfinite(lon) || !std::isfinite(lat) || std::abs(lat) > 84) {
      Fail(
          "{}: cannot pick a UTM zone for data centred at ({}, {}); give the project CRS with "
          "geolift init --crs EPSG:N",
          what, centre_x, centre_y);
    }
    return UtmEpsgFor(lon, lat);
  }
  const std::optional<int> epsg = HorizontalEpsg(*horizontal);
  if (!epsg) {
    Fail(
        "{}: its CRS has no EPSG code that geolift can use as the project CRS; set one with "
        "geolift init --crs EPSG:N",
        what);
  }
  try {
    CheckProjectEpsg(*epsg);
  } catch (const Error& e) {
    Fail("{}: cannot become the project CRS: {}; set one with geolift init --crs EPSG:N", what,
         e.what());
  }
  return *epsg;
}

std::string DescribeSrs(const OGRSpatialReference& srs) {
  const char* name = srs.GetAuthorityName(nullptr);
  const char* code = srs.GetAuthorityCode(nullptr);
  if (name && code) return std::string(name) + ":" + code;
  if (auto epsg = HorizontalEpsg(srs); epsg && !srs.IsCompound())
    return "EPSG:" + std::to_string(*epsg);
  char* wkt = nullptr;
  srs.exportToWkt(&wkt);
  std::string out = wkt ? wkt : "unknown";
  CPLFree(wkt);
  return out;
}

TransformPtr MakeTransform(const OGRSpatialReference& source, const OGRSpatialReference& target,
                           const std::string& what) {
  const char* const options[] = {"IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=NO", nullptr};
  if (source.IsSame(&target, options)) return nullptr;
  GdalErrorCapture capture;
  TransformPtr ct(OGRCreateCoordinateTransformation(&source, &target));
  if (!ct) {
    Fail("{}: no transformation from {} to the project CRS {} ({})", what, DescribeSrs(source),
         DescribeSrs(target), capture.Failures());
  }
  return ct;
}

}  // namespace geolift::ingest
