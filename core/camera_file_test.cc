#include "core/camera_file.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace geolift {
namespace {

nlohmann::json Good() {
  return {{"name", "img_0001.jpg"},
          {"width", 1024},
          {"height", 768},
          {"model", "SIMPLE_RADIAL"},
          {"params", {880.0, 512.0, 384.0, 0.01}},
          {"qvec", {0.5, -0.5, 0.5, -0.5}},
          {"tvec", {-447000.5, 1.25, 90000.0}},
          {"crs", "EPSG:28992"}};
}

std::string ErrorOf(const nlohmann::json& doc) {
  try {
    ParseCameraJson(doc, "cam.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(CameraFile, RoundTripsExactly) {
  const PosedCamera c = ParseCameraJson(Good(), "cam.json");
  EXPECT_EQ(c.name, "img_0001.jpg");
  EXPECT_EQ(c.camera.model, CameraModel::kSimpleRadial);
  EXPECT_EQ(c.camera.width, 1024);
  EXPECT_DOUBLE_EQ(c.cam_from_map.translation.x(), -447000.5);
  EXPECT_EQ(CameraToJson(c), Good());
}

TEST(CameraFile, DegenerateCamerasAreRefusedWithTheReason) {
  auto with = [](const char* key, nlohmann::json value) {
    nlohmann::json j = Good();
    j[key] = std::move(value);
    return j;
  };
  nlohmann::json missing = Good();
  missing.erase("tvec");
  EXPECT_NE(ErrorOf(missing).find("no \"tvec\""), std::string::npos);
  EXPECT_NE(ErrorOf(with("width", 0)).find("not a usable image size"), std::string::npos);
  EXPECT_NE(ErrorOf(with("qvec", {1, 1, 0, 0})).find("not a unit quaternion"), std::string::npos);
  EXPECT_NE(ErrorOf(with("tvec", {0, nullptr, 0})).find("\"tvec\"[1] must be a number"),
            std::string::npos)
      << "JSON spells NaN as null";
  EXPECT_NE(ErrorOf(with("model", "FISHEYE")).find("not one of"), std::string::npos);
  EXPECT_NE(ErrorOf(with("params", {880, 512, 384})).find("takes 4 parameters"), std::string::npos);
  EXPECT_NE(ErrorOf(with("params", {-1, 512, 384, 0})).find("focal"), std::string::npos);
  EXPECT_NE(ErrorOf(nlohmann::json::array()).find("one JSON object"), std::string::npos);
  EXPECT_NE(ErrorOf(with("name", "")).find("non-empty"), std::string::npos);
  EXPECT_NE(ErrorOf(with("qvec", {1, 0, 0})).find("4 numbers"), std::string::npos);
}

}  // namespace
}  // namespace geolift
