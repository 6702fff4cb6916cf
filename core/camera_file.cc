#include "core/camera_file.h"

#include <cmath>

#include "core/error.h"
#include "core/input_file.h"

namespace geolift {
namespace {

const nlohmann::json& Member(const nlohmann::json& doc, const char* key, const std::string& where) {
  auto it = doc.find(key);
  if (it == doc.end()) Fail("{}: the camera has no \"{}\"", where, key);
  return *it;
}

double Number(const nlohmann::json& v, const std::string& what, const std::string& where) {
  if (!v.is_number()) Fail("{}: {} must be a number", where, what);
  const double d = v.get<double>();
  if (!std::isfinite(d)) Fail("{}: {} is not finite", where, what);
  return d;
}

std::vector<double> Numbers(const nlohmann::json& doc, const char* key, size_t count,
                            const std::string& where) {
  const nlohmann::json& v = Member(doc, key, where);
  if (!v.is_array()) Fail("{}: \"{}\" must be an array of numbers", where, key);
  if (count > 0 && v.size() != count)
    Fail("{}: \"{}\" must hold {} numbers, not {}", where, key, count, v.size());
  std::vector<double> out;
  for (size_t i = 0; i < v.size(); ++i) {
    // JSON has no NaN; a null or a string where a number belongs is the usual way it shows up.
    out.push_back(Number(v[i], fmt::format("\"{}\"[{}]", key, i), where));
  }
  return out;
}

int Size(const nlohmann::json& doc, const char* key, const std::string& where) {
  const nlohmann::json& v = Member(doc, key, where);
  if (!v.is_number_integer() && !v.is_number_unsigned())
    Fail("{}: \"{}\" must be a whole number of pixels", where, key);
  if (v.is_number_unsigned() && v.get<uint64_t>() > uint64_t{1} << 62)
    Fail("{}: \"{}\" is not a usable image size", where, key);
  const int64_t n = v.get<int64_t>();
  if (n <= 0 || n > kMaxImageSidePx) {
    Fail("{}: \"{}\" = {} is not a usable image size (1 to {} pixels)", where, key, n,
         kMaxImageSidePx);
  }
  return static_cast<int>(n);
}

}  // namespace

PosedCamera ParseCameraJson(const nlohmann::json& doc, const std::string& where) {
  if (!doc.is_object()) Fail("{}: a camera file holds one JSON object", where);
  PosedCamera out;
  const nlohmann::json& name = Member(doc, "name", where);
  if (!name.is_string() || name.get<std::string>().empty())
    Fail("{}: \"name\" must be a non-empty string", where);
  out.name = name.get<std::string>();
  CheckUtf8Text(out.name, "\"name\"", where);
  out.camera.width = Size(doc, "width", where);
  out.camera.height = Size(doc, "height", where);
  const nlohmann::json& model = Member(doc, "model", where);
  if (!model.is_string()) Fail("{}: \"model\" must be a string", where);
  const auto parsed = CameraModelFromName(model.get<std::string>());
  if (!parsed) {
    Fail(
        "{}: camera model \"{}\" is not one of PINHOLE, SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL, "
        "OPENCV",
        where, model.get<std::string>());
  }
  out.camera.model = *parsed;
  out.camera.params = Numbers(doc, "params", 0, where);
  try {
    out.camera.Check();
  } catch (const Error& e) {
    Fail("{}: {}", where, e.what());
  }
  const std::vector<double> q = Numbers(doc, "qvec", 4, where);
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (std::abs(norm - 1.0) > 1e-6) {
    Fail(
        "{}: \"qvec\" is not a unit quaternion (its norm is {}); write [qw, qx, qy, qz] with norm "
        "1",
        where, norm);
  }
  out.cam_from_map.rotation = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized();
  const std::vector<double> t = Numbers(doc, "tvec", 3, where);
  out.cam_from_map.translation = {t[0], t[1], t[2]};
  const nlohmann::json& crs = Member(doc, "crs", where);
  if (!crs.is_string()) Fail("{}: \"crs\" must be a string such as \"EPSG:28992\"", where);
  out.crs = crs.get<std::string>();
  return out;
}

PosedCamera ReadCameraFile(const std::filesystem::path& path) {
  const std::string text = ReadTextFile(path);
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    Fail("{}: not valid JSON (byte {}): {}", path.string(), e.byte, e.what());
  } catch (const nlohmann::json::exception& e) {
    // out_of_range.406: a number such as 1e999 that no double holds.
    Fail("{}: not usable JSON: {}", path.string(), e.what());
  }
  return ParseCameraJson(doc, path.string());
}

nlohmann::json CameraToJson(const PosedCamera& c) {
  const Eigen::Quaterniond& q = c.cam_from_map.rotation;
  const Eigen::Vector3d& t = c.cam_from_map.translation;
  return {{"name", c.name},
          {"width", c.camera.width},
          {"height", c.camera.height},
          {"model", CameraModelName(c.camera.model)},
          {"params", c.camera.params},
          {"qvec", {q.w(), q.x(), q.y(), q.z()}},
          {"tvec", {t.x(), t.y(), t.z()}},
          {"crs", c.crs}};
}

}  // namespace geolift
