#include "segment/detections_file.h"

#include "core/json_file.h"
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
  return ByImage(detect::ParseDetectionsJson(ParseJsonText(json_text, where), where));
}

DetectionsByImage ReadDetectionsFile(const std::filesystem::path& path) {
  return ByImage(detect::ReadDetections(path));
}

}  // namespace geolift::segment
