// OpenSfM reconstruction.json: a list of reconstructions, of which the first is read.
//
// Cameras (OpenSfM keeps intrinsics normalised by size = max(width, height), with the image centre
// as origin, x right, y down; in COLMAP pixels that centre is (width/2, height/2)):
//   perspective   focal, k1, k2                           -> RADIAL f*size, w/2, h/2, k1, k2
//   brown         focal_x/_y, c_x/_y, k1, k2, p1, p2, k3  -> OPENCV (k3 == 0) or FULL_OPENCV,
//                                                            cx = w/2 + c_x*size, ...
//   fisheye       focal, k1, k2                           -> RADIAL_FISHEYE f*size, w/2, h/2, k1,
//   k2 fisheye_opencv focal_x/_y, c_x/_y, k1..k4             -> OPENCV_FISHEYE radial focal_x/_y,
//   c_x/_y, k1, k2              -> OPENCV with p1 = p2 = 0 simple_radial focal_x/_y, c_x/_y, k1 ->
//   OPENCV with k2 = p1 = p2 = 0 spherical, equirectangular                            ->
//   "SPHERICAL", no params (a warning)
// Every model maps exactly (OpenSfM's distortion formulas are COLMAP's). Camera ids are 1..M in
// the order of sorted camera names, image ids 1..N in the order of sorted shot names.
// Shots: "rotation" is the axis-angle vector of cam_from_world, "translation" its t. Their
// "gps_position" is in the same local east-north-up frame as the reconstruction; it is converted
// to latitude/longitude/altitude (WGS84) with reference_lla, and dropped (a warning) without it.
// Points: coordinates and colour (0-255); OpenSfM keeps tracks in tracks.csv, which is not read.
#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>

#include "core/error.h"
#include "ingest/sfm/json_util.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

namespace {

constexpr double kWgs84A = 6378137.0;
constexpr double kWgs84B = 6356752.314245;
constexpr double kDegToRad = std::numbers::pi / 180.0;

Eigen::Vector3d EcefFromLla(double lat_deg, double lon_deg, double alt_m) {
  const double a2 = kWgs84A * kWgs84A, b2 = kWgs84B * kWgs84B;
  const double lat = lat_deg * kDegToRad, lon = lon_deg * kDegToRad;
  const double l =
      1.0 / std::sqrt(a2 * std::cos(lat) * std::cos(lat) + b2 * std::sin(lat) * std::sin(lat));
  return {(a2 * l + alt_m) * std::cos(lat) * std::cos(lon),
          (a2 * l + alt_m) * std::cos(lat) * std::sin(lon), (b2 * l + alt_m) * std::sin(lat)};
}

// (latitude, longitude, altitude) of an ECEF point (Bowring's formula, as OpenSfM's geo.py).
Eigen::Vector3d LlaFromEcef(const Eigen::Vector3d& ecef) {
  const double a = kWgs84A, b = kWgs84B;
  const double ea = std::sqrt((a * a - b * b) / (a * a));
  const double eb = std::sqrt((a * a - b * b) / (b * b));
  const double p = std::hypot(ecef.x(), ecef.y());
  const double theta = std::atan2(ecef.z() * a, p * b);
  const double lon = std::atan2(ecef.y(), ecef.x());
  const double lat = std::atan2(ecef.z() + eb * eb * b * std::pow(std::sin(theta), 3),
                                p - ea * ea * a * std::pow(std::cos(theta), 3));
  const double n = a / std::sqrt(1 - ea * ea * std::sin(lat) * std::sin(lat));
  const double alt = p / std::cos(lat) - n;
  return {lat / kDegToRad, lon / kDegToRad, alt};
}

// A reference on the Earth: latitude within +-90, longitude within +-180 degrees, altitude from the
// deepest trench to well above the highest mountain (kMaxAltitudeM).
void CheckGeoReference(const JsonDoc& doc, const GeoReference& r, const std::string& where) {
  constexpr double kMaxAltitudeM = 100000;
  if (std::abs(r.latitude_deg) > 90)
    doc.FailAt(where + ".latitude",
               fmt::format("{} is not a latitude (-90 to 90)", r.latitude_deg));
  if (std::abs(r.longitude_deg) > 180) {
    doc.FailAt(where + ".longitude",
               fmt::format("{} is not a longitude (-180 to 180)", r.longitude_deg));
  }
  if (r.altitude_m < -12000 || r.altitude_m > kMaxAltitudeM) {
    doc.FailAt(where + ".altitude",
               fmt::format("{} m is not an altitude on the Earth (-12000 to {} m)", r.altitude_m,
                           kMaxAltitudeM));
  }
}

// Latitude/longitude/altitude of a point in the east-north-up frame at `reference`.
Eigen::Vector3d LlaFromTopocentric(const Eigen::Vector3d& enu, const GeoReference& reference) {
  const double lat = reference.latitude_deg * kDegToRad;
  const double lon = reference.longitude_deg * kDegToRad;
  Eigen::Matrix3d ecef_from_enu;
  ecef_from_enu.col(0) << -std::sin(lon), std::cos(lon), 0;
  ecef_from_enu.col(1) << -std::sin(lat) * std::cos(lon), -std::sin(lat) * std::sin(lon),
      std::cos(lat);
  ecef_from_enu.col(2) << std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon),
      std::sin(lat);
  const Eigen::Vector3d origin =
      EcefFromLla(reference.latitude_deg, reference.longitude_deg, reference.altitude_m);
  return LlaFromEcef(origin + ecef_from_enu * enu);
}

SfmCamera ConvertCamera(const JsonDoc& doc, const Json& j, const std::string& name,
                        int64_t camera_id, const std::string& where,
                        std::vector<std::string>& warnings) {
  SfmCamera camera;
  camera.camera_id = camera_id;
  const std::string type =
      doc.String(doc.Member(j, "projection_type", where), where + ".projection_type");
  const int64_t width = doc.Integer(j, "width", where);
  const int64_t height = doc.Integer(j, "height", where);
  if (width <= 0 || height <= 0 || width > 1000000 || height > 1000000) {
    doc.FailAt(where, fmt::format("implausible image size {}x{}", width, height));
  }
  camera.width = static_cast<int>(width);
  camera.height = static_cast<int>(height);
  const double size = static_cast<double>(std::max(width, height));
  const double half_w = width / 2.0, half_h = height / 2.0;
  auto opt = [&](const char* key) {
    const Json* v = doc.OptionalMember(j, key);
    return v ? doc.Number(*v, where + "." + key) : 0.0;
  };
  auto num = [&](const char* key) { return doc.Number(j, key, where); };
  if (type == "perspective") {
    camera.model = "RADIAL";
    camera.params = {num("focal") * size, half_w, half_h, opt("k1"), opt("k2")};
  } else if (type == "brown") {
    const double fx = num("focal_x") * size, fy = num("focal_y") * size;
    const double cx = half_w + opt("c_x") * size, cy = half_h + opt("c_y") * size;
    const double k3 = opt("k3");
    camera.params = {fx, fy, cx, cy, opt("k1"), opt("k2"), opt("p1"), opt("p2")};
    if (k3 == 0) {
      camera.model = "OPENCV";
    } else {
      camera.model = "FULL_OPENCV";
      camera.params.insert(camera.params.end(), {k3, 0, 0, 0});
    }
  } else if (type == "fisheye") {
    camera.model = "RADIAL_FISHEYE";
    camera.params = {num("focal") * size, half_w, half_h, opt("k1"), opt("k2")};
  } else if (type == "fisheye_opencv") {
    camera.model = "OPENCV_FISHEYE";
    camera.params = {num("focal_x") * size,
                     num("focal_y") * size,
                     half_w + opt("c_x") * size,
                     half_h + opt("c_y") * size,
                     opt("k1"),
                     opt("k2"),
                     opt("k3"),
                     opt("k4")};
  } else if (type == "radial" || type == "simple_radial") {
    camera.model = "OPENCV";
    camera.params = {num("focal_x") * size,
                     num("focal_y") * size,
                     half_w + opt("c_x") * size,
                     half_h + opt("c_y") * size,
                     opt("k1"),
                     type == "radial" ? opt("k2") : 0.0,
                     0,
                     0};
  } else if (type == "spherical" || type == "equirectangular") {
    camera.model = "SPHERICAL";
    warnings.push_back(
        fmt::format("{}: camera \"{}\" is {}: stored as model SPHERICAL without "
                    "parameters",
                    doc.file(), name, type));
  } else {
    doc.FailAt(where, fmt::format("camera \"{}\": unsupported projection_type \"{}\" (perspective, "
                                  "brown, fisheye, fisheye_opencv, radial, simple_radial, "
                                  "spherical and equirectangular are read)",
                                  name, type));
  }
  return camera;
}

}  // namespace

Reconstruction ReadOpenSfm(const fs::path& reconstruction_json) {
  const JsonDoc doc(reconstruction_json);
  Reconstruction out;
  out.format = "opensfm";
  out.source_files = {reconstruction_json};
  const Json& root = doc.root();
  if (!root.is_array()) {
    Fail("{}: not an OpenSfM reconstruction: expected a JSON array of reconstructions, got {}",
         doc.file(), root.type_name());
  }
  if (root.empty()) Fail("{}: holds no reconstruction (an empty array)", doc.file());
  if (root.size() > 1) {
    out.warnings.push_back(fmt::format("{}: holds {} reconstructions; only the first is read",
                                       doc.file(), root.size()));
  }
  const Json& rec = root[0];
  const std::string where = "[0]";

  const Json* reference = doc.OptionalMember(rec, "reference_lla");
  if (reference) {
    const std::string w = where + ".reference_lla";
    out.reference_lla =
        GeoReference{doc.Number(*reference, "latitude", w), doc.Number(*reference, "longitude", w),
                     doc.Number(*reference, "altitude", w)};
    CheckGeoReference(doc, *out.reference_lla, w);
  }

  // Cameras, ids 1..M by sorted name.
  const Json& cameras = doc.Member(rec, "cameras", where);
  if (!cameras.is_object()) doc.FailAt(where + ".cameras", "expected an object");
  std::vector<std::string> camera_names;
  for (const auto& [name, value] : cameras.items()) camera_names.push_back(name);
  std::sort(camera_names.begin(), camera_names.end());
  std::map<std::string, int64_t> camera_ids;
  for (size_t i = 0; i < camera_names.size(); ++i) {
    const std::string& name = camera_names[i];
    const int64_t id = static_cast<int64_t>(i) + 1;
    out.cameras.push_back(ConvertCamera(doc, cameras.at(name), name, id,
                                        fmt::format("{}.cameras[\"{}\"]", where, name),
                                        out.warnings));
    camera_ids[name] = id;
  }

  // Shots, ids 1..N by sorted name.
  const Json& shots = doc.Member(rec, "shots", where);
  if (!shots.is_object()) doc.FailAt(where + ".shots", "expected an object");
  std::vector<std::string> shot_names;
  for (const auto& [name, value] : shots.items()) shot_names.push_back(name);
  std::sort(shot_names.begin(), shot_names.end());
  bool warned_gps = false;
  for (size_t i = 0; i < shot_names.size(); ++i) {
    const std::string& name = shot_names[i];
    const Json& shot = shots.at(name);
    const std::string w = fmt::format("{}.shots[\"{}\"]", where, name);
    SfmImage image;
    image.image_id = static_cast<int64_t>(i) + 1;
    image.name = name;
    const std::string camera = doc.String(doc.Member(shot, "camera", w), w + ".camera");
    const auto it = camera_ids.find(camera);
    if (it == camera_ids.end()) {
      doc.FailAt(w, fmt::format("shot \"{}\" refers to camera \"{}\", which \"cameras\" does not "
                                "have",
                                name, camera));
    }
    image.camera_id = it->second;
    const std::vector<double> r = doc.Numbers(doc.Member(shot, "rotation", w), 3, w + ".rotation");
    const std::vector<double> t =
        doc.Numbers(doc.Member(shot, "translation", w), 3, w + ".translation");
    image.cam_from_world_rotation = QuaternionFromAxisAngle({r[0], r[1], r[2]});
    image.cam_from_world_translation = {t[0], t[1], t[2]};
    if (const Json* gps = doc.OptionalMember(shot, "gps_position")) {
      const std::vector<double> enu = doc.Numbers(*gps, 3, w + ".gps_position");
      if (out.reference_lla) {
        image.gps_lat_lon_alt = LlaFromTopocentric({enu[0], enu[1], enu[2]}, *out.reference_lla);
      } else if (!warned_gps) {
        out.warnings.push_back(
            fmt::format("{}: shots have gps_position but the reconstruction "
                        "has no reference_lla; the GPS positions are dropped",
                        doc.file()));
        warned_gps = true;
      }
    }
    out.images.push_back(std::move(image));
  }

  // Points, by id.
  std::vector<SfmPoint> points;
  if (const Json* pts = doc.OptionalMember(rec, "points")) {
    if (!pts->is_object()) doc.FailAt(where + ".points", "expected an object");
    points.reserve(pts->size());
    bool numeric_ids = true;
    for (const auto& [key, value] : pts->items()) {
      int64_t id = 0;
      numeric_ids = numeric_ids && ParseNumber(std::string_view(key), id) && id >= 0;
    }
    int64_t next_id = 0;
    for (const auto& [key, value] : pts->items()) {
      const std::string w = fmt::format("{}.points[\"{}\"]", where, key);
      SfmPoint point;
      if (numeric_ids) {
        ParseNumber(std::string_view(key), point.point_id);
      } else {
        point.point_id = next_id++;
      }
      const std::vector<double> xyz =
          doc.Numbers(doc.Member(value, "coordinates", w), 3, w + ".coordinates");
      point.xyz = {xyz[0], xyz[1], xyz[2]};
      if (const Json* color = doc.OptionalMember(value, "color")) {
        const std::vector<double> c = doc.Numbers(*color, 3, w + ".color");
        std::array<uint8_t, 3> rgb;
        for (int k = 0; k < 3; ++k) {
          const long v = std::lround(c[k]);
          if (v < 0 || v > 255) {
            doc.FailAt(w, fmt::format("colour component {} is outside 0-255", Num(c[k])));
          }
          rgb[k] = static_cast<uint8_t>(v);
        }
        point.rgb = rgb;
      }
      points.push_back(std::move(point));
    }
    if (!numeric_ids) {
      out.warnings.push_back(
          fmt::format("{}: point ids are not all integers; numbered 0..{} in "
                      "the file's key order",
                      doc.file(), points.size() - 1));
    }
    std::sort(points.begin(), points.end(),
              [](const SfmPoint& a, const SfmPoint& b) { return a.point_id < b.point_id; });
    for (size_t i = 1; i < points.size(); ++i) {
      if (points[i].point_id == points[i - 1].point_id) {
        doc.FailAt(where + ".points", fmt::format("duplicate point id {}", points[i].point_id));
      }
    }
  }
  out.points = std::make_unique<VectorPointSource>(std::move(points));
  return out;
}

}  // namespace geolift::ingest::sfm_internal
