// Detections and ground-truth boxes per image: the DETS.json and TRUTH.json files (and the CSV
// form of detections) that `geolift detect`, `detect-context`, `rescore` and `eval detections`
// read and write.
//
// DETS.json:  {"images": [{"image": "test_0001.jpg", "detections": [{"box": [x0, y0, x1, y1],
//              "score": 0.83, "component": 0}, ...]}, ...]}   ("component" optional, default 0)
// DETS.csv:   header `image,x0,y0,x1,y1,score[,component]`, one detection a line
// TRUTH.json: {"images": [{"image": "test_0001.jpg", "boxes": [[x0, y0, x1, y1], ...]}, ...]}
// Boxes are in pixel coordinates of the image (x right, y down, the top-left pixel's centre at
// (0.5, 0.5)), with x1 > x0 and y1 > y0.
#pragma once

#include <array>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace geolift::detect {

struct Box {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;

  double Width() const { return x1 - x0; }
  double Height() const { return y1 - y0; }
  double Area() const { return Width() * Height(); }
};

// Intersection over union of two boxes (0 when they do not overlap).
double IntersectionOverUnion(const Box& a, const Box& b);

struct Detection {
  Box box;
  double score = 0;
  int component = 0;  // the detector's mixture component (0: full body, 1: upper body, 2: head)
};

struct ImageDetections {
  std::string image;
  std::vector<Detection> detections;
};

// The detections of a set of images, in file order (images, then detections within each).
struct DetectionSet {
  std::vector<ImageDetections> images;

  size_t Count() const;
  // Every detection's score, in file order.
  std::vector<double> Scores() const;
};

struct ImageTruth {
  std::string image;
  std::vector<Box> boxes;
};

struct TruthSet {
  std::vector<ImageTruth> images;
};

// The most detections, truth boxes and images a file may hold: far beyond any real set, so that a
// broken or hostile file cannot make the reader allocate without bound.
inline constexpr size_t kMaxDetections = 10'000'000;

// Reads DETS.json or DETS.csv (by the content: a file whose first non-blank character is '{' is
// JSON). Errors name the file, the record (image and detection index, or CSV line) and the reason:
// malformed JSON, a missing or non-numeric field, a box with x1 <= x0 or y1 <= y0, non-finite
// values, a negative component. An image may appear only once.
DetectionSet ReadDetections(const std::filesystem::path& path);
DetectionSet ParseDetectionsJson(const nlohmann::json& json, const std::string& where);
DetectionSet ParseDetectionsCsv(const std::string& text, const std::string& where);

TruthSet ReadTruth(const std::filesystem::path& path);
TruthSet ParseTruthJson(const nlohmann::json& json, const std::string& where);

nlohmann::json DetectionsToJson(const DetectionSet& set);
// Writes DETS.json atomically (a temporary file renamed into place).
void WriteDetections(const std::filesystem::path& path, const DetectionSet& set);

// Fails (naming `where`, the image, the detection and the reason) unless the box lies inside a
// width x height image: 0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height.
void CheckBoxInImage(const Box& box, int width, int height, const std::string& where,
                     const std::string& image, size_t index);

}  // namespace geolift::detect
