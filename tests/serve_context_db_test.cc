// geolift serve's context routes over loopback, against what the CLI computes for the same scene
// (tests/support/query_scene.h: buildings A (10 m) and B (20 m) on the lawn L, camera "north"):
// the maps a GET or a POST /render returns are element for element the arrays `geolift render`
// writes; the features an image sees count the pixels of its feature_ids, rendered before
// `geolift index` and stored after; /surface, the model as glTF and CityJSON (with a bbox); a new
// lift is picked up while clients render, dropping no request; and with the database stopped the
// routes that need it answer 503 and recover when it is back (a private cluster, never the
// shared one).
#include <gdal.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "core/npy.h"
#include "core/process.h"
#include "tests/support/pg_test.h"
#include "tests/support/query_scene.h"
#include "tests/support/serve_test.h"

namespace geolift {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ArrayOf;
using testing::ClientOf;
using testing::ExpectProblem;
using testing::ExpectSameArray;
using testing::Fetch;
using testing::FetchJson;
using testing::NpzOf;
using testing::PostCamera;
using testing::ReadFile;
using testing::RunOk;
using testing::ServeProcess;
using testing::ServeScene;
using testing::TempDir;
using testing::TestDatabase;

const char* kMaps[] = {"depth", "range", "normals", "labels", "feature_ids"};

// Band 1 of a raster file held in memory, read by GDAL as `type` (GDT_Byte, GDT_Float32, ...).
template <typename T>
std::vector<T> RasterBand(const std::string& bytes, GDALDataType type, int* width, int* height) {
  GDALAllRegister();
  static std::atomic<int> next{0};
  const std::string name = "/vsimem/serve_test_" + std::to_string(next++);
  VSIFCloseL(VSIFileFromMemBuffer(name.c_str(),
                                  reinterpret_cast<GByte*>(const_cast<char*>(bytes.data())),
                                  static_cast<vsi_l_offset>(bytes.size()), FALSE));
  std::vector<T> out;
  if (GDALDatasetH ds = GDALOpen(name.c_str(), GA_ReadOnly)) {
    *width = GDALGetRasterXSize(ds);
    *height = GDALGetRasterYSize(ds);
    out.resize(static_cast<size_t>(*width) * *height);
    EXPECT_EQ(GDALRasterIO(GDALGetRasterBand(ds, 1), GF_Read, 0, 0, *width, *height, out.data(),
                           *width, *height, type, 0, 0),
              CE_None);
    GDALClose(ds);
  } else {
    ADD_FAILURE() << "GDAL cannot open the raster (" << bytes.size() << " bytes)";
  }
  VSIUnlink(name.c_str());
  return out;
}

class ServeContext : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { scene_ = new ServeScene; }
  static void TearDownTestSuite() {
    delete scene_;
    scene_ = nullptr;
  }
  void TearDown() override { EXPECT_TRUE(scene_->server->Alive()) << scene_->server->Log(); }
  static httplib::Client Client() { return ClientOf(*scene_->server); }
  static ServeScene* scene_;
};
ServeScene* ServeContext::scene_ = nullptr;

TEST_F(ServeContext, ImagesListsTheImageAndGivesItsCameraFile) {
  auto client = Client();
  const json list = FetchJson(client, "/images");
  ASSERT_EQ(list["images"].size(), 1u) << list.dump();
  EXPECT_EQ(list["numberMatched"], 1);
  const json& entry = list["images"][0];
  EXPECT_EQ(entry["name"], "north");
  EXPECT_EQ(entry["source"], "manual");
  EXPECT_EQ(entry["width"], 640);
  EXPECT_EQ(entry["height"], 480);
  EXPECT_NEAR(entry["center"][0].get<double>(), 85030, 1e-6);
  EXPECT_NEAR(entry["center"][1].get<double>(), 446950, 1e-6);
  EXPECT_NEAR(entry["center"][2].get<double>(), 1.5, 1e-6);

  const json camera = FetchJson(client, "/images/north");
  const json file = json::parse(ReadFile(scene_->camera));
  for (const char* key : {"qvec", "tvec", "params"}) {
    ASSERT_EQ(camera[key].size(), file[key].size()) << key;
    for (size_t i = 0; i < file[key].size(); ++i)
      EXPECT_NEAR(camera[key][i].get<double>(), file[key][i].get<double>(), 1e-9) << key << i;
  }
  for (const char* key : {"width", "height", "model", "crs"}) EXPECT_EQ(camera[key], file[key]);
  // The same image by its qualified name, through the links it gives.
  EXPECT_EQ(FetchJson(client, "/images/manual%2Fnorth")["tvec"], camera["tvec"]);
  ExpectProblem(client.Get("/images/south"), 404, "an unknown image");
}

TEST_F(ServeContext, ContextMapsAreTheArraysTheRenderCommandWrites) {
  auto client = Client();
  for (const char* map : kMaps) {
    const std::string body = Fetch(client, std::string("/images/north/context/") + map + ".npy");
    ExpectSameArray(ArrayOf(body, std::string("GET ") + map + ".npy"), scene_->Reference(map));
  }
  // The scene is seen: both buildings and the lawn are in the ids.
  const NpyArray ids = scene_->Reference("feature_ids");
  const std::set<int64_t> seen(ids.Values<int64_t>().begin(), ids.Values<int64_t>().end());
  for (const char* f : {"A", "B", "L"}) EXPECT_TRUE(seen.count(scene_->FeatureId(f))) << f;
  // The links of /images/north lead to the same maps.
  const json camera = FetchJson(client, "/images/north");
  for (const json& link : camera["links"]) {
    if (link["rel"] != "depth") continue;
    const std::string href = link["href"];
    const std::string path = href.substr(href.find('/', std::strlen("http://")));
    ExpectSameArray(ArrayOf(Fetch(client, path), "GET " + path), scene_->Reference("depth"));
  }
}

TEST_F(ServeContext, ContextPicturesHoldTheSameValues) {
  auto client = Client();
  const NpyArray depth = scene_->Reference("depth");
  const auto depth_m = depth.Values<float>();

  // depth.png: 16-bit millimetres, 0 where there is no depth or it is past 65.535 m.
  const std::string png = Fetch(client, "/images/north/context/depth.png");
  const cv::Mat mm =
      cv::imdecode(std::vector<uint8_t>(png.begin(), png.end()), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(mm.type(), CV_16UC1);
  ASSERT_EQ(mm.rows, 480);
  ASSERT_EQ(mm.cols, 640);
  int64_t valid = 0, beyond = 0, wrong = 0;
  for (int v = 0; v < mm.rows; ++v) {
    for (int u = 0; u < mm.cols; ++u) {
      const float d = depth_m[static_cast<size_t>(v) * 640 + u];
      const double want_mm = std::isnan(d) ? 0 : std::round(1000.0 * d);
      const uint16_t want = want_mm > 65535 ? 0 : static_cast<uint16_t>(want_mm);
      wrong += mm.at<uint16_t>(v, u) != want;
      valid += want != 0;
      beyond += want_mm > 65535;
    }
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(valid, 10000);
  EXPECT_GT(beyond, 0);  // the lawn's far end, 90 m away
  const cv::Mat cli_mm =
      cv::imread((scene_->reference / "depth_mm.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(cv::countNonZero(cli_mm != mm), 0) << "depth.png differs from render's depth_mm.png";

  // labels.png: an indexed PNG whose pixel values are the label ids.
  int w = 0, h = 0;
  const auto labels =
      RasterBand<uint8_t>(Fetch(client, "/images/north/context/labels.png"), GDT_Byte, &w, &h);
  EXPECT_EQ(w, 640);
  EXPECT_EQ(h, 480);
  const NpyArray want_labels = scene_->Reference("labels");
  EXPECT_TRUE(std::equal(labels.begin(), labels.end(), want_labels.Values<uint8_t>().begin(),
                         want_labels.Values<uint8_t>().end()));
  EXPECT_EQ(labels,
            RasterBand<uint8_t>(ReadFile(scene_->reference / "labels.png"), GDT_Byte, &w, &h));

  // depth.tif: float metres, NaN where there is no depth.
  const auto tif =
      RasterBand<float>(Fetch(client, "/images/north/context/depth.tif"), GDT_Float32, &w, &h);
  ASSERT_EQ(tif.size(), depth_m.size());
  int64_t differ = 0;
  for (size_t i = 0; i < tif.size(); ++i)
    differ += !(tif[i] == depth_m[i] || (std::isnan(tif[i]) && std::isnan(depth_m[i])));
  EXPECT_EQ(differ, 0);
  // The same map by ?f=.
  EXPECT_EQ(Fetch(client, "/images/north/context/depth?f=png"), png);
  ExpectProblem(client.Get("/images/north/context/feature_ids.png"), 400, "ids as PNG");
  ExpectProblem(client.Get("/images/north/context/height.npy"), 404, "an unknown map");
}

TEST_F(ServeContext, PostRenderReturnsTheSameMapsAsNpz) {
  auto client = Client();
  const std::string camera = ReadFile(scene_->camera);
  const auto all = PostCamera(client, "/render", camera);
  ASSERT_TRUE(all);
  ASSERT_EQ(all->status, 200) << all->body.substr(0, 300);
  EXPECT_EQ(all->get_header_value("X-Geolift-Lift-Run"),
            scene_->db.Scalar("SELECT max(id) FROM geolift.lift_runs"));
  const auto arrays = NpzOf(all->body);
  ASSERT_EQ(arrays.size(), 5u);
  for (const char* map : kMaps) {
    ASSERT_TRUE(arrays.count(map)) << map;
    ExpectSameArray(arrays.at(map), scene_->Reference(map));
  }
  const auto two = PostCamera(client, "/render?maps=depth,labels", camera);
  ASSERT_TRUE(two);
  ASSERT_EQ(two->status, 200) << two->body.substr(0, 300);
  const auto some = NpzOf(two->body);
  ASSERT_EQ(some.size(), 2u);
  ExpectSameArray(some.at("depth"), scene_->Reference("depth"));
  ExpectSameArray(some.at("labels"), scene_->Reference("labels"));
  // Deflated: smaller, the same arrays.
  const auto packed = PostCamera(client, "/render?maps=depth,labels&compress=1", camera);
  ASSERT_TRUE(packed);
  EXPECT_LT(packed->body.size(), two->body.size());
  ExpectSameArray(NpzOf(packed->body).at("depth"), scene_->Reference("depth"));
  // Without a name or a crs (the model's is taken), and with a camera in another CRS.
  json bare = json::parse(camera);
  bare.erase("name");
  bare.erase("crs");
  const auto unnamed = PostCamera(client, "/render?maps=depth", bare.dump());
  ASSERT_TRUE(unnamed);
  ASSERT_EQ(unnamed->status, 200) << unnamed->body.substr(0, 300);
  ExpectSameArray(NpzOf(unnamed->body).at("depth"), scene_->Reference("depth"));
  bare["crs"] = "EPSG:4326";
  ExpectProblem(PostCamera(client, "/render", bare.dump()), 400, "a camera in another CRS");
  ExpectProblem(PostCamera(client, "/render?maps=depth,height", camera), 400, "an unknown map");
}

TEST_F(ServeContext, SurfaceGivesTheTopSurfacesHeightLabelAndFeature) {
  auto client = Client();
  const json a = FetchJson(client, "/surface?x=85010&y=447010");
  EXPECT_DOUBLE_EQ(a["height_m"].get<double>(), 10);
  EXPECT_EQ(a["label"], "building");
  EXPECT_EQ(a["feature_id"], scene_->FeatureId("A"));
  const json b = FetchJson(client, "/surface?x=85050&y=447010");
  EXPECT_DOUBLE_EQ(b["height_m"].get<double>(), 20);
  EXPECT_EQ(b["feature_id"], scene_->FeatureId("B"));
  const json lawn = FetchJson(client, "/surface?x=85030&y=447010");
  EXPECT_DOUBLE_EQ(lawn["height_m"].get<double>(), 0);
  EXPECT_EQ(lawn["label"], "plants");
  ExpectProblem(client.Get("/surface?x=90000&y=400000"), 404, "outside the map");
  ExpectProblem(client.Get("/surface?x=85010"), 400, "no y");
  ExpectProblem(client.Get("/surface?x=85010&y=abc"), 400, "y not a number");
}

uint32_t U32At(const std::string& bytes, size_t at) {
  uint32_t v = 0;
  if (at + 4 <= bytes.size()) std::memcpy(&v, bytes.data() + at, 4);
  return v;
}

// The JSON chunk of a binary glTF.
json GlbJson(const std::string& glb) {
  return json::parse(glb.substr(20, U32At(glb, 12)), nullptr, false);
}

// Validates a binary glTF: the header, its two chunks, and every buffer view and accessor inside
// the binary chunk.
void ExpectValidGlb(const std::string& glb) {
  ASSERT_GE(glb.size(), 28u);
  EXPECT_EQ(glb.substr(0, 4), "glTF");
  EXPECT_EQ(U32At(glb, 4), 2u);
  EXPECT_EQ(U32At(glb, 8), glb.size());
  const uint32_t json_length = U32At(glb, 12);
  EXPECT_EQ(glb.substr(16, 4), "JSON");
  ASSERT_LE(20 + json_length + 8, glb.size());
  const json doc = GlbJson(glb);
  ASSERT_TRUE(doc.is_object());
  const size_t bin_at = 20 + json_length;
  const uint32_t bin_length = U32At(glb, bin_at);
  EXPECT_EQ(glb.substr(bin_at + 4, 4), std::string("BIN\0", 4));
  EXPECT_EQ(bin_at + 8 + bin_length, glb.size());
  EXPECT_EQ(doc["asset"]["version"], "2.0");
  ASSERT_EQ(doc["buffers"].size(), 1u);
  EXPECT_LE(doc["buffers"][0]["byteLength"].get<size_t>(), bin_length);
  for (const json& view : doc["bufferViews"]) {
    EXPECT_LE(view.value("byteOffset", size_t{0}) + view["byteLength"].get<size_t>(), bin_length);
  }
  const std::map<std::string, size_t> components = {
      {"SCALAR", 1}, {"VEC2", 2}, {"VEC3", 3}, {"VEC4", 4}};
  const std::map<int, size_t> bytes = {{5120, 1}, {5121, 1}, {5122, 2},
                                       {5123, 2}, {5125, 4}, {5126, 4}};
  ASSERT_FALSE(doc["accessors"].empty());
  for (const json& a : doc["accessors"]) {
    const json& view = doc["bufferViews"].at(a["bufferView"].get<size_t>());
    const size_t size = a["count"].get<size_t>() * components.at(a["type"]) *
                        bytes.at(a["componentType"].get<int>());
    EXPECT_LE(a.value("byteOffset", size_t{0}) + size, view["byteLength"].get<size_t>());
  }
  EXPECT_FALSE(doc["meshes"].empty());
}

// The CityObjects of a CityJSON answer, "id Type", with every boundary index inside `vertices`.
std::set<std::string> CityObjectsOf(const std::string& text) {
  const json doc = json::parse(text);
  EXPECT_EQ(doc["type"], "CityJSON");
  const size_t vertices = doc["vertices"].size();
  std::set<std::string> out;
  for (const auto& [id, object] : doc["CityObjects"].items()) {
    out.insert(id + " " + object["type"].get<std::string>());
    size_t max_index = 0;
    std::function<void(const json&)> walk = [&](const json& j) {
      if (j.is_array()) {
        for (const json& e : j) walk(e);
      } else if (j.is_number_unsigned()) {
        max_index = std::max(max_index, j.get<size_t>());
      }
    };
    EXPECT_FALSE(object["geometry"].empty()) << id;
    for (const json& g : object["geometry"]) walk(g["boundaries"]);
    EXPECT_LT(max_index, vertices) << id;
  }
  return out;
}

TEST_F(ServeContext, ModelAsGlbAndCityJsonWithABbox) {
  auto client = Client();
  ExpectValidGlb(Fetch(client, "/model.glb"));
  using Set = std::set<std::string>;
  EXPECT_EQ(CityObjectsOf(Fetch(client, "/model.city.json")),
            (Set{"map.A Building", "map.B Building", "map.L PlantCover"}));
  // A box inside A: A, and the lawn, whose footprint covers A's (the filter is on footprints).
  const std::string inside_a = "bbox=85001,447001,85019,447019";
  EXPECT_EQ(CityObjectsOf(Fetch(client, "/model.city.json?" + inside_a)),
            (Set{"map.A Building", "map.L PlantCover"}));
  EXPECT_EQ(CityObjectsOf(Fetch(client, "/model.city.json?" + inside_a + "&label=building")),
            (Set{"map.A Building"}));
  EXPECT_EQ(CityObjectsOf(Fetch(client, "/model.city.json?bbox=85021,446990,85039,446999")),
            (Set{"map.L PlantCover"}));
  EXPECT_EQ(CityObjectsOf(Fetch(client, "/model.city.json?bbox=0,0,1,1")), Set{});
  const std::string only_a = Fetch(client, "/model.glb?" + inside_a + "&label=building");
  ExpectValidGlb(only_a);
  EXPECT_EQ(GlbJson(only_a)["meshes"].size(), 1u);
  ExpectProblem(client.Get("/model.glb?bbox=1,2,3"), 400, "a bbox of three numbers");
  ExpectProblem(client.Get("/model.glb?label=roads"), 400, "an unknown label");
}

// What GET /images/north/features says, by source id: "pixels share nearest median".
std::map<std::string, json> FeaturesBySource(const json& body) {
  std::map<std::string, json> out;
  for (const json& f : body["features"]) out[f["source_id"]] = f;
  return out;
}

TEST(ServeImageFeatures, CountTheFeatureIdPixelsRenderedThenStored) {
  ServeScene scene;
  auto client = ClientOf(*scene.server);
  const NpyArray ids = scene.Reference("feature_ids");
  std::map<int64_t, int64_t> pixels;
  for (int64_t id : ids.Values<int64_t>()) pixels[id] += id >= 0;

  const json rendered = FetchJson(client, "/images/north/features");
  EXPECT_EQ(rendered["from"], "rendered");
  EXPECT_EQ(rendered["image"], "manual/north");
  const auto by_source = FeaturesBySource(rendered);
  ASSERT_EQ(by_source.size(), 3u) << rendered.dump();
  for (const char* f : {"A", "B", "L"}) {
    EXPECT_EQ(by_source.at(f)["feature_id"], scene.FeatureId(f));
    EXPECT_EQ(by_source.at(f)["pixels"], pixels[scene.FeatureId(f)]) << f;
    EXPECT_NEAR(by_source.at(f)["share"].get<double>(), pixels[scene.FeatureId(f)] / 307200.0,
                1e-12);
  }
  // Both buildings' faces stand 50 m ahead.
  EXPECT_NEAR(by_source.at("A")["nearest_depth_m"].get<double>(), 50, 1e-3);
  EXPECT_NEAR(by_source.at("B")["median_depth_m"].get<double>(), 50, 1e-3);

  RunOk(scene.db, {"index", "--images", "north"});
  const json stored = FetchJson(client, "/images/north/features");
  EXPECT_EQ(stored["from"], "stored");
  EXPECT_EQ(stored["lift_run"], rendered["lift_run"]);
  const auto again = FeaturesBySource(stored);
  ASSERT_EQ(again.size(), 3u) << stored.dump();
  for (const auto& [source, f] : by_source) {
    EXPECT_EQ(again.at(source)["pixels"], f["pixels"]) << source;
    for (const char* key : {"share", "nearest_depth_m", "median_depth_m"})
      EXPECT_NEAR(again.at(source)[key].get<double>(), f[key].get<double>(), 1e-5)
          << source << " " << key;
  }
}

json Health(httplib::Client& client) { return FetchJson(client, "/health"); }

TEST(ServeReload, ANewLiftIsServedWithoutDroppingARequest) {
  ServeScene scene;
  auto client = ClientOf(*scene.server);
  const json before = Health(client);
  EXPECT_EQ(before["bvh_builds"], 1);
  const std::string old_run = scene.db.Scalar("SELECT max(id) FROM geolift.lift_runs");
  const std::string camera = ReadFile(scene.camera);

  // A client renders in a loop; each answer is kept as (status, lift run, depth bytes' hash).
  struct Answer {
    int status = 0;
    std::string run;
    size_t depth_hash = 0;
  };
  std::vector<Answer> answers;
  std::mutex answers_mutex;
  std::atomic<bool> stop{false};
  std::thread renderer([&] {
    auto c = ClientOf(*scene.server);
    while (!stop) {
      Answer a;
      if (const auto r = PostCamera(c, "/render?maps=depth", camera)) {
        a.status = r->status;
        a.run = r->get_header_value("X-Geolift-Lift-Run");
        if (r->status == 200) {
          const NpyArray depth = NpzOf(r->body).at("depth");
          a.depth_hash = std::hash<std::string_view>()(std::string_view(
              reinterpret_cast<const char*>(depth.bytes.data()), depth.bytes.size()));
        }
      }
      std::lock_guard lock(answers_mutex);
      answers.push_back(a);
    }
  });
  auto count = [&] {
    std::lock_guard lock(answers_mutex);
    return answers.size();
  };
  auto wait_for = [](auto&& done, double seconds) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (!done() && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return done();
  };
  ASSERT_TRUE(wait_for([&] { return count() >= 5; }, 60));
  // Building A 5 m higher: a manual correction, then the lift that applies it.
  RunOk(scene.db, {"lift", "set", "map/A", "--height", "15"});
  RunOk(scene.db, {"lift"});
  const std::string new_run = scene.db.Scalar("SELECT max(id) FROM geolift.lift_runs");
  ASSERT_NE(new_run, old_run);
  EXPECT_TRUE(wait_for([&] { return Health(client)["bvh_builds"] == 2; }, 30))
      << Health(client).dump();
  const size_t at_reload = count();
  EXPECT_TRUE(wait_for([&] { return count() >= at_reload + 5; }, 60));
  stop = true;
  renderer.join();

  const json after = Health(client);
  EXPECT_EQ(after["bvh_builds"], 2);
  EXPECT_EQ(std::to_string(after["lift_run"].get<int64_t>()), new_run);
  // What the CLI renders from the new model.
  scene.Render(scene.dir / "after");
  const NpyArray old_depth = scene.Reference("depth");
  const NpyArray new_depth = ReadNpy(scene.dir / "after" / "depth.npy");
  auto hash = [](const NpyArray& a) {
    return std::hash<std::string_view>()(
        std::string_view(reinterpret_cast<const char*>(a.bytes.data()), a.bytes.size()));
  };
  // Between A's old roof (v = 240 - 500 * 8.5 / 50 = 155) and its new one (v = 105), above A's
  // middle (u = 320 - 500 * 20 / 50 = 120): sky before, A's wall 50 m away after.
  const size_t pixel = 130 * 640 + 120;
  EXPECT_TRUE(std::isnan(old_depth.Values<float>()[pixel]));
  EXPECT_NEAR(new_depth.Values<float>()[pixel], 50, 1e-3);
  int64_t old_seen = 0, new_seen = 0;
  for (const Answer& a : answers) {
    ASSERT_EQ(a.status, 200) << "a render failed during the reload";
    if (a.run == old_run) {
      EXPECT_EQ(a.depth_hash, hash(old_depth));
      ++old_seen;
    } else {
      EXPECT_EQ(a.run, new_run);
      EXPECT_EQ(a.depth_hash, hash(new_depth));
      ++new_seen;
    }
  }
  EXPECT_GE(old_seen, 5);
  EXPECT_GE(new_seen, 5);
  // The GET routes serve the new model too.
  ExpectSameArray(ArrayOf(Fetch(client, "/images/north/context/depth.npy"), "depth.npy after"),
                  new_depth);
  EXPECT_DOUBLE_EQ(FetchJson(client, "/surface?x=85010&y=447010")["height_m"].get<double>(), 15);
}

// geolift with GEOLIFT_HOME = `home` (its own embedded cluster), not the shared test database.
RunResult GeoliftAt(const fs::path& home, const std::vector<std::string>& args) {
  std::vector<std::string> argv = {testing::GeoliftBinary().string()};
  argv.insert(argv.end(), args.begin(), args.end());
  RunOptions run;
  run.env = {"GEOLIFT_DB=", "GEOLIFT_HOME=" + home.string()};
  run.split_stderr = true;
  run.timeout_s = 180;
  return RunProcess(argv, run);
}

void GeoliftAtOk(const fs::path& home, const std::vector<std::string>& args) {
  const RunResult r = GeoliftAt(home, args);
  ASSERT_EQ(r.exit_code, 0) << args[0] << ": " << r.error_output;
}

TEST(ServeDatabaseLoss, RoutesThatNeedTheDatabaseAnswer503AndRecover) {
  // A private cluster: stopping it disturbs no other test.
  TempDir home;
  struct StopCluster {
    const fs::path& home;
    ~StopCluster() { GeoliftAt(home, {"db", "stop"}); }
  } stop_cluster{home.path()};
  TempDir dir;
  for (const auto& command : testing::WriteQueryScene(dir.path()))
    ASSERT_NO_FATAL_FAILURE(GeoliftAtOk(home.path(), command));
  std::string url = GeoliftAt(home.path(), {"db", "url"}).output;
  while (!url.empty() && url.back() == '\n') url.pop_back();
  ServeProcess server(url, {"--poll", "0.2"});
  auto client = ClientOf(server);
  const std::string camera = ReadFile(dir / "north.json");
  Fetch(client, "/images");
  const std::string depth_before = Fetch(client, "/images/north/context/depth.npy");

  ASSERT_NO_FATAL_FAILURE(GeoliftAtOk(home.path(), {"db", "stop"}));
  // Each of the pool's connections breaks on its first use; every answer is a 503, none a 500.
  for (int i = 0; i < 12; ++i) {
    ExpectProblem(client.Get("/images"), 503, "images without the database");
    ExpectProblem(client.Get("/surface?x=85010&y=447010"), 503, "surface without the database");
    ExpectProblem(client.Get("/images/north/context/depth.npy"), 503, "a map without it");
  }
  // The model is in memory: rendering a camera of the client's needs no database.
  const auto render = PostCamera(client, "/render?maps=depth", camera);
  ASSERT_TRUE(render);
  EXPECT_EQ(render->status, 200) << render->body.substr(0, 300);
  EXPECT_EQ(Health(client)["status"], "ok");

  ASSERT_NO_FATAL_FAILURE(GeoliftAtOk(home.path(), {"db", "start"}));
  const auto r = client.Get("/images");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << "the first request after the restart: " << r->body;
  EXPECT_EQ(Fetch(client, "/images/north/context/depth.npy"), depth_before);
  EXPECT_DOUBLE_EQ(FetchJson(client, "/surface?x=85010&y=447010")["height_m"].get<double>(), 10);
  EXPECT_TRUE(server.Alive()) << server.Log();
}

}  // namespace
}  // namespace geolift
