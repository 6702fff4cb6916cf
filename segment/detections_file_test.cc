#include "segment/detections_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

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
  EXPECT_EQ(a[1].component, 0);  // none given
  EXPECT_EQ(a[1].score, -1.5);
  EXPECT_TRUE(d.at("test_0002.jpg").empty());
}

TEST(DetectionsFile, TheCsvFormReadsTheSame) {
  const std::string path = ::testing::TempDir() + "/geolift_segment_dets.csv";
  {
    std::ofstream out(path);
    out << "image,x0,y0,x1,y1,score,component\ntest_0001.jpg,10,20,30.5,80,0.83,2\n"
        << "test_0001.jpg,0,0,5,5,-1.5,0\n";
  }
  const DetectionsByImage d = ReadDetectionsFile(path);
  std::filesystem::remove(path);
  ASSERT_EQ(d.size(), 1u);
  const std::vector<Detection>& a = d.at("test_0001.jpg");
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[0].box, (std::array<double, 4>{10, 20, 30.5, 80}));
  EXPECT_EQ(a[0].component, 2);
  EXPECT_EQ(a[1].score, -1.5);
}

TEST(DetectionsFile, BadFilesAreNamedWithTheReason) {
  EXPECT_CONTAINS(ErrorOf("{"), "DETS.json: not valid JSON");
  EXPECT_CONTAINS(ErrorOf("[]"), "an object with an \"images\" array");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"detections": []}]})"),
                  "images[0] needs an \"image\" name");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg"}]})"),
                  "image a.jpg needs a \"detections\" array");
  EXPECT_CONTAINS(
      ErrorOf(
          R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3], "score": 1}]}]})"),
      "image a.jpg, detection 0: a box is [x0, y0, x1, y1]");
  EXPECT_CONTAINS(
      ErrorOf(
          R"({"images": [{"image": "a.jpg", "detections": [{"box": [5, 2, 3, 4], "score": 1}]}]})"),
      "is empty or inverted");
  EXPECT_CONTAINS(
      ErrorOf(R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3, 4]}]}]})"),
      "no \"score\"");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3, 4],
                  "score": "high"}]}]})"),
                  "score must be a number, not \"high\"");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg", "detections": [{"box": [1, 2, 3, 4],
                  "score": 1, "component": -3}]}]})"),
                  "component must be");
  EXPECT_CONTAINS(ErrorOf(R"({"images": [{"image": "a.jpg", "detections": []},
                                         {"image": "a.jpg", "detections": []}]})"),
                  "image a.jpg appears twice");
}

}  // namespace
}  // namespace geolift::segment
