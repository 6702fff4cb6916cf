#include "segment/detections_file.h"

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "detect/detections.h"

namespace geolift::segment {
namespace {

// The detect library reads the file (JSON or CSV, every check); seg-context wants it by image.
DetectionsByImage ByImage(const detect::DetectionSet& set) {
  DetectionsByImage out;
  for (const detect::ImageDetections& image : set.images) {
    std::vector<Detection>& list = out[image.image];
    for (const detect::Detection& d : image.detections)
      list.push_back({{d.box.x0, d.box.y0, d.box.x1, d.box.y1}, d.score, d.component});
  }
  return out;
}

}  // namespace

DetectionsByImage ParseDetections(std::string_view json_text, const std::string& where) {
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(json_text);
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: not valid JSON: {}", where, e.what());
  }
  return ByImage(detect::ParseDetectionsJson(json, where));
}

DetectionsByImage ReadDetectionsFile(const std::filesystem::path& path) {
  return ByImage(detect::ReadDetections(path));
}

}  // namespace geolift::segment
