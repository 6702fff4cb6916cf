#include "resect/photo.h"

#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/error.h"

namespace geolift::resect {
namespace {

namespace fs = std::filesystem;

class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "geolift-photo-XXXXXX").string();
    if (!::mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

// Random discs and boxes on noise: plenty of corners for SIFT.
cv::Mat Textured(int width, int height, uint32_t seed) {
  cv::Mat img(height, width, CV_8U);
  cv::RNG rng(seed);
  rng.fill(img, cv::RNG::UNIFORM, 90, 110);
  for (int i = 0; i < width * height / 800; ++i) {
    const cv::Point c(rng.uniform(0, width), rng.uniform(0, height));
    const int r = rng.uniform(3, 18);
    if (i % 2)
      cv::circle(img, c, r, cv::Scalar(rng.uniform(0, 255)), cv::FILLED);
    else
      cv::rectangle(img, c, c + cv::Point(r, r / 2 + 2), cv::Scalar(rng.uniform(0, 255)),
                    cv::FILLED);
  }
  return img;
}

// A JPEG with EXIF tags, written by GDAL's JPEG driver (which writes EXIF_* metadata).
void WriteJpegWithExif(const fs::path& path, const cv::Mat& grey,
                       const std::vector<std::pair<std::string, std::string>>& exif) {
  GDALAllRegister();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* jpeg = GetGDALDriverManager()->GetDriverByName("JPEG");
  GDALDataset* ds = mem->Create("", grey.cols, grey.rows, 1, GDT_Byte, nullptr);
  ASSERT_EQ(ds->GetRasterBand(1)->RasterIO(GF_Write, 0, 0, grey.cols, grey.rows,
                                           const_cast<uint8_t*>(grey.ptr<uint8_t>()), grey.cols,
                                           grey.rows, GDT_Byte, 0, 0, nullptr),
            CE_None);
  for (const auto& [k, v] : exif) ds->SetMetadataItem(k.c_str(), v.c_str());
  GDALDataset* out = jpeg->CreateCopy(path.c_str(), ds, FALSE, nullptr, nullptr, nullptr);
  ASSERT_NE(out, nullptr);
  GDALClose(out);
  GDALClose(ds);
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Photo, ExifGivesTheIntrinsicsAndTheGpsPosition) {
  TempDir dir;
  WriteJpegWithExif(dir / "a.jpg", Textured(640, 480, 1),
                    {{"EXIF_FocalLengthIn35mmFilm", "28"},
                     {"EXIF_FocalLength", "(4.5)"},
                     {"EXIF_GPSLatitude", "(52) (0) (30.6)"},
                     {"EXIF_GPSLatitudeRef", "N"},
                     {"EXIF_GPSLongitude", "(4) (22) (12)"},
                     {"EXIF_GPSLongitudeRef", "W"}});
  const PhotoInfo info = ReadPhotoInfo(dir / "a.jpg");
  EXPECT_EQ(info.width, 640);
  EXPECT_EQ(info.height, 480);
  ASSERT_TRUE(info.focal_35mm.has_value());
  EXPECT_DOUBLE_EQ(*info.focal_35mm, 28);
  EXPECT_NEAR(*info.gps_lat_deg, 52 + 30.6 / 3600, 1e-9);
  EXPECT_NEAR(*info.gps_lon_deg, -(4 + 22.0 / 60 + 12.0 / 3600), 1e-9);
  const auto camera = CameraFromExif(info);
  ASSERT_TRUE(camera.has_value());
  EXPECT_NEAR(camera->params[0], 28.0 / 36 * 640, 1e-9);
  EXPECT_DOUBLE_EQ(camera->params[1], 320);

  cv::imwrite((dir / "plain.png").string(), Textured(64, 48, 2));
  EXPECT_FALSE(CameraFromExif(ReadPhotoInfo(dir / "plain.png")).has_value()) << "no EXIF";
}

TEST(Photo, SiftKeypointsAreInColmapsPixelConventionAtFullSize) {
  TempDir dir;
  const cv::Mat img = Textured(800, 600, 3);
  cv::imwrite((dir / "p.png").string(), img);
  FeatureOptions o;
  o.max_features = 500;
  const PhotoFeatures f = ExtractPhotoFeatures(ReadPhotoInfo(dir / "p.png"), o);
  ASSERT_GT(f.keypoints_px.size(), 100u);
  ASSERT_LE(f.keypoints_px.size(), 520u);  // ties at the cut may keep a few more
  EXPECT_EQ(f.descriptors.size(), f.keypoints_px.size() * kSiftDims);
  std::vector<cv::KeyPoint> direct;
  cv::SIFT::create(500)->detect(img, direct);
  ASSERT_FALSE(direct.empty());
  const Eigen::Vector2d first(direct[0].pt.x + 0.5, direct[0].pt.y + 0.5);
  double nearest = 1e9;
  for (const auto& k : f.keypoints_px) nearest = std::min(nearest, (k - first).norm());
  EXPECT_LT(nearest, 1e-4);

  // A large photo is detected downscaled, its keypoints given at full size.
  cv::Mat big;
  cv::resize(img, big, cv::Size(3200, 2400), 0, 0, cv::INTER_CUBIC);
  cv::imwrite((dir / "big.png").string(), big);
  const PhotoFeatures fb = ExtractPhotoFeatures(ReadPhotoInfo(dir / "big.png"), o);
  double max_x = 0;
  for (const auto& k : fb.keypoints_px) max_x = std::max(max_x, k.x());
  EXPECT_GT(max_x, 2000);
  EXPECT_LT(max_x, 3200);
}

TEST(Photo, BadPhotosAreRefusedNamingTheFile) {
  TempDir dir;
  std::ofstream(dir / "notes.jpg") << "not a picture at all";
  EXPECT_NE(ErrorOf([&] { ReadPhotoInfo(dir / "notes.jpg"); }).find("notes.jpg: not an image"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ReadPhotoInfo(dir / "missing.jpg"); }).find("no such photo"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ReadPhotoInfo(dir / ""); }).find("not a regular file"),
            std::string::npos);
  // A JPEG cut in half still has its header: it opens, and is refused when decoded.
  WriteJpegWithExif(dir / "whole.jpg", Textured(640, 480, 4), {});
  std::ifstream in(dir / "whole.jpg", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream(dir / "cut.jpg", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  const PhotoInfo cut = ReadPhotoInfo(dir / "cut.jpg");
  EXPECT_NE(ErrorOf([&] { ExtractPhotoFeatures(cut); }).find("cut.jpg: the JPEG is cut short"),
            std::string::npos);
  EXPECT_NO_THROW(ExtractPhotoFeatures(ReadPhotoInfo(dir / "whole.jpg")));
  FeatureOptions tiny;
  tiny.max_megapixels = 0.1;
  EXPECT_NE(ErrorOf([&] {
              ExtractPhotoFeatures(ReadPhotoInfo(dir / "whole.jpg"), tiny);
            }).find("megapixels"),
            std::string::npos);
}

}  // namespace
}  // namespace geolift::resect
