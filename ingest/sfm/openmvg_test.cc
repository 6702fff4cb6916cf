// OpenMVG sfm_data.json fixtures with known poses, written by the test in cereal's layout.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <tuple>

#include "ingest/sfm/reconstruction.h"
#include "ingest/sfm/test_util.h"

namespace geolift::ingest {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using test::ErrorOf;
using test::ReadAllPoints;
using test::TempDir;
using test::WriteFile;

constexpr int64_t kNew = 0x80000000;
constexpr int64_t kUndefined = 4294967295;

struct GtIntrinsic {
  double fx, fy, cx, cy;
  double k1 = 0, k2 = 0, k3 = 0, p1 = 0, p2 = 0;
};

// The pixel of camera-frame point `xc` under an OpenCV-style model (the test's own formula).
Eigen::Vector2d ProjectOpenCv(const GtIntrinsic& k, const Eigen::Vector3d& xc) {
  const double x = xc.x() / xc.z(), y = xc.y() / xc.z();
  const double r2 = x * x + y * y;
  const double radial = 1 + k.k1 * r2 + k.k2 * r2 * r2 + k.k3 * r2 * r2 * r2;
  const double xd = x * radial + 2 * k.p1 * x * y + k.p2 * (r2 + 2 * x * x);
  const double yd = y * radial + k.p1 * (r2 + 2 * y * y) + 2 * k.p2 * x * y;
  return {k.fx * xd + k.cx, k.fy * yd + k.cy};
}

// Projects with a COLMAP camera as the reader returned it.
Eigen::Vector2d ProjectColmap(const SfmCamera& c, const SfmImage& image, const Eigen::Vector3d& x) {
  const Eigen::Vector3d xc = image.cam_from_world_rotation * x + image.cam_from_world_translation;
  const auto& p = c.params;
  GtIntrinsic k{};
  if (c.model == "PINHOLE") {
    k = {p[0], p[1], p[2], p[3]};
  } else if (c.model == "SIMPLE_RADIAL") {
    k = {p[0], p[0], p[1], p[2], p[3]};
  } else if (c.model == "RADIAL") {
    k = {p[0], p[0], p[1], p[2], p[3], p[4]};
  } else if (c.model == "OPENCV") {
    k = {p[0], p[1], p[2], p[3], p[4], p[5], 0, p[6], p[7]};
  } else if (c.model == "FULL_OPENCV") {
    EXPECT_EQ(p[9], 0);
    EXPECT_EQ(p[10], 0);
    EXPECT_EQ(p[11], 0);
    k = {p[0], p[1], p[2], p[3], p[4], p[5], p[8], p[6], p[7]};
  } else {
    ADD_FAILURE() << "no projection for " << c.model;
  }
  return ProjectOpenCv(k, xc);
}

Json Pointer(int64_t ptr_id, const Json& data, std::optional<int64_t> poly_id = std::nullopt,
             std::optional<std::string> poly_name = std::nullopt) {
  Json value;
  if (poly_id) value["polymorphic_id"] = *poly_id;
  if (poly_name) value["polymorphic_name"] = *poly_name;
  value["ptr_wrapper"] = {{"id", ptr_id}};
  if (!data.is_null()) value["ptr_wrapper"]["data"] = data;
  return value;
}

struct Fixture {
  Json doc;
  std::map<int64_t, Eigen::Matrix3d> rotation;  // pose id -> R (cam_from_world)
  std::map<int64_t, Eigen::Vector3d> center;
  std::map<int64_t, GtIntrinsic> intrinsic;  // intrinsic id -> K and distortion
  std::vector<Eigen::Vector3d> landmarks;
};

Fixture MakeFixture() {
  Fixture f;
  Json& d = f.doc;
  d["sfm_data_version"] = "0.3";
  d["root_path"] = "/data/images";
  // Views: 0 and 1 registered, 2 without a pose, 3 posed but without an intrinsic.
  struct View {
    int64_t id, intrinsic, pose;
    const char* file;
  };
  const View views[] = {{0, 0, 0, "img_0.jpg"},
                        {1, 2, 1, "img_1.jpg"},
                        {2, 0, kUndefined, "img_2.jpg"},
                        {3, kUndefined, 2, "img_3.jpg"}};
  d["views"] = Json::array();
  for (const View& v : views) {
    const Json data = {{"local_path", v.id == 1 ? "sub" : ""},
                       {"filename", v.file},
                       {"width", 1000},
                       {"height", 800},
                       {"id_view", v.id},
                       {"id_intrinsic", v.intrinsic},
                       {"id_pose", v.pose}};
    d["views"].push_back({{"key", v.id}, {"value", Pointer(kNew | (v.id + 1), data, 0x40000000)}});
  }
  // Intrinsics.
  f.intrinsic[0] = {900, 900, 500.5, 399.5};
  f.intrinsic[1] = {950, 950, 510, 390, 0.01, -0.002, 0.0005};
  f.intrinsic[2] = {1000, 1000, 480, 410, -0.03, 0.004, 0, 0.0007, -0.0003};
  d["intrinsics"] = Json::array();
  d["intrinsics"].push_back({{"key", 0},
                             {"value", Pointer(kNew | 10,
                                               {{"width", 1000},
                                                {"height", 800},
                                                {"focal_length", 900},
                                                {"principal_point", {500.5, 399.5}},
                                                {"disto_k3", {0.0, 0.0, 0.0}}},
                                               kNew | 1, "pinhole_radial_k3")}});
  // Same type again: only the numeric polymorphic id.
  d["intrinsics"].push_back({{"key", 1},
                             {"value", Pointer(kNew | 11,
                                               {{"width", 1000},
                                                {"height", 800},
                                                {"focal_length", 950},
                                                {"principal_point", {510, 390}},
                                                {"disto_k3", {0.01, -0.002, 0.0005}}},
                                               1)}});
  // Base-class fields nested in "value0", as cereal::base_class writes them.
  d["intrinsics"].push_back({{"key", 2},
                             {"value", Pointer(kNew | 12,
                                               {{"value0",
                                                 {{"value0", {{"width", 1000}, {"height", 800}}},
                                                  {"focal_length", 1000},
                                                  {"principal_point", {480, 410}}}},
                                                {"disto_t2", {-0.03, 0.004, 0.0, 0.0007, -0.0003}}},
                                               kNew | 2, "pinhole_brown_t2")}});
  d["intrinsics"].push_back({{"key", 3},
                             {"value", Pointer(kNew | 13,
                                               {{"width", 640},
                                                {"height", 480},
                                                {"focal_length", 300},
                                                {"principal_point", {320, 240}},
                                                {"fisheye", {0.1, 0.2, 0.3, 0.4}}},
                                               kNew | 3, "fisheye")}});
  d["intrinsics"].push_back({{"key", 4},
                             {"value", Pointer(kNew | 14,
                                               {{"width", 640},
                                                {"height", 480},
                                                {"focal_length", 310},
                                                {"principal_point", {321, 241}}},
                                               kNew | 4, "pinhole")}});
  d["intrinsics"].push_back({{"key", 5},
                             {"value", Pointer(kNew | 15,
                                               {{"width", 640},
                                                {"height", 480},
                                                {"focal_length", 320},
                                                {"principal_point", {322, 242}},
                                                {"disto_k1", {-0.25}}},
                                               kNew | 5, "pinhole_radial_k1")}});
  d["intrinsics"].push_back(
      {{"key", 6},
       {"value", Pointer(kNew | 16, {{"width", 4000}, {"height", 2000}}, kNew | 6, "spherical")}});
  // A second reference to intrinsic 0's object (cereal writes the id without data).
  d["intrinsics"].push_back({{"key", 7}, {"value", Pointer(10, nullptr, 1)}});

  // Extrinsics: R rows and the camera centre.
  const std::pair<Eigen::Vector3d, Eigen::Vector3d> poses[] = {
      {{0.1, -0.2, 0.3}, {1, 2, -5}}, {{-0.3, 0.25, 0.05}, {-1, 0.5, -6}}, {{0, 0, 1}, {0, 0, -9}}};
  d["extrinsics"] = Json::array();
  for (int p = 0; p < 3; ++p) {
    const Eigen::Vector3d& aa = poses[p].first;
    const Eigen::Matrix3d r = Eigen::AngleAxisd(aa.norm(), aa.normalized()).toRotationMatrix();
    f.rotation[p] = r;
    f.center[p] = poses[p].second;
    Json rows = Json::array();
    for (int i = 0; i < 3; ++i) rows.push_back({r(i, 0), r(i, 1), r(i, 2)});
    const Eigen::Vector3d& c = poses[p].second;
    d["extrinsics"].push_back(
        {{"key", p}, {"value", {{"rotation", rows}, {"center", {c.x(), c.y(), c.z()}}}}});
  }

  // Landmarks seen by views 0 (intrinsic 0, pose 0) and 1 (intrinsic 2, pose 1).
  f.landmarks = {{0.5, 1.0, 3.0}, {-1.0, 2.5, 1.0}, {1.5, 1.5, 0.5}};
  d["structure"] = Json::array();
  for (size_t l = 0; l < f.landmarks.size(); ++l) {
    const Eigen::Vector3d& x = f.landmarks[l];
    Json observations = Json::array();
    for (const auto& [view, intr, pose] : {std::tuple{0, 0, 0}, std::tuple{1, 2, 1}}) {
      const Eigen::Vector3d xc = f.rotation[pose] * (x - f.center[pose]);
      const Eigen::Vector2d px = ProjectOpenCv(f.intrinsic[intr], xc);
      observations.push_back(
          {{"key", view}, {"value", {{"id_feat", 100 * l + view}, {"x", {px.x(), px.y()}}}}});
    }
    d["structure"].push_back(
        {{"key", 20 + l},
         {"value", {{"X", {x.x(), x.y(), x.z()}}, {"observations", observations}}}});
  }
  d["control_points"] = Json::array();
  return f;
}

TEST(OpenMvgReader, KnownPosesAndCameras) {
  TempDir dir;
  const Fixture f = MakeFixture();
  WriteFile(dir / "sfm_data.json", f.doc.dump(2));
  EXPECT_EQ(DetectSfmFormat(dir / "sfm_data.json"), SfmFormat::kOpenMvg);
  EXPECT_EQ(DetectSfmFormat(dir.path()), SfmFormat::kOpenMvg);
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kAuto);
  EXPECT_EQ(r.format, "openmvg");
  EXPECT_EQ(r.source_files, std::vector<fs::path>{dir / "sfm_data.json"});

  // Cameras: every intrinsic, mapped to its COLMAP model.
  ASSERT_EQ(r.cameras.size(), 8u);
  const std::vector<std::pair<std::string, std::vector<double>>> expected = {
      {"RADIAL", {900, 500.5, 399.5, 0, 0}},
      {"FULL_OPENCV", {950, 950, 510, 390, 0.01, -0.002, 0, 0, 0.0005, 0, 0, 0}},
      {"OPENCV", {1000, 1000, 480, 410, -0.03, 0.004, 0.0007, -0.0003}},
      {"OPENCV_FISHEYE", {300, 300, 320, 240, 0.1, 0.2, 0.3, 0.4}},
      {"PINHOLE", {310, 310, 321, 241}},
      {"SIMPLE_RADIAL", {320, 322, 242, -0.25}},
      {"SPHERICAL", {}},
      {"RADIAL", {900, 500.5, 399.5, 0, 0}},
  };
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(r.cameras[i].camera_id, static_cast<int64_t>(i));
    EXPECT_EQ(r.cameras[i].model, expected[i].first);
    EXPECT_EQ(r.cameras[i].params, expected[i].second) << r.cameras[i].model;
    if (r.cameras[i].model != "SPHERICAL") {
      EXPECT_EQ(r.cameras[i].params.size(), *ColmapModelParamCount(r.cameras[i].model));
    }
  }
  EXPECT_EQ(r.cameras[0].width, 1000);
  EXPECT_EQ(r.cameras[0].height, 800);
  EXPECT_EQ(r.cameras[2].width, 1000);  // from the nested value0
  EXPECT_EQ(r.cameras[6].width, 4000);

  // Images: the two registered views.
  ASSERT_EQ(r.images.size(), 2u);
  EXPECT_EQ(r.images[0].image_id, 0);
  EXPECT_EQ(r.images[0].name, "img_0.jpg");
  EXPECT_EQ(r.images[0].camera_id, 0);
  EXPECT_EQ(r.images[1].image_id, 1);
  EXPECT_EQ(r.images[1].name, "sub/img_1.jpg");
  EXPECT_EQ(r.images[1].camera_id, 2);
  for (int i = 0; i < 2; ++i) {
    const Eigen::Matrix3d& rot = f.rotation.at(i);
    EXPECT_TRUE(r.images[i].cam_from_world_rotation.toRotationMatrix().isApprox(rot, 1e-14));
    EXPECT_TRUE(r.images[i].cam_from_world_translation.isApprox(-rot * f.center.at(i), 1e-14));
    // The camera centre comes back.
    const Eigen::Vector3d center =
        -(r.images[i].cam_from_world_rotation.inverse() * r.images[i].cam_from_world_translation);
    EXPECT_LT((center - f.center.at(i)).norm(), 1e-12);
  }

  // Observations: each landmark projects, with the converted camera and pose, to its pixel.
  ASSERT_EQ(r.observations.size(), 6u);
  const std::vector<SfmPoint> points = ReadAllPoints(*r.points);
  ASSERT_EQ(points.size(), 3u);
  for (size_t l = 0; l < 3; ++l) {
    EXPECT_EQ(points[l].point_id, static_cast<int64_t>(20 + l));
    EXPECT_EQ(points[l].xyz, f.landmarks[l]);
    EXPECT_EQ(points[l].track_length, 2);
    EXPECT_FALSE(points[l].rgb.has_value());
  }
  for (const SfmObservation& obs : r.observations) {
    const SfmImage& image = r.images[obs.image_id];
    const SfmCamera& camera = r.cameras[image.camera_id];
    const Eigen::Vector3d& x = f.landmarks[obs.point_id - 20];
    const Eigen::Vector2d px = ProjectColmap(camera, image, x);
    EXPECT_NEAR(px.x(), obs.x_px, 1e-9);
    EXPECT_NEAR(px.y(), obs.y_px, 1e-9);
    EXPECT_EQ(obs.point2d_idx, 100 * (obs.point_id - 20) + obs.image_id);
  }
  // Warnings: the unposed view, the posed view without intrinsic, the spherical camera.
  ASSERT_EQ(r.warnings.size(), 3u);
  EXPECT_NE(r.warnings[0].find("intrinsic 6 is spherical"), std::string::npos);
  EXPECT_NE(r.warnings[1].find("1 of 4 views have no pose"), std::string::npos);
  EXPECT_NE(r.warnings[2].find("1 posed views have no intrinsic"), std::string::npos);
}

TEST(OpenMvgReader, DetectedByContentUnderAnyName) {
  TempDir dir;
  WriteFile(dir / "model.json", MakeFixture().doc.dump());
  EXPECT_EQ(DetectSfmFormat(dir / "model.json"), SfmFormat::kOpenMvg);
  EXPECT_EQ(ReadReconstruction(dir / "model.json", SfmFormat::kAuto).images.size(), 2u);
}

TEST(OpenMvgErrors, RandomStructureChangesNeverCrash) {
  TempDir dir;
  EXPECT_GT(test::FuzzJson(MakeFixture().doc, dir / "sfm_data.json", 600, SfmFormat::kOpenMvg),
            300);
}

TEST(OpenMvgErrors, MissingKeysAndBadValues) {
  TempDir dir;
  const fs::path path = dir / "sfm_data.json";
  const std::string p = path.string();
  auto error_for = [&](const Json& doc) {
    WriteFile(path, doc.dump());
    return ErrorOf([&] { ReadReconstruction(path, SfmFormat::kOpenMvg); });
  };
  Json d = MakeFixture().doc;
  d.erase("views");
  EXPECT_EQ(error_for(d), p + ": (root): missing key \"views\"");
  d = MakeFixture().doc;
  d.erase("extrinsics");
  EXPECT_EQ(error_for(d), p + ": (root): missing key \"extrinsics\"");
  d = MakeFixture().doc;
  d["views"][1]["value"]["ptr_wrapper"]["data"].erase("filename");
  EXPECT_EQ(error_for(d), p + ": views[1].value.ptr_wrapper.data: missing key \"filename\"");
  d = MakeFixture().doc;
  d["intrinsics"][0]["value"]["ptr_wrapper"]["data"]["focal_length"] = "long";
  EXPECT_EQ(error_for(d), p + ": intrinsics[0].value.ptr_wrapper.data.focal_length: expected a "
                              "number, got string \"long\"");
  d = MakeFixture().doc;
  d["intrinsics"][1]["value"]["polymorphic_id"] = 7;
  EXPECT_EQ(error_for(d), p + ": intrinsics[1].value: polymorphic_id 7 refers to a type not "
                              "named before");
  d = MakeFixture().doc;
  d["intrinsics"][4]["value"]["polymorphic_name"] = "pinhole_fancy";
  EXPECT_NE(error_for(d).find("unsupported intrinsic type \"pinhole_fancy\""), std::string::npos);
  d = MakeFixture().doc;
  d["extrinsics"][1]["value"]["rotation"][0] = {2.0, 0.0, 0.0};
  EXPECT_EQ(error_for(d), p + ": extrinsics[1].value.rotation: not a rotation matrix "
                              "(orthonormal, determinant +1)");
  d = MakeFixture().doc;
  d["structure"][2]["value"]["observations"][0]["key"] = 2;  // view 2 has no pose
  EXPECT_EQ(error_for(d), p + ": structure[2] (landmark 22).observations[0]: observation refers "
                              "to view 2, which has no pose");
  d = MakeFixture().doc;
  d["structure"][0]["value"]["observations"][1]["key"] = 42;
  EXPECT_EQ(error_for(d), p + ": structure[0] (landmark 20).observations[1]: observation refers "
                              "to view 42, which \"views\" does not have");
  d = MakeFixture().doc;
  d["views"][0]["value"]["ptr_wrapper"]["data"]["id_intrinsic"] = 99;
  EXPECT_EQ(error_for(d),
            p + ": view 0 refers to intrinsic 99, which \"intrinsics\" does not have");
  d = MakeFixture().doc;
  d["structure"][1]["value"]["X"] = {1.0, 2.0};
  EXPECT_EQ(error_for(d), p + ": structure[1] (landmark 21).X: expected 3 numbers, got 2");
  d = MakeFixture().doc;
  d["structure"][1]["value"]["X"][1] = std::nan("");  // nlohmann writes NaN as null
  EXPECT_EQ(error_for(d),
            p + ": structure[1] (landmark 21).X[1]: expected a number, got null null");
  WriteFile(path, "{\"views\": [1, 2,");
  EXPECT_NE(
      ErrorOf([&] { ReadReconstruction(path, SfmFormat::kOpenMvg); }).find(p + ": not valid JSON"),
      std::string::npos);
}

}  // namespace
}  // namespace geolift::ingest
