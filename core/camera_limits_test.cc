// Absurd camera sizes and numbers are refused at the door with the reason (issue 13, items 6, 7).
#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

#include "core/camera_file.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

nlohmann::json Sized(int64_t width, int64_t height) {
  return {{"name", "big.jpg"},
          {"width", width},
          {"height", height},
          {"model", "PINHOLE"},
          {"params", {1000, 1000, 10, 10}},
          {"qvec", {1, 0, 0, 0}},
          {"tvec", {0, 0, 0}},
          {"crs", "EPSG:28992"}};
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(CameraLimits, SizesPastTheLimitsAreRefused) {
  EXPECT_NE(ErrorOf([] {
              ParseCameraJson(Sized(100000, 100000), "c.json");
            }).find("not a usable image size (1 to 65535 pixels)"),
            std::string::npos);
  // Each side fits, the product (4e8 pixels) does not.
  EXPECT_NE(ErrorOf([] {
              ParseCameraJson(Sized(20000, 20000), "c.json");
            }).find("past the limit of 268435456"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([] { ParseCameraJson(Sized(16384, 16384), "c.json"); }), "");
  EXPECT_NE(ErrorOf([] { ParseCameraJson(Sized(int64_t{1} << 40, 10), "c.json"); }).find("c.json"),
            std::string::npos);
  Camera c;
  c.params = {1000, 1000, 10, 10};
  c.width = 70000;
  c.height = 10;
  EXPECT_NE(ErrorOf([&] { c.Check(); }).find("65535 pixels a side"), std::string::npos);
}

class CameraFileOnDisk : public ::testing::Test {
 protected:
  fs::path path_ =
      fs::temp_directory_path() / ("geolift_camera_limits_" + std::to_string(getpid()) + ".json");
  void Write(const std::string& text) { std::ofstream(path_, std::ios::binary) << text; }
  void TearDown() override { fs::remove(path_); }
};

// nlohmann::json throws out_of_range (not parse_error) for 1e999: it used to escape as exit 3.
TEST_F(CameraFileOnDisk, AnOverflowingNumberIsAnErrorNamingTheFile) {
  std::string text = Sized(100, 100).dump();
  text.replace(text.find("[0,0,0]"), 7, "[0,1e999,0]");
  Write(text);
  const std::string why = ErrorOf([&] { ReadCameraFile(path_); });
  EXPECT_NE(why.find(path_.string()), std::string::npos) << why;
  EXPECT_NE(why.find("1e999"), std::string::npos) << why;
}

TEST_F(CameraFileOnDisk, AByteOrderMarkIsSkippedAndANulInTheNameRefused) {
  Write("\xEF\xBB\xBF" + Sized(100, 100).dump());
  EXPECT_EQ(ReadCameraFile(path_).name, "big.jpg");
  nlohmann::json j = Sized(100, 100);
  j["name"] = std::string("a\0b.jpg", 7);
  Write(j.dump());
  EXPECT_NE(ErrorOf([&] { ReadCameraFile(path_); }).find("NUL"), std::string::npos);
}

}  // namespace
}  // namespace geolift
