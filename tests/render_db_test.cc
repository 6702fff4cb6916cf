// `geolift render` and `geolift context` end to end against PostGIS: the synthetic campus lifted
// from its attributes and rendered into its own cameras, checked against the generator's exact
// points (each observed facade point is where the rendered building is, at its depth); the files
// and their formats; resuming and --force; cameras that must be refused.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/camera_file.h"
#include "core/npy.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

synth::SynthScene LiftedCampus(const TestDatabase& db, const fs::path& dir) {
  synth::SynthOptions o;
  o.seed = 8;
  o.buildings = 6;
  o.cameras = 6;
  o.points_per_building = 400;
  o.ground_points = 400;
  o.image_width_px = 320;
  o.image_height_px = 240;
  o.focal_length_px = 280;
  synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir, "test");
  std::ofstream(dir / "rules.yaml") << R"(
rules:
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof: [{height_field: {}}]
    base: [{attribute: base_height_m}, {default_m: 0}]
  - name: ground
    match: {}
    lift: ground
    height: [{attribute: base_height_m}, {default_m: 0}]
)";
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  RunOk(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string()});
  RunOk(db, {"lift", "--rules", (dir / "rules.yaml").string()});
  return scene;
}

std::map<std::string, int64_t> FeatureIdsBySourceId(const TestDatabase& db) {
  std::map<std::string, int64_t> out;
  sql::Connection conn = db.Connect();
  sql::Result r = conn.Exec("SELECT attributes->>'id', id FROM geolift.features");
  for (int i = 0; i < r.Rows(); ++i) out[std::string(r.Text(i, 0))] = r.Int(i, 1);
  return out;
}

TEST(RenderDb, ContextOfTheCampusCamerasPutsEveryObservedFacadePointOnItsBuilding) {
  TempDir dir;
  TestDatabase db;
  const synth::SynthScene scene = LiftedCampus(db, dir.path());
  const fs::path out = dir / "ctx";
  const nlohmann::json report = Json(
      RunGeolift(db, {"context", "--all", "--out", out.string(), "--contact-sheet", "--json"}));
  EXPECT_EQ(report["images"], scene.cameras.size());
  EXPECT_EQ(report["rendered"], scene.cameras.size());
  const auto feature_of = FeatureIdsBySourceId(db);

  int checked = 0, agree = 0;
  double worst_depth_m = 0;
  for (size_t c = 0; c < scene.cameras.size(); ++c) {
    const synth::SynthCamera& cam = scene.cameras[c];
    const fs::path d = out / cam.name;
    for (const char* f :
         {"depth.npy", "range.npy", "normals.npy", "labels.npy", "labels.json", "feature_ids.npy",
          "labels.png", "depth.png", "depth_mm.png", "contact_sheet.png", "context.json"}) {
      EXPECT_TRUE(fs::exists(d / f)) << d / f;
    }
    const NpyArray depth = ReadNpy(d / "depth.npy");
    ASSERT_EQ(depth.shape, (std::vector<size_t>{240, 320}));
    EXPECT_EQ(depth.dtype, NpyDtype::kFloat32);
    EXPECT_EQ(ReadNpy(d / "normals.npy").shape, (std::vector<size_t>{240, 320, 3}));
    EXPECT_EQ(ReadNpy(d / "labels.npy").dtype, NpyDtype::kUInt8);
    const NpyArray ids_array = ReadNpy(d / "feature_ids.npy");
    EXPECT_EQ(ids_array.dtype, NpyDtype::kInt64);
    const auto depth_v = depth.Values<float>();
    const auto labels_v = ReadNpy(d / "labels.npy").Values<uint8_t>();
    const auto ids_v = ids_array.Values<int64_t>();
    const nlohmann::json labels_json = nlohmann::json::parse(std::ifstream(d / "labels.json"));
    EXPECT_EQ(labels_json["1"], "building");
    EXPECT_EQ(labels_json["5"], "sky");
    // Every facade point the camera observes, away from pixel edges of its building.
    for (const synth::SynthPoint& p : scene.points) {
      if (p.surface != synth::Surface::kFacade) continue;
      for (const synth::Observation& ob : p.observations) {
        if (ob.camera_index != static_cast<int>(c)) continue;
        const int u = static_cast<int>(std::floor(ob.pixel.x())),
                  v = static_cast<int>(std::floor(ob.pixel.y()));
        const size_t i = static_cast<size_t>(v) * 320 + u;
        const Eigen::Vector3d x_cam = cam.cam_from_map.Apply(p.xyz_map);
        ++checked;
        if (ids_v[i] == feature_of.at(std::to_string(p.polygon_id)) && labels_v[i] == 1) {
          ++agree;
          // The pixel's centre is within half a pixel of the point: depth within what half a pixel
          // at a grazing facade allows.
          worst_depth_m = std::max(worst_depth_m, std::abs(depth_v[i] - x_cam.z()) / x_cam.z());
        }
      }
    }
    const nlohmann::json context = nlohmann::json::parse(std::ifstream(d / "context.json"));
    EXPECT_EQ(context["name"], cam.name);
    EXPECT_EQ(context["rays"], 320 * 240);
  }
  EXPECT_GT(checked, 200);
  EXPECT_GE(agree, checked * 97 / 100) << agree << " of " << checked;
  EXPECT_LT(worst_depth_m, 0.05);

  // Run again: everything is done already; --force redoes one; a stale .partial is cleaned up.
  fs::create_directories(out / (scene.cameras[0].name + ".partial"));
  const nlohmann::json again =
      Json(RunGeolift(db, {"context", "--all", "--out", out.string(), "--json"}));
  EXPECT_EQ(again["rendered"], 0);
  EXPECT_EQ(again["skipped"], scene.cameras.size());
  fs::remove(out / scene.cameras[1].name / "context.json");  // as if interrupted before the end
  const nlohmann::json resumed =
      Json(RunGeolift(db, {"context", "--all", "--out", out.string(), "--json"}));
  EXPECT_EQ(resumed["rendered"], 1);
  const nlohmann::json forced = Json(RunGeolift(db, {"context", "--images", scene.cameras[0].name,
                                                     "--out", out.string(), "--force", "--json"}));
  EXPECT_EQ(forced["rendered"], 1);
  EXPECT_FALSE(fs::exists(out / (scene.cameras[0].name + ".partial")));
}

TEST(RenderDb, RenderFromACameraFileEqualsRenderOfThePosedImageAndFormatsAgree) {
  TempDir dir;
  TestDatabase db;
  const synth::SynthScene scene = LiftedCampus(db, dir.path());
  const synth::SynthCamera& cam = scene.cameras[2];
  const fs::path file = dir / "cameras" / synth::CameraJsonFileName(cam);
  RunOk(db, {"render", file.string(), "--out", (dir / "a").string()});
  RunOk(db, {"render", "--image", cam.name, "--out", (dir / "b").string()});
  for (const char* f : {"depth.npy", "labels.npy", "feature_ids.npy", "normals.npy"}) {
    const NpyArray a = ReadNpy(dir / "a" / f), b = ReadNpy(dir / "b" / f);
    EXPECT_EQ(a.bytes, b.bytes) << f;
  }
  RunOk(db, {"render", file.string(), "--out", (dir / "z").string(), "--compress", "--outputs",
             "depth,normals,labels"});
  const auto npz = ReadNpz(dir / "z" / "context.npz");
  ASSERT_EQ(npz.size(), 3u);
  EXPECT_EQ(npz.at("depth").bytes, ReadNpy(dir / "a" / "depth.npy").bytes);
  EXPECT_EQ(npz.at("labels").bytes, ReadNpy(dir / "a" / "labels.npy").bytes);
  EXPECT_FALSE(fs::exists(dir / "z" / "range.npy"));
  EXPECT_FALSE(fs::exists(dir / "z" / "labels.png"));
  RunOk(db, {"render", file.string(), "--out", (dir / "t").string(), "--format", "tiff",
             "--outputs", "depth,normals,feature_ids"});
  for (const char* f : {"depth.tif", "normals.tif", "feature_ids.tif", "context.json"})
    EXPECT_TRUE(fs::exists(dir / "t" / f)) << f;
  EXPECT_FALSE(fs::exists(dir / "t" / "depth.npy"));

  // --range: only the meshes near the camera.
  const nlohmann::json all =
      Json(RunGeolift(db, {"context", "--all", "--out", (dir / "c1").string(), "--json"}));
  const nlohmann::json near = Json(RunGeolift(db, {"context", "--images", cam.name, "--range", "30",
                                                   "--out", (dir / "c2").string(), "--json"}));
  EXPECT_LT(near["scene"]["meshes"].get<int>(), all["scene"]["meshes"].get<int>());
  EXPECT_GT(near["scene"]["meshes"].get<int>(), 0);
  EXPECT_EQ(all["scene"]["meshes"], all["scene"]["meshes_in_model"]);
}

TEST(RenderDb, DegenerateCamerasAndMissingModelsAreRefused) {
  TempDir dir;
  TestDatabase db;
  const synth::SynthScene scene = LiftedCampus(db, dir.path());
  const nlohmann::json good =
      CameraToJson(ReadCameraFile(dir / "cameras" / synth::CameraJsonFileName(scene.cameras[0])));
  auto refuse = [&](const std::string& what, nlohmann::json doc, const std::string& expect) {
    const fs::path f = dir / (what + ".json");
    std::ofstream(f) << doc.dump();
    const fs::path out = dir / ("out_" + what);
    const CliResult r = RunGeolift(db, {"render", f.string(), "--out", out.string()});
    EXPECT_EQ(r.exit_code, 1) << what << ": " << r.err;
    EXPECT_NE(r.err.find(f.filename().string()), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(expect), std::string::npos) << what << ": " << r.err;
    EXPECT_FALSE(fs::exists(out / "depth.npy")) << what;
  };
  nlohmann::json zero = good;
  zero["width"] = 0;
  refuse("zero_size", zero, "width");
  nlohmann::json quat = good;
  quat["qvec"] = {0.9, 0.1, 0.1, 0.1};
  refuse("quaternion", quat, "unit");
  std::ofstream(dir / "nan.json")
      << R"({"name": "x", "width": 10, "height": 10, "model": "PINHOLE", "params": [10, 10, 5, NaN],
    "qvec": [1, 0, 0, 0], "tvec": [0, 0, 0], "crs": "EPSG:28992"})";
  const CliResult nan =
      RunGeolift(db, {"render", (dir / "nan.json").string(), "--out", (dir / "o").string()});
  EXPECT_EQ(nan.exit_code, 1) << nan.err;
  EXPECT_NE(nan.err.find("nan.json"), std::string::npos) << nan.err;
  nlohmann::json crs = good;
  crs["crs"] = "EPSG:4326";
  refuse("crs", crs, "EPSG:4326");
  const CliResult usage = RunGeolift(db, {"render", "--out", (dir / "u").string()});
  EXPECT_EQ(usage.exit_code, 2) << usage.err;
  const CliResult bad_outputs = RunGeolift(
      db, {"context", "--all", "--out", (dir / "u").string(), "--outputs", "depth,colour"});
  EXPECT_EQ(bad_outputs.exit_code, 2);
  EXPECT_NE(bad_outputs.err.find("colour"), std::string::npos);

  // Before any lift: a clear error.
  TestDatabase empty;
  RunOk(empty, {"init", "--crs", "EPSG:28992"});
  RunOk(empty, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class"});
  const CliResult unlifted = RunGeolift(
      empty, {"render", (dir / "cameras" / synth::CameraJsonFileName(scene.cameras[0])).string(),
              "--out", (dir / "e").string()});
  EXPECT_EQ(unlifted.exit_code, 1);
  EXPECT_NE(unlifted.err.find("geolift lift"), std::string::npos) << unlifted.err;
}

}  // namespace
}  // namespace geolift
