#include "segment/detections_file.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/input_file.h"

namespace geolift::segment {
namespace {

double FiniteNumber(const nlohmann::json& j, const std::string& what) {
  if (!j.is_number()) Fail("{} is {}, not a number", what, j.dump());
  const double v = j.get<double>();
  if (!std::isfinite(v)) Fail("{} is not finite", what);
  return v;
}

Detection ParseDetection(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) Fail("{} is not an object", where);
  Detection d;
  const auto box = j.find("box");
  if (box == j.end() || !box->is_array() || box->size() != 4)
    Fail("{}: \"box\" must be [x0, y0, x1, y1]", where);
  for (size_t i = 0; i < 4; ++i)
    d.box[i] = FiniteNumber((*box)[i], fmt::format("{}: box[{}]", where, i));
  if (d.box[2] < d.box[0] || d.box[3] < d.box[1])
    Fail("{}: box [{}, {}, {}, {}] has x1 < x0 or y1 < y0", where, d.box[0], d.box[1], d.box[2],
         d.box[3]);
  const auto score = j.find("score");
  if (score == j.end()) Fail("{}: no \"score\"", where);
  d.score = FiniteNumber(*score, where + ": score");
  const auto component = j.find("component");
  if (component != j.end() && !component->is_null()) {
    if (!component->is_number_integer() || component->get<int64_t>() < 0 ||
        component->get<int64_t>() > 1000)
      Fail("{}: component must be a whole number in [0, 1000], not {}", where, component->dump());
    d.component = component->get<int>();
  }
  return d;
}

}  // namespace

DetectionsByImage ParseDetections(std::string_view json_text, const std::string& where) {
  const nlohmann::json root = nlohmann::json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) Fail("{}: not valid JSON", where);
  const auto images = root.is_object() ? root.find("images") : root.end();
  if (images == root.end() || !images->is_array())
    Fail("{}: expected {{\"images\": [{{\"image\": NAME, \"detections\": [...]}}, ...]}}", where);
  DetectionsByImage out;
  for (size_t i = 0; i < images->size(); ++i) {
    const nlohmann::json& entry = (*images)[i];
    const std::string at = fmt::format("{}: images[{}]", where, i);
    if (!entry.is_object()) Fail("{} is not an object", at);
    const auto name = entry.find("image");
    if (name == entry.end() || !name->is_string() || name->get<std::string>().empty())
      Fail("{}: \"image\" must be a non-empty name", at);
    const std::string image = name->get<std::string>();
    const auto dets = entry.find("detections");
    if (dets == entry.end() || !dets->is_array())
      Fail("{} ({}): \"detections\" must be an array", at, image);
    auto [slot, inserted] = out.try_emplace(image);
    if (!inserted) Fail("{}: image {} is listed twice", at, image);
    slot->second.reserve(dets->size());
    for (size_t k = 0; k < dets->size(); ++k)
      slot->second.push_back(
          ParseDetection((*dets)[k], fmt::format("{} ({}): detections[{}]", at, image, k)));
  }
  return out;
}

DetectionsByImage ReadDetectionsFile(const std::filesystem::path& path) {
  return ParseDetections(ReadTextFile(path), path.string());
}

}  // namespace geolift::segment
