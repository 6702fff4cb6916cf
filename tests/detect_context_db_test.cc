// geolift detect-context, eval detections and rescore end to end against PostGIS, on the query
// scene (tests/support/query_scene.h): buildings A (x 85000..85020, 10 m) and B (85040..85060,
// 20 m) whose south faces are at y = 447000, on a lawn L (y from 446980, z = 0), and the camera
// "north" 1.5 m up at (85030, 446950) looking north (f = 500 px, 640 x 480, centre (320, 240)).
// A map point at depth D (= y - 446950) and x offset X (= x - 85030) is at u = 320 + 500 X / D;
// height z at v = 240 + 500 (1.5 - z) / D. Every expected value below follows from that.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/npy.h"
#include "detect/test_figures.h"
#include "tests/support/pg_test.h"
#include "tests/support/query_scene.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

class DetectContextDb : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    db_ = new TestDatabase;
    for (const auto& command : testing::WriteQueryScene(dir_->path())) RunOk(*db_, command);
  }
  static void TearDownTestSuite() {
    delete db_;
    delete dir_;
  }
  static fs::path Write(const std::string& name, const std::string& text) {
    const fs::path p = *dir_ / name;
    std::ofstream(p) << text;
    return p;
  }
  static fs::path WriteJson(const std::string& name, const nlohmann::json& j) {
    return Write(name, j.dump());
  }
  static TempDir* dir_;
  static TestDatabase* db_;
};
TempDir* DetectContextDb::dir_ = nullptr;
TestDatabase* DetectContextDb::db_ = nullptr;

// A 1.7 m pedestrian on the lawn at depth D and offset X: its box, 0.5 m wide.
nlohmann::json Pedestrian(double depth_m, double x_m, double score, double height_m = 1.7) {
  const double u = 320 + 500 * x_m / depth_m, w = 500 * 0.25 / depth_m;
  return {{"box", {u - w, 240 + 500 * (1.5 - height_m) / depth_m, u + w, 240 + 750 / depth_m}},
          {"score", score}};
}

// The pedestrian at 40 m in front of the gap between the buildings, and a 30 px box whose foot
// (520, 230) is on B's face at depth 50, z = 1.5 + 50 * 0.02 = 2.5 m: it would be 3 m tall.
nlohmann::json TwoBoxes() {
  return {{"images",
           {{{"image", "north"},
             {"detections",
              {Pedestrian(40, 0, 0.4), {{"box", {510, 200, 530, 230}}, {"score", 0.9}}}}}}}};
}

TEST_F(DetectContextDb, JsonGivesTheFootDepthHeightLabelAndThePriorOfEachBox) {
  const fs::path dets = WriteJson("two_dets.json", TwoBoxes());
  const nlohmann::json j = Json(RunGeolift(
      *db_, {"detect-context", "--image", "north", "--detections", dets.string(), "--json"}));
  EXPECT_EQ(j["rows"], 2);
  EXPECT_EQ(j["dimensions"], 90);
  const nlohmann::json& boxes = j["images"][0]["detections"];
  ASSERT_EQ(boxes.size(), 2u);
  const nlohmann::json& walker = boxes[0];
  EXPECT_NEAR(walker["foot"]["contact"]["depth_m"].get<double>(), 40.0, 1e-3);
  EXPECT_NEAR(walker["foot"]["height_m"].get<double>(), 1.7, 1e-4);
  EXPECT_EQ(walker["foot"]["contact"]["label"], "plants");
  EXPECT_EQ(walker["foot"]["walkable"], true);
  EXPECT_NEAR(walker["foot"]["contact"]["point_map"][1].get<double>(), 446990, 1e-3);
  // z_o = 1.7 * 500 / 21.25 = 40: the head is 1.7 m over the lawn, 40 m ahead.
  EXPECT_NEAR(walker["prior"]["depth_m"].get<double>(), 40.0, 1e-9);
  EXPECT_NEAR(walker["prior"]["height_m"].get<double>(), 1.7, 1e-3);
  EXPECT_NEAR(walker["prior"]["head_map"][2].get<double>(), 1.7, 1e-9);
  EXPECT_EQ(walker["prior"]["behind_model"], false);
  EXPECT_EQ(walker["features"].size(), 90u);
  EXPECT_NEAR(walker["features"][1].get<double>(), 0.0, 1e-4);
  EXPECT_EQ(walker["features"][2], 1.0);
  EXPECT_EQ(walker["features"][3], 1.0);
  // Its bottom third is lawn seen from above.
  EXPECT_EQ(walker["regions"]["bottom"]["labels"]["plants"], 1.0);
  EXPECT_EQ(walker["regions"]["bottom"]["normals"]["up"], 1.0);

  const nlohmann::json& wall = boxes[1];
  EXPECT_NEAR(wall["foot"]["contact"]["depth_m"].get<double>(), 50.0, 1e-3);
  EXPECT_NEAR(wall["foot"]["contact"]["point_map"][2].get<double>(), 2.5, 1e-3);
  EXPECT_NEAR(wall["foot"]["height_m"].get<double>(), 3.0, 1e-4);
  EXPECT_EQ(wall["foot"]["contact"]["label"], "building");
  EXPECT_EQ(wall["foot"]["walkable"], false);
  EXPECT_NEAR(wall["features"][1].get<double>(), 1.3 * 1.3, 1e-3);
  EXPECT_EQ(wall["regions"]["centre"]["labels"]["building"], 1.0);
  EXPECT_EQ(wall["regions"]["centre"]["normals"]["wall_facing"], 1.0);
}

TEST_F(DetectContextDb, NpyAndLegendAgreeWithTheJsonAndTheCsvForm) {
  const fs::path dets = WriteJson("two_npy.json", TwoBoxes());
  const fs::path out = *dir_ / "two.npy";
  RunOk(*db_, {"detect-context", "--image", "north", "--detections", dets.string(), "--out",
               out.string()});
  const NpyArray a = ReadNpy(out);
  EXPECT_EQ(a.dtype, NpyDtype::kFloat32);
  ASSERT_EQ(a.shape, (std::vector<size_t>{2, 90}));
  const auto f = a.Values<float>();
  EXPECT_NEAR(f[1], 0.0, 1e-4);
  EXPECT_NEAR(f[90 + 1], 1.69, 1e-3);
  EXPECT_FLOAT_EQ(f[90], 0.9f);
  const nlohmann::json legend = nlohmann::json::parse(std::ifstream(*dir_ / "two.json"));
  // The legend may not replace the detections it describes.
  const CliResult clash =
      RunGeolift(*db_, {"detect-context", "--image", "north", "--detections", dets.string(),
                        "--out", (*dir_ / "two_npy.npy").string()});
  EXPECT_EQ(clash.exit_code, 2);
  EXPECT_NE(clash.err.find("over the detections file"), std::string::npos) << clash.err;
  EXPECT_EQ(legend["dimensions"], 90);
  EXPECT_EQ(legend["columns"].size(), 90u);
  EXPECT_EQ(legend["columns"][9]["name"], "c0.top.label.building");
  EXPECT_EQ(legend["images"][0]["image"], "north");
  EXPECT_EQ(legend["images"][0]["rows"], 2);
  EXPECT_EQ(legend["options"]["prior_height_m"], 1.7);

  // The CSV form of the same boxes gives the same features.
  const nlohmann::json two = TwoBoxes();
  const nlohmann::json& b0 = two["images"][0]["detections"][0]["box"];
  const fs::path csv =
      Write("two.csv", fmt::format("image,x0,y0,x1,y1,score\nnorth,{},{},{},{},0.4\n"
                                   "north,510,200,530,230,0.9\n",
                                   b0[0].get<double>(), b0[1].get<double>(), b0[2].get<double>(),
                                   b0[3].get<double>()));
  const fs::path out_csv = *dir_ / "two_csv.npy";
  RunOk(*db_, {"detect-context", "--image", "north", "--detections", csv.string(), "--out",
               out_csv.string()});
  const NpyArray c = ReadNpy(out_csv);
  EXPECT_EQ(std::vector<float>(c.Values<float>().begin(), c.Values<float>().end()),
            std::vector<float>(f.begin(), f.end()));
}

TEST_F(DetectContextDb, AllImagesSkipsImagesThatAreNotPosed) {
  nlohmann::json d = TwoBoxes();
  d["images"].push_back({{"image", "elsewhere.jpg"}, {"detections", {Pedestrian(40, 0, 1)}}});
  const fs::path dets = WriteJson("all.json", d);
  const fs::path out = *dir_ / "all_f.npy";
  const CliResult r = RunGeolift(*db_, {"detect-context", "--all-images", "--detections",
                                        dets.string(), "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("image elsewhere.jpg is not posed"), std::string::npos) << r.err;
  EXPECT_EQ(ReadNpy(out).shape, (std::vector<size_t>{2, 90}));
  const nlohmann::json legend = nlohmann::json::parse(std::ifstream(*dir_ / "all_f.json"));
  EXPECT_EQ(legend["skipped_images"], nlohmann::json({"elsewhere.jpg"}));
}

TEST_F(DetectContextDb, BadInputIsRefusedNamingTheFileTheRecordAndTheReason) {
  auto fails_with = [&](const std::vector<std::string>& args, const std::string& message) {
    const CliResult r = RunGeolift(*db_, args);
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
  };
  const fs::path two = WriteJson("two_bad.json", TwoBoxes());
  fails_with({"detect-context", "--image", "nobody.jpg", "--detections", two.string(), "--json"},
             "nobody.jpg");
  nlohmann::json outside = TwoBoxes();
  outside["images"][0]["detections"][1]["box"] = {600, 200, 660, 230};
  const fs::path out_of_bounds = WriteJson("outside.json", outside);
  fails_with(
      {"detect-context", "--image", "north", "--detections", out_of_bounds.string(), "--json"},
      out_of_bounds.string() +
          ": image north, detection 1: the box [600, 200, 660, 230] is outside the 640 x "
          "480 image");
  const fs::path nan = Write("nan.csv", "image,x0,y0,x1,y1,score\nnorth,1,2,nan,4,0.5\n");
  fails_with({"detect-context", "--image", "north", "--detections", nan.string(), "--json"},
             nan.string() + ": line 2: x1 is not finite");
  const fs::path broken = Write("broken.json", "{\"images\": [");
  fails_with({"detect-context", "--image", "north", "--detections", broken.string(), "--json"},
             broken.string() + ": not valid JSON");
  const fs::path other = WriteJson(
      "other.json", {{"images", {{{"image", "a.jpg"}, {"detections", nlohmann::json::array()}}}}});
  fails_with({"detect-context", "--image", "north", "--detections", other.string(), "--json"},
             other.string() + ": no entry for image north");
  nlohmann::json component = TwoBoxes();
  component["images"][0]["detections"][0]["component"] = 3;
  const fs::path comp = WriteJson("component.json", component);
  fails_with({"detect-context", "--image", "north", "--detections", comp.string(), "--json"},
             "image north, detection 0: component 3 but only 3 component height factors");
}

// Ten pedestrians on the lawn (true) and ten boxes the model rules out (false: on the walls, in
// the sky between the buildings, twice too tall), the false ones scored higher by the
// "detector": the raw AP is poor, the context lifts it to 1.
TEST_F(DetectContextDb, RescoringWithTheContextRaisesTheAveragePrecision) {
  nlohmann::json dets = nlohmann::json::array(), truth = nlohmann::json::array();
  for (int i = 0; i < 10; ++i) {
    const nlohmann::json p = Pedestrian(32 + 1.6 * i, -4 + 0.9 * i, 0.1 + 0.01 * i);
    dets.push_back(p);
    truth.push_back(p["box"]);
  }
  for (int j = 0; j < 4; ++j) {  // on A's and B's faces, 30 px tall: 3 m at depth 50
    const double u = j < 2 ? 60 + 60 * j : 460 + 60 * (j - 2);
    dets.push_back({{"box", {u - 8, 195 + 5 * j, u + 8, 225 + 5 * j}}, {"score", 0.6 + 0.01 * j}});
  }
  for (int j = 0; j < 3; ++j)  // in the sky between the buildings: the foot ray meets nothing
    dets.push_back({{"box", {270 + 30 * j, 150, 280 + 30 * j, 180}}, {"score", 0.7 + 0.01 * j}});
  for (int j = 0; j < 3; ++j)  // 3.4 m tall on the lawn
    dets.push_back(Pedestrian(34 + 4 * j, 2 - 2 * j, 0.8 + 0.01 * j, 3.4));
  const fs::path d =
      WriteJson("rescore.json", {{"images", {{{"image", "north"}, {"detections", dets}}}}});
  const fs::path t =
      WriteJson("truth.json", {{"images", {{{"image", "north"}, {"boxes", truth}}}}});
  const fs::path labels = *dir_ / "labels.npy", features = *dir_ / "rescore_f.npy";
  const nlohmann::json raw =
      Json(RunGeolift(*db_, {"eval", "detections", d.string(), "--truth", t.string(),
                             "--labels-out", labels.string(), "--json"}));
  EXPECT_EQ(raw["true_positives"], 10);
  EXPECT_EQ(raw["truth_boxes"], 10);
  // Ranked: 10 false, then 10 true. Precision after the k-th true one is k / (10 + k), which
  // grows with k: interpolated, every recall step gets the last one's, 10 / 20. AP = 0.5.
  const double expected_raw = 0.5;
  EXPECT_NEAR(raw["average_precision"].get<double>(), expected_raw, 1e-12);
  EXPECT_EQ(ReadNpy(labels).AsInt64(),
            (std::vector<int64_t>{1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}));

  RunOk(*db_, {"detect-context", "--image", "north", "--detections", d.string(), "--out",
               features.string()});
  const fs::path model = *dir_ / "model.json", cv_out = *dir_ / "cv.json",
                 rescored = *dir_ / "rescored.json";
  const nlohmann::json trained =
      Json(RunGeolift(*db_, {"rescore", "train", "--features", features.string(), "--labels",
                             labels.string(), "--out", model.string(), "--detections", d.string(),
                             "--cv-out", cv_out.string(), "--json"}));
  EXPECT_NEAR(trained["score_average_precision"].get<double>(), expected_raw, 1e-12);
  EXPECT_DOUBLE_EQ(trained["cv_average_precision"].get<double>(), 1.0);
  const nlohmann::json cv = Json(
      RunGeolift(*db_, {"eval", "detections", cv_out.string(), "--truth", t.string(), "--json"}));
  EXPECT_DOUBLE_EQ(cv["average_precision"].get<double>(), 1.0);
  RunOk(*db_, {"rescore", "apply", "--model", model.string(), "--features", features.string(),
               "--detections", d.string(), "--out", rescored.string()});
  const nlohmann::json applied = Json(
      RunGeolift(*db_, {"eval", "detections", rescored.string(), "--truth", t.string(), "--json"}));
  EXPECT_DOUBLE_EQ(applied["average_precision"].get<double>(), 1.0);
  // Without the foot, prior and box groups only the detector's score remains.
  const nlohmann::json ablated =
      Json(RunGeolift(*db_, {"rescore", "train", "--features", features.string(), "--labels",
                             labels.string(), "--out", (*dir_ / "ablated.json").string(),
                             "--without", "foot,prior,boxes", "--json"}));
  EXPECT_EQ(ablated["columns_used"], 1);
  const nlohmann::json ablated_model = nlohmann::json::parse(std::ifstream(*dir_ / "ablated.json"));
  EXPECT_EQ(ablated_model["columns"], nlohmann::json({0}));
  EXPECT_EQ(ablated_model["column_names"][0], "score");
  // A model applied to features of another width is refused.
  const CliResult wrong =
      RunGeolift(*db_, {"rescore", "apply", "--model", model.string(), "--features",
                        labels.string(), "--detections", d.string(), "--out", rescored.string()});
  EXPECT_EQ(wrong.exit_code, 1);
}

// The pipeline out of the box: geolift detect (HOG) on a photo of the posed image "north" with two
// drawn pedestrians writes a DETS.json that eval detections scores (AP 1: both found) and
// detect-context turns into features.
TEST_F(DetectContextDb, BaselineDetectorWritesDetectionsTheOtherCommandsRead) {
  namespace tf = detect::test_figures;
  const fs::path photos = *dir_ / "photos";
  fs::create_directories(photos);
  // Named as the posed image is; OpenCV reads a PGM whatever its name.
  Write("photos/north", tf::ToPgm(tf::FiguresImage(tf::TwoFigures())));
  Write("photos/empty.pgm", tf::ToPgm(tf::FiguresImage({})));
  const fs::path dets = *dir_ / "hog.json";
  const nlohmann::json summary =
      Json(RunGeolift(*db_, {"detect", "--images", (photos / "north").string(),
                             (photos / "empty.pgm").string(), "--out", dets.string(), "--json"}));
  EXPECT_EQ(summary["images"], 2);
  EXPECT_EQ(summary["detections"], 2);
  const nlohmann::json d = nlohmann::json::parse(std::ifstream(dets));
  ASSERT_EQ(d["images"].size(), 2u);
  EXPECT_EQ(d["images"][0]["image"], "north");
  EXPECT_EQ(d["images"][0]["detections"].size(), 2u);
  EXPECT_EQ(d["images"][1]["image"], "empty.pgm");
  EXPECT_TRUE(d["images"][1]["detections"].empty());
  for (const auto& box : d["images"][0]["detections"]) {
    EXPECT_EQ(box["component"], 0);
    EXPECT_GE(box["box"][0].get<double>(), 0);
    EXPECT_LE(box["box"][3].get<double>(), 480);
  }
  nlohmann::json truth_boxes = nlohmann::json::array();
  for (const auto& f : tf::TwoFigures()) {
    const detect::Box b = tf::FigureBox(f);
    truth_boxes.push_back({b.x0, b.y0, b.x1, b.y1});
  }
  const fs::path truth = WriteJson(
      "hog_truth.json", {{"images",
                          {{{"image", "north"}, {"boxes", truth_boxes}},
                           {{"image", "empty.pgm"}, {"boxes", nlohmann::json::array()}}}}});
  const nlohmann::json ap = Json(
      RunGeolift(*db_, {"eval", "detections", dets.string(), "--truth", truth.string(), "--json"}));
  EXPECT_DOUBLE_EQ(ap["average_precision"].get<double>(), 1.0);
  const fs::path features = *dir_ / "hog_features.npy";
  const CliResult r = RunGeolift(*db_, {"detect-context", "--all-images", "--detections",
                                        dets.string(), "--out", features.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadNpy(features).shape, (std::vector<size_t>{2, 90}));
}

}  // namespace
}  // namespace geolift
