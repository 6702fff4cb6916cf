// DETS.json, its CSV form and TRUTH.json: what is read, and the errors that name the record.
#include "detect/detections.h"

#include <gtest/gtest.h>

#include <fstream>

#include "core/error.h"

namespace geolift::detect {
namespace {

std::string ErrorOfJson(const std::string& text) {
  try {
    ParseDetectionsJson(nlohmann::json::parse(text), "D.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Detections, JsonIsReadInFileOrderWithTheDefaultComponent) {
  const DetectionSet s = ParseDetectionsJson(nlohmann::json::parse(R"({"images": [
    {"image": "a.jpg", "detections": [{"box": [1, 2, 3, 4], "score": 0.5, "component": 2},
                                      {"box": [0, 0, 10, 20], "score": -1}]},
    {"image": "b.jpg", "detections": []}]})"),
                                             "D.json");
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_EQ(s.Count(), 2u);
  EXPECT_EQ(s.images[0].detections[0].component, 2);
  EXPECT_EQ(s.images[0].detections[1].component, 0);
  EXPECT_DOUBLE_EQ(s.images[0].detections[1].box.y1, 20);
  EXPECT_EQ(s.Scores(), (std::vector<double>{0.5, -1}));
  // Written and read back, the same.
  const DetectionSet again = ParseDetectionsJson(DetectionsToJson(s), "again");
  EXPECT_EQ(DetectionsToJson(again), DetectionsToJson(s));
}

TEST(Detections, BadRecordsAreNamed) {
  EXPECT_NE(
      ErrorOfJson(R"({"images": [{"image": "a.jpg", "detections": [{"box": [3, 0, 1, 4],
            "score": 1}]}]})")
          .find("D.json: image a.jpg, detection 0: the box [3, 0, 1, 4] is empty or inverted"),
      std::string::npos);
  EXPECT_NE(
      ErrorOfJson(R"({"images": [{"image": "a.jpg", "detections": [{"box": [0, 0, 1, 1]}]}]})")
          .find("detection 0: no \"score\""),
      std::string::npos);
  EXPECT_NE(ErrorOfJson(R"({"images": [{"image": "a.jpg", "detections": [{"box": [0, 0, 1],
            "score": 1}]}]})")
                .find("a box is [x0, y0, x1, y1]"),
            std::string::npos);
  EXPECT_NE(ErrorOfJson(R"({"images": [{"image": "a.jpg", "detections": [{"box": [0, 0, 1, 1],
            "score": 1, "component": 1.5}]}]})")
                .find("component must be a whole number"),
            std::string::npos);
  EXPECT_NE(ErrorOfJson(R"({"images": [{"image": "a.jpg", "detections": []},
            {"image": "a.jpg", "detections": []}]})")
                .find("image a.jpg appears twice"),
            std::string::npos);
  EXPECT_NE(ErrorOfJson(R"({"pictures": []})").find("an \"images\" array"), std::string::npos);
  try {
    CheckBoxInImage({0, 0, 641, 10}, 640, 480, "D.json", "a.jpg", 3);
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "D.json: image a.jpg, detection 3: the box [0, 0, 641, 10] is outside the 640 x "
                 "480 image");
  }
  EXPECT_NO_THROW(CheckBoxInImage({0, 0, 640, 480}, 640, 480, "D.json", "a.jpg", 0));
}

TEST(Detections, CsvGroupsByImageAndNamesTheLine) {
  const DetectionSet s = ParseDetectionsCsv(
      "image,x0,y0,x1,y1,score,component\na.jpg,1,2,3,4,0.5,1\nb.jpg,0,0,5,5,0.25,0\n"
      "a.jpg,0,0,2,2,0.75,0\n",
      "D.csv");
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_EQ(s.images[0].image, "a.jpg");
  ASSERT_EQ(s.images[0].detections.size(), 2u);
  EXPECT_EQ(s.images[0].detections[0].component, 1);
  EXPECT_DOUBLE_EQ(s.images[0].detections[1].score, 0.75);
  auto error_of = [](const std::string& text) {
    try {
      ParseDetectionsCsv(text, "D.csv");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(error_of("image,x0,y0,x1,y1,score\na.jpg,1,2,3,nan,1\n"),
            "D.csv: line 2: y1 is not finite");
  EXPECT_EQ(error_of("image,x0,y0,x1,y1,score\na.jpg,1,2,3,x,1\n"),
            "D.csv: line 2: y1 is not a number: 'x'");
  EXPECT_EQ(error_of("image,x0,y0,x1,y1,score\na.jpg,1,2,3\n"),
            "D.csv: line 2: 4 fields where the header has 6");
  EXPECT_NE(error_of("img,x0\n").find("line 1: the header must be"), std::string::npos);
}

TEST(Detections, ReadDetectionsTellsJsonFromCsvAndNamesBadJson) {
  const auto dir = std::filesystem::temp_directory_path();
  const auto json = dir / "geolift_detections_test.json";
  const auto csv = dir / "geolift_detections_test.txt";
  std::ofstream(json) << R"( {"images": [{"image": "a.jpg", "detections": [)";
  std::ofstream(csv) << "image,x0,y0,x1,y1,score\na.jpg,1,2,3,4,0.5\n";
  EXPECT_EQ(ReadDetections(csv).Count(), 1u);
  try {
    ReadDetections(json);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(json.string() + ": not valid JSON"), std::string::npos);
  }
  std::filesystem::remove(json);
  std::filesystem::remove(csv);
}

TEST(Truth, BoxesPerImage) {
  const TruthSet t = ParseTruthJson(
      nlohmann::json::parse(R"({"images": [{"image": "a.jpg", "boxes": [[0, 0, 1, 2]]}]})"), "T");
  ASSERT_EQ(t.images.size(), 1u);
  EXPECT_DOUBLE_EQ(t.images[0].boxes[0].y1, 2);
  EXPECT_THROW(ParseTruthJson(nlohmann::json::parse(R"({"images": [{"image": "a.jpg"}]})"), "T"),
               Error);
}

}  // namespace
}  // namespace geolift::detect
