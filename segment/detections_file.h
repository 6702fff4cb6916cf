// DETS.json: a detector's boxes per image, the input of seg-context's detection channel.
//   {"images": [{"image": "test_0001.jpg",
//                "detections": [{"box": [x0, y0, x1, y1], "score": 0.83, "component": 0}, ...]},
//               ...]}
// Boxes in pixels (x right, y down, x0 < x1, y0 < y1); "component" (the detector's mixture or
// aspect component) is optional; the CSV form (image,x0,y0,x1,y1,score[,component]) too. Read by
// the detect library's parser (detect/detections.h), which checks every field; this is its view by
// image.
#pragma once

#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace geolift::segment {

struct Detection {
  std::array<double, 4> box{};  // x0, y0, x1, y1 in pixels
  double score = 0;
  int component = 0;  // 0 when the file gives none
};

// Image name -> its detections, in file order.
using DetectionsByImage = std::map<std::string, std::vector<Detection>>;

// Errors name `where`, the image and the detection index, and what is wrong (missing or non-numeric
// fields, a box that is not 4 finite numbers with x0 < x1 and y0 < y1, an image listed twice).
DetectionsByImage ParseDetections(std::string_view json_text, const std::string& where);
DetectionsByImage ReadDetectionsFile(const std::filesystem::path& path);

}  // namespace geolift::segment
