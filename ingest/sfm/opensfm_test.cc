// OpenSfM: the real Berlin reconstruction, and synthetic files for every camera model.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "ingest/sfm/reconstruction.h"
#include "ingest/sfm/test_util.h"
#include "tests/support/shared_data.h"

namespace geolift::ingest {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using test::ErrorOf;
using test::ReadAllPoints;
using test::TempDir;
using test::WriteFile;

const fs::path kBerlin =
    geolift::testing::SharedDataDir() / "berlin_opensfm/reconstruction_example.json";

Eigen::Matrix3d FromAxisAngle(const Json& v) {
  const Eigen::Vector3d aa(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
  return Eigen::AngleAxisd(aa.norm(), aa.normalized()).toRotationMatrix();
}

TEST(OpenSfmReader, BerlinReconstruction) {
  const Json truth = Json::parse(test::ReadFile(kBerlin))[0];
  EXPECT_EQ(DetectSfmFormat(kBerlin), SfmFormat::kOpenSfm);
  Reconstruction r = ReadReconstruction(kBerlin, SfmFormat::kAuto);
  EXPECT_EQ(r.format, "opensfm");
  EXPECT_EQ(r.source_files, std::vector<fs::path>{kBerlin});
  EXPECT_TRUE(r.warnings.empty());

  ASSERT_TRUE(r.reference_lla.has_value());
  EXPECT_EQ(r.reference_lla->latitude_deg, 52.51896296296295);
  EXPECT_EQ(r.reference_lla->longitude_deg, 13.400376851851851);
  EXPECT_EQ(r.reference_lla->altitude_m, 0.0);

  ASSERT_EQ(r.cameras.size(), 1u);
  const SfmCamera& camera = r.cameras[0];
  EXPECT_EQ(camera.camera_id, 1);
  EXPECT_EQ(camera.model, "RADIAL");
  EXPECT_EQ(camera.width, 3264);
  EXPECT_EQ(camera.height, 2448);
  EXPECT_EQ(camera.params, (std::vector<double>{0.8696658484855359 * 3264, 1632, 1224,
                                                0.08851464962037196, -0.2324428377906099}));

  ASSERT_EQ(r.images.size(), 3u);
  std::vector<Eigen::Vector3d> centers;
  const char* names[] = {"01.jpg", "02.jpg", "03.jpg"};
  for (int i = 0; i < 3; ++i) {
    const SfmImage& image = r.images[i];
    const Json& shot = truth["shots"][names[i]];
    EXPECT_EQ(image.image_id, i + 1);
    EXPECT_EQ(image.name, names[i]);
    EXPECT_EQ(image.camera_id, 1);
    const Eigen::Matrix3d rot = FromAxisAngle(shot["rotation"]);
    EXPECT_TRUE(image.cam_from_world_rotation.toRotationMatrix().isApprox(rot, 1e-14));
    const Eigen::Vector3d t(shot["translation"][0].get<double>(),
                            shot["translation"][1].get<double>(),
                            shot["translation"][2].get<double>());
    EXPECT_EQ(image.cam_from_world_translation, t);
    const Eigen::Vector3d center = -(rot.transpose() * t);
    EXPECT_TRUE(center.allFinite());
    centers.push_back(center);

    // GPS: the local ENU position as latitude/longitude/altitude, checked against the
    // ellipsoid's radii of curvature at the reference (exact to well below 1e-9 degrees here).
    ASSERT_TRUE(image.gps_lat_lon_alt.has_value());
    const double e = shot["gps_position"][0], n = shot["gps_position"][1],
                 u = shot["gps_position"][2];
    const double a = 6378137.0, f = 1 / 298.257223563, e2 = f * (2 - f);
    const double lat0 = 52.51896296296295 * M_PI / 180;
    const double w = std::sqrt(1 - e2 * std::sin(lat0) * std::sin(lat0));
    const double meridian = a * (1 - e2) / (w * w * w), normal = a / w;
    EXPECT_NEAR((*image.gps_lat_lon_alt)[0], 52.51896296296295 + n / meridian * 180 / M_PI, 1e-9);
    EXPECT_NEAR((*image.gps_lat_lon_alt)[1],
                13.400376851851851 + e / (normal * std::cos(lat0)) * 180 / M_PI, 1e-9);
    EXPECT_NEAR((*image.gps_lat_lon_alt)[2], u, 1e-4);
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = i + 1; j < 3; ++j) EXPECT_GT((centers[i] - centers[j]).norm(), 0.5);
  }
  EXPECT_TRUE(r.observations.empty());

  const std::vector<SfmPoint> points = ReadAllPoints(*r.points, 500);
  ASSERT_EQ(points.size(), 1430u);
  ASSERT_EQ(truth["points"].size(), 1430u);
  for (size_t i = 0; i < points.size(); ++i) {
    const SfmPoint& p = points[i];
    if (i > 0) {
      EXPECT_LT(points[i - 1].point_id, p.point_id);
    }
    const Json& gt = truth["points"][std::to_string(p.point_id)];
    ASSERT_FALSE(gt.is_null()) << p.point_id;
    EXPECT_EQ(p.xyz, Eigen::Vector3d(gt["coordinates"][0].get<double>(),
                                     gt["coordinates"][1].get<double>(),
                                     gt["coordinates"][2].get<double>()));
    ASSERT_TRUE(p.rgb.has_value());
    for (int c = 0; c < 3; ++c) EXPECT_EQ((*p.rgb)[c], std::lround(gt["color"][c].get<double>()));
    EXPECT_EQ(p.track_length, 0);
  }
  EXPECT_EQ(points[0].point_id, 0);
}

Json Camera(const std::string& type, Json fields) {
  fields["projection_type"] = type;
  fields["width"] = 1200;
  fields["height"] = 800;
  return fields;
}

Json Recon(Json cameras, Json shots, Json points = Json::object()) {
  return {{"cameras", cameras}, {"shots", shots}, {"points", points}};
}

TEST(OpenSfmReader, PerspectiveProjectionMatchesOpenSfm) {
  TempDir dir;
  const double focal = 0.9, k1 = 0.05, k2 = -0.01;
  const Json cameras = {{"cam", Camera("perspective", {{"focal", focal}, {"k1", k1}, {"k2", k2}})}};
  const Json rotation = {0.2, -0.1, 0.05};
  const Json shots = {
      {"b.jpg", {{"camera", "cam"}, {"rotation", rotation}, {"translation", {0.5, -0.25, 4.0}}}},
      {"a.jpg", {{"camera", "cam"}, {"rotation", {0, 0, 0}}, {"translation", {0, 0, 0}}}}};
  WriteFile(dir / "reconstruction.json", Json::array({Recon(cameras, shots)}).dump());
  EXPECT_EQ(DetectSfmFormat(dir.path()), SfmFormat::kOpenSfm);
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kAuto);
  ASSERT_EQ(r.images.size(), 2u);
  EXPECT_EQ(r.images[0].name, "a.jpg");  // ids by sorted name
  EXPECT_EQ(r.images[1].name, "b.jpg");
  EXPECT_EQ(r.images[1].image_id, 2);
  EXPECT_FALSE(r.reference_lla.has_value());
  const SfmCamera& c = r.cameras[0];
  ASSERT_EQ(c.model, "RADIAL");
  // OpenSfM's projection of a world point, in its normalised coordinates, then to COLMAP pixels.
  const Eigen::Vector3d x(0.3, 0.7, 2.0);
  const Eigen::Vector3d xc = FromAxisAngle(rotation) * x + Eigen::Vector3d(0.5, -0.25, 4.0);
  const double xn = xc.x() / xc.z(), yn = xc.y() / xc.z(), r2 = xn * xn + yn * yn;
  const double d = 1 + k1 * r2 + k2 * r2 * r2;
  const Eigen::Vector2d expected(focal * d * xn * 1200 + 600, focal * d * yn * 1200 + 400);
  // COLMAP's RADIAL with the converted parameters and pose.
  const Eigen::Vector3d xc2 =
      r.images[1].cam_from_world_rotation * x + r.images[1].cam_from_world_translation;
  const double u = xc2.x() / xc2.z(), v = xc2.y() / xc2.z(), s2 = u * u + v * v;
  const double dd = 1 + c.params[3] * s2 + c.params[4] * s2 * s2;
  EXPECT_NEAR(c.params[0] * dd * u + c.params[1], expected.x(), 1e-9);
  EXPECT_NEAR(c.params[0] * dd * v + c.params[2], expected.y(), 1e-9);
}

TEST(OpenSfmReader, CameraModels) {
  TempDir dir;
  const Json cameras = {
      {"a_brown", Camera("brown", {{"focal_x", 0.8},
                                   {"focal_y", 0.81},
                                   {"c_x", 0.01},
                                   {"c_y", -0.02},
                                   {"k1", 0.1},
                                   {"k2", 0.2},
                                   {"p1", 0.003},
                                   {"p2", 0.004},
                                   {"k3", 0.0}})},
      {"b_brown_k3", Camera("brown", {{"focal_x", 0.8},
                                      {"focal_y", 0.8},
                                      {"c_x", 0},
                                      {"c_y", 0},
                                      {"k1", 0.1},
                                      {"k2", 0.2},
                                      {"p1", 0},
                                      {"p2", 0},
                                      {"k3", 0.05}})},
      {"c_fisheye", Camera("fisheye", {{"focal", 0.5}, {"k1", -0.1}, {"k2", 0.01}})},
      {"d_fisheye_opencv", Camera("fisheye_opencv", {{"focal_x", 0.5},
                                                     {"focal_y", 0.5},
                                                     {"c_x", 0},
                                                     {"c_y", 0},
                                                     {"k1", 1},
                                                     {"k2", 2},
                                                     {"k3", 3},
                                                     {"k4", 4}})},
      {"e_spherical", Camera("spherical", Json::object())},
      {"f_equirectangular", Camera("equirectangular", Json::object())},
      {"g_radial", Camera("radial", {{"focal_x", 0.7},
                                     {"focal_y", 0.75},
                                     {"c_x", 0},
                                     {"c_y", 0},
                                     {"k1", 0.1},
                                     {"k2", 0.2}})},
  };
  const Json shots = {{"s.jpg",
                       {{"camera", "a_brown"},
                        {"rotation", {0, 0, 0}},
                        {"translation", {0, 0, 0}},
                        {"gps_position", {1, 2, 3}}}}};
  const Json second = Recon(cameras, Json::object());
  WriteFile(dir / "r.json", Json::array({Recon(cameras, shots), second}).dump());
  Reconstruction r = ReadReconstruction(dir / "r.json", SfmFormat::kAuto);
  ASSERT_EQ(r.cameras.size(), 7u);
  const double s = 1200;
  EXPECT_EQ(r.cameras[0].model, "OPENCV");
  EXPECT_EQ(r.cameras[0].params, (std::vector<double>{0.8 * s, 0.81 * s, 600 + 0.01 * s,
                                                      400 - 0.02 * s, 0.1, 0.2, 0.003, 0.004}));
  EXPECT_EQ(r.cameras[1].model, "FULL_OPENCV");
  EXPECT_EQ(r.cameras[1].params,
            (std::vector<double>{0.8 * s, 0.8 * s, 600, 400, 0.1, 0.2, 0, 0, 0.05, 0, 0, 0}));
  EXPECT_EQ(r.cameras[2].model, "RADIAL_FISHEYE");
  EXPECT_EQ(r.cameras[2].params, (std::vector<double>{0.5 * s, 600, 400, -0.1, 0.01}));
  EXPECT_EQ(r.cameras[3].model, "OPENCV_FISHEYE");
  EXPECT_EQ(r.cameras[3].params, (std::vector<double>{0.5 * s, 0.5 * s, 600, 400, 1, 2, 3, 4}));
  EXPECT_EQ(r.cameras[4].model, "SPHERICAL");
  EXPECT_TRUE(r.cameras[4].params.empty());
  EXPECT_EQ(r.cameras[5].model, "SPHERICAL");
  EXPECT_EQ(r.cameras[6].model, "OPENCV");
  EXPECT_EQ(r.cameras[6].params,
            (std::vector<double>{0.7 * s, 0.75 * s, 600, 400, 0.1, 0.2, 0, 0}));
  for (const SfmCamera& c : r.cameras) {
    if (c.model != "SPHERICAL") {
      EXPECT_EQ(c.params.size(), *ColmapModelParamCount(c.model));
    }
  }
  // Warnings: two reconstructions, two spherical cameras, GPS without a reference.
  ASSERT_EQ(r.warnings.size(), 4u);
  EXPECT_NE(r.warnings[0].find("holds 2 reconstructions; only the first is read"),
            std::string::npos);
  EXPECT_NE(r.warnings[1].find("camera \"e_spherical\" is spherical"), std::string::npos);
  EXPECT_NE(r.warnings[2].find("camera \"f_equirectangular\" is equirectangular"),
            std::string::npos);
  EXPECT_NE(r.warnings[3].find("no reference_lla; the GPS positions are dropped"),
            std::string::npos);
  EXPECT_FALSE(r.images[0].gps_lat_lon_alt.has_value());
}

TEST(OpenSfmErrors, RandomStructureChangesNeverCrash) {
  TempDir dir;
  Json doc = Json::parse(test::ReadFile(kBerlin));
  doc[0]["points"] = Json::object({{"1", doc[0]["points"]["1"]}, {"2", doc[0]["points"]["2"]}});
  EXPECT_GT(test::FuzzJson(doc, dir / "reconstruction.json", 600, SfmFormat::kOpenSfm), 100);
}

TEST(OpenSfmErrors, BadFiles) {
  TempDir dir;
  const fs::path path = dir / "reconstruction.json";
  const std::string p = path.string();
  auto error_for = [&](const Json& doc) {
    WriteFile(path, doc.dump());
    return ErrorOf([&] { ReadReconstruction(path, SfmFormat::kOpenSfm); });
  };
  const Json cameras = {{"cam", Camera("perspective", {{"focal", 0.9}})}};
  const Json good_shot = {{"camera", "cam"}, {"rotation", {0, 0, 0}}, {"translation", {0, 0, 0}}};
  EXPECT_EQ(error_for(Json::array({Recon(
                cameras,
                {{"x.jpg",
                  {{"camera", "other"}, {"rotation", {0, 0, 0}}, {"translation", {0, 0, 0}}}}})})),
            p + ": [0].shots[\"x.jpg\"]: shot \"x.jpg\" refers to camera \"other\", which "
                "\"cameras\" does not have");
  EXPECT_EQ(error_for(Json::array({{{"cameras", cameras}}})), p + ": [0]: missing key \"shots\"");
  EXPECT_EQ(error_for(Json::array()), p + ": holds no reconstruction (an empty array)");
  EXPECT_EQ(error_for(Json::object()),
            p + ": not an OpenSfM reconstruction: expected a JSON array of reconstructions, got "
                "object");
  EXPECT_EQ(
      error_for(Json::array({Recon(
          cameras,
          {{"x.jpg", {{"camera", "cam"}, {"rotation", {0, 0}}, {"translation", {0, 0, 0}}}}})})),
      p + ": [0].shots[\"x.jpg\"].rotation: expected 3 numbers, got 2");
  EXPECT_EQ(error_for(Json::array(
                {Recon({{"cam", Camera("dual", {{"focal", 1}})}}, {{"x.jpg", good_shot}})})),
            p + ": [0].cameras[\"cam\"]: camera \"cam\": unsupported projection_type \"dual\" "
                "(perspective, brown, fisheye, fisheye_opencv, radial, simple_radial, spherical "
                "and equirectangular are read)");
  EXPECT_EQ(error_for(Json::array(
                {Recon({{"cam", Camera("perspective", Json::object())}}, {{"x.jpg", good_shot}})})),
            p + ": [0].cameras[\"cam\"]: missing key \"focal\"");
  EXPECT_EQ(error_for(Json::array({Recon(cameras, {{"x.jpg", good_shot}},
                                         {{"5", {{"coordinates", {1, std::nan(""), 3}}}}})})),
            p + ": [0].points[\"5\"].coordinates[1]: expected a number, got null null");
  EXPECT_EQ(error_for(Json::array(
                {Recon(cameras, {{"x.jpg", good_shot}},
                       {{"5", {{"coordinates", {1, 2, 3}}, {"color", {0, 300, 0}}}}})})),
            p + ": [0].points[\"5\"]: colour component 300 is outside 0-255");
}

}  // namespace
}  // namespace geolift::ingest
