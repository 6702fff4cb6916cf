#include "segment/detections_file.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace geolift::segment {
namespace {

std::string ErrorOf(const std::string& json) {
  try {
    ParseDetections(json, "DETS.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

#define EXPECT_CONTAINS(text, part) \
  EXPECT_NE(std::string(text).find(part), std::string::npos) << "'" << (text) << "'"

TEST(DetectionsFile, ReadsTheContract) {
  const DetectionsByImage d = ParseDetections(
      R"({"images": [{"image": "test_0001.jpg", "detections": [
           {"box": [10, 20, 30.5, 80], "score": 0.83, "component": 2},
           {"box": [0, 0, 5, 5], "score": -1.5}]},
         {"image": "test_0002.jpg", "detections": []}]})",
      "DETS.json");
  ASSERT_EQ(d.size(), 2u);
  const std::vector<Detection>& a = d.at("test_0001.jpg");
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[0].box, (std::array<double, 4>{10, 20, 30.5, 80}));
  EXPECT_EQ(a[0].score, 0.83);
  EXPECT_EQ(a[0].component, 2);
  EXPECT_EQ(a[1].component, -1);
  EXPECT_EQ(a[1].score, -1.5);
  EXPECT_TRUE(d.at("test_0002.jpg").empty());
}

TEST(DetectionsFile, BadFilesAreNamedWithTheReason) {
  EXPECT_CONTAINS(ErrorOf("{"), "DETS.json: not valid JSON");
  EXPECT_CONTAINS(ErrorOf("[]"), "expected {\"images\"");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"detections": []}]})"), "images[0]: \"image\"");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg"}]})"), "\"detections\" must be");
  EXPECT_CONTAINS(
      ErrorOf(
          R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3], "score": 1}]}]})"),
      "(a.jpg): detections[0]: \"box\" must be [x0, y0, x1, y1]");
  EXPECT_CONTAINS(
      ErrorOf(
          R"({"images": [{"image": "a.jpg", "detections": [{"box": [5, 2, 3, 4], "score": 1}]}]})"),
      "has x1 < x0");
  EXPECT_CONTAINS(
      ErrorOf(R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3, 4]}]}]})"),
      "no \"score\"");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3, 4],
                  "score": "high"}]}]})"),
                  "score is \"high\", not a number");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3, 4],
                  "score": 1, "component": -3}]}]})"),
                  "component must be");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg", "detections": []},
                                         {"image": "a.jpg", "detections": []}]})"),
                  "image a.jpg is listed twice");
}

}  // namespace
}  // namespace geolift::segment
