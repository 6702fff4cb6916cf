// The baseline HOG people detector: nothing on a flat image (no gradient, no person), boxes inside
// the image, and unreadable files named.
#include "detect/hog_detector.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "detect/test_figures.h"

namespace geolift::detect {
namespace {

TEST(HogDetector, FindsNobodyOnAFlatImage) {
  const cv::Mat grey(240, 320, CV_8UC1, cv::Scalar(128));
  EXPECT_TRUE(DetectPeople({grey.cols, grey.rows, 1, grey.data}, {}).empty());
}

TEST(HogDetector, FindsTheTwoDrawnPedestriansEachWithinIouHalfOfItsExtent) {
  const auto figures = test_figures::TwoFigures();
  const test_figures::GreyImage g = test_figures::FiguresImage(figures);
  const std::vector<Detection> found = DetectPeople({g.width, g.height, 1, g.pixels.data()}, {});
  ASSERT_EQ(found.size(), 2u);
  // By decreasing score; each figure has one box overlapping it by IoU >= 0.5.
  EXPECT_GE(found[0].score, found[1].score);
  for (const auto& f : figures) {
    double best = 0;
    for (const auto& d : found)
      best = std::max(best, IntersectionOverUnion(d.box, test_figures::FigureBox(f)));
    EXPECT_GE(best, 0.5) << f.centre_x;
  }
}

TEST(HogDetector, BoxesLieInsideTheImageAndComeByDecreasingScore) {
  // A textured image with a dark upright figure: whatever the detector finds must be a valid
  // box within the image.
  cv::Mat img(256, 320, CV_8UC3);
  cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::ellipse(img, {160, 60}, {10, 12}, 0, 0, 360, cv::Scalar::all(20), cv::FILLED);
  cv::rectangle(img, {145, 72}, {175, 150}, cv::Scalar::all(20), cv::FILLED);
  cv::rectangle(img, {147, 150}, {158, 210}, cv::Scalar::all(20), cv::FILLED);
  cv::rectangle(img, {162, 150}, {173, 210}, cv::Scalar::all(20), cv::FILLED);
  HogOptions o;
  o.hit_threshold = -1;  // finds more
  o.group_threshold = 0;
  const std::vector<Detection> found = DetectPeople({img.cols, img.rows, 3, img.data}, o);
  for (size_t i = 0; i < found.size(); ++i) {
    const Box& b = found[i].box;
    EXPECT_GE(b.x0, 0);
    EXPECT_GE(b.y0, 0);
    EXPECT_LE(b.x1, img.cols);
    EXPECT_LE(b.y1, img.rows);
    EXPECT_GT(b.Width(), 0);
    if (i > 0) {
      EXPECT_GE(found[i - 1].score, found[i].score);
    }
  }
}

TEST(HogDetector, SmallImagesAndBadFiles) {
  const cv::Mat small(100, 50, CV_8UC1, cv::Scalar(0));
  EXPECT_TRUE(DetectPeople({small.cols, small.rows, 1, small.data}, {}).empty());
  const auto path = std::filesystem::temp_directory_path() / "geolift_hog_not_an_image.jpg";
  std::ofstream(path) << "not a picture";
  try {
    DetectPeopleInFile(path, {});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not an image OpenCV can read"), std::string::npos);
  }
  std::filesystem::remove(path);
  HogOptions bad;
  bad.scale = 1;
  EXPECT_THROW(bad.Check(), Error);
}

}  // namespace
}  // namespace geolift::detect
