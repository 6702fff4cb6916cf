// The baseline pedestrian detector: OpenCV's HOG people detector (Dalal and Triggs' linear SVM on
// 64 x 128 windows, cv::HOGDescriptor::getDefaultPeopleDetector) over an image pyramid, so that
// detect-context and rescore have detections to work on out of the box. Every box is component 0
// (full body); its score is the SVM's margin.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "detect/detections.h"

namespace geolift::detect {

struct HogOptions {
  double hit_threshold = 0;  // the SVM margin a window needs (lower finds more, and more junk)
  double scale = 1.05;       // pyramid step
  int win_stride_px = 8;
  int group_threshold = 2;  // windows merged into one box (cv::groupRectangles); 0 keeps them all
  // The detector's 64 x 128 window holds a person about 96 pixels tall with margins: boxes are
  // shrunk to that (an eighth of the window off each side) to frame the person, whose feet the
  // context's foot ray needs.
  bool tighten = true;
  double max_megapixels = 100;  // larger images are refused

  void Check() const;
};

// An 8-bit image in memory: grey (channels 1) or BGR (channels 3), row-major.
struct ImageView {
  int width = 0, height = 0, channels = 1;
  const uint8_t* pixels = nullptr;
};

// Boxes within the image, by decreasing score.
std::vector<Detection> DetectPeople(const ImageView& image, const HogOptions& options);
// Reads the image (any format OpenCV decodes); Error naming the file when it cannot.
std::vector<Detection> DetectPeopleInFile(const std::filesystem::path& path,
                                          const HogOptions& options);

}  // namespace geolift::detect
