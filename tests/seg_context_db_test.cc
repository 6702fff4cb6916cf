// geolift seg-context and geolift context --outputs seg_features end to end against PostGIS, on
// the query scene (tests/support/query_scene.h: two buildings on a lawn, camera "north" 640 x 480,
// f = 500 px, 1.5 m up, 50 m south of the buildings): the stack's shape and legend, values known
// from the scene's geometry, the discs equal to brute-force sums over the rendered labels, the
// detection channel, and the errors.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/float16.h"
#include "core/npy.h"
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

constexpr int kW = 640, kH = 480;
constexpr size_t kChannels = 38;  // 16 label, 12 normal, 9 HOG, 1 detection

struct Stack {
  std::vector<float> data;
  std::vector<std::string> names;
  float At(int u, int v, const std::string& name) const {
    const auto it = std::find(names.begin(), names.end(), name);
    EXPECT_NE(it, names.end()) << name;
    return data[(static_cast<size_t>(v) * kW + u) * names.size() + (it - names.begin())];
  }
};

Stack ReadStack(const fs::path& dir) {
  const nlohmann::json legend = nlohmann::json::parse(std::ifstream(dir / "seg_features.json"));
  const NpyArray a = ReadNpy(dir / "seg_features.npy");
  EXPECT_EQ(a.shape, (std::vector<size_t>{kH, kW, legend["channels"].size()}));
  return {a.AsFloat(), legend["channels"].get<std::vector<std::string>>()};
}

// The share of label `id` in the disc of radius r_px around (u, v), counted pixel by pixel.
float BruteForceShare(const std::vector<uint8_t>& labels, int u, int v, double r_px, int id) {
  int total = 0, hits = 0;
  const int R = static_cast<int>(std::ceil(r_px));
  for (int dy = -R; dy <= R; ++dy)
    for (int dx = -R; dx <= R; ++dx) {
      const int x = u + dx, y = v + dy;
      if (dx * dx + dy * dy > r_px * r_px || x < 0 || y < 0 || x >= kW || y >= kH) continue;
      ++total;
      hits += labels[static_cast<size_t>(y) * kW + x] == id;
    }
  return static_cast<float>(hits) / static_cast<float>(total);
}

class SegContextDb : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const auto& command : testing::WriteQueryScene(dir_.path())) RunOk(db_, command);
    // A box over building A's front (u 20..220, v 155..255) and a weaker one overlapping it.
    std::ofstream(dir_ / "dets.json") << R"({"images": [{"image": "north", "detections": [
        {"box": [100, 180, 140, 250], "score": 0.9, "component": 0},
        {"box": [130, 170, 200, 250], "score": 0.4}]}]})";
  }
  TempDir dir_;
  TestDatabase db_;
};

TEST_F(SegContextDb, StackOfTheNorthCameraHoldsTheScenesKnownContext) {
  const fs::path out = dir_ / "seg";
  const nlohmann::json r = Json(
      RunGeolift(db_, {"seg-context", "--image", "north", "--out", out.string(), "--detections",
                       (dir_ / "dets.json").string(), "--dtype", "float32", "--json"}));
  EXPECT_EQ(r["channels"], kChannels);
  EXPECT_EQ(r["width"], kW);
  EXPECT_GE(r["compute_ms"].get<double>(), 0.0);
  const nlohmann::json legend = nlohmann::json::parse(std::ifstream(out / "seg_features.json"));
  EXPECT_EQ(legend["dtype"], "float32");
  EXPECT_EQ(legend["image"], "north");
  EXPECT_EQ(legend["detections"], 2);
  EXPECT_NEAR(legend["radii_px"][3].get<double>(), 500 * std::tan(5 * M_PI / 180), 1e-9);
  const Stack s = ReadStack(out);
  ASSERT_EQ(s.names.size(), kChannels);
  // Between the buildings, above them: sky in the whole 5-degree disc (43.7 px), no surface.
  EXPECT_EQ(s.At(320, 100, "label_sky_r5"), 1.0f);
  EXPECT_EQ(s.At(320, 100, "normal_vertical_r5"), 0.0f);
  EXPECT_EQ(s.At(320, 100, "normal_up_r0"), 0.0f);
  // On building A's front wall, 50 m away: building and vertical, out to 1 degree (8.7 px).
  EXPECT_EQ(s.At(120, 200, "label_building_r0"), 1.0f);
  EXPECT_EQ(s.At(120, 200, "label_building_r1"), 1.0f);
  EXPECT_EQ(s.At(120, 200, "normal_vertical_r1"), 1.0f);
  // The lawn between the buildings, 40.5 m ahead (v = 258): plants facing up.
  EXPECT_EQ(s.At(320, 258, "label_plants_r0"), 1.0f);
  EXPECT_EQ(s.At(320, 258, "normal_up_r0"), 1.0f);
  // 4.7 m ahead, short of the lawn: nothing hit below the horizon, unknown, in no channel.
  for (const char* c : {"label_building_r0", "label_plants_r0", "label_pavement_r0", "label_sky_r0",
                        "normal_up_r0", "normal_down_r0", "normal_vertical_r0"})
    EXPECT_EQ(s.At(320, 400, c), 0.0f) << c;
  // The detection channel: 0.9 where the first box covers, 0.4 where only the second does.
  EXPECT_FLOAT_EQ(s.At(120, 200, "detection_max_score"), 0.9f);
  EXPECT_FLOAT_EQ(s.At(135, 200, "detection_max_score"), 0.9f);
  EXPECT_FLOAT_EQ(s.At(150, 200, "detection_max_score"), 0.4f);
  EXPECT_EQ(s.At(300, 200, "detection_max_score"), 0.0f);

  // Every label disc equals the brute-force share over the labels geolift render gives, at pixels
  // on the edges of the buildings, the horizon and the image border.
  RunOk(db_,
        {"render", "--image", "north", "--out", (dir_ / "render").string(), "--outputs", "labels"});
  const std::vector<uint8_t> labels = [&] {
    const NpyArray a = ReadNpy(dir_ / "render" / "labels.npy");
    const auto v = a.Values<uint8_t>();
    return std::vector<uint8_t>(v.begin(), v.end());
  }();
  const std::map<std::string, int> ids = {
      {"building", 1}, {"plants", 2}, {"pavement", 3}, {"sky", 5}};
  int checked = 0;
  for (const auto& [u, v] : std::vector<std::pair<int, int>>{{220, 160},
                                                             {20, 155},
                                                             {420, 60},
                                                             {300, 250},
                                                             {0, 0},
                                                             {639, 479},
                                                             {400, 265},
                                                             {5, 240}}) {
    for (int r = 0; r < 4; ++r) {
      const double deg = std::vector<double>{0, 1, 3, 5}[r];
      const double r_px = 500 * std::tan(deg * M_PI / 180);
      for (const auto& [name, id] : ids) {
        const std::string channel = fmt::format("label_{}_r{}", name, static_cast<int>(deg));
        EXPECT_FLOAT_EQ(s.At(u, v, channel), BruteForceShare(labels, u, v, r_px, id))
            << channel << " at " << u << "," << v;
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 8 * 4 * 4);
}

TEST_F(SegContextDb, BatchOutputEqualsTheSingleImageCommand) {
  RunOk(db_, {"seg-context", "--image", "north", "--out", (dir_ / "one").string()});
  const nlohmann::json report =
      Json(RunGeolift(db_, {"context", "--all", "--out", (dir_ / "ctx").string(), "--outputs",
                            "labels,seg_features", "--json"}));
  EXPECT_EQ(report["rendered"], 1);
  const fs::path d = dir_ / "ctx" / "north";
  const nlohmann::json context = nlohmann::json::parse(std::ifstream(d / "context.json"));
  EXPECT_EQ(context["files"],
            nlohmann::json({"labels.npy", "labels.json", "seg_features.npy", "seg_features.json"}));
  EXPECT_FALSE(fs::exists(d / "depth.npy"));  // only what --outputs names
  const NpyArray batch = ReadNpy(d / "seg_features.npy");
  const NpyArray one = ReadNpy(dir_ / "one" / "seg_features.npy");
  EXPECT_EQ(batch.dtype, NpyDtype::kFloat16);
  EXPECT_EQ(batch.shape, (std::vector<size_t>{kH, kW, 37}));
  EXPECT_EQ(batch.bytes, one.bytes);
  // A second run finds the folder complete; --detections without seg_features is refused.
  EXPECT_EQ(Json(RunGeolift(db_, {"context", "--all", "--out", (dir_ / "ctx").string(), "--outputs",
                                  "labels,seg_features", "--json"}))["skipped"],
            1);
  const CliResult bad = RunGeolift(db_, {"context", "--all", "--out", (dir_ / "x").string(),
                                         "--detections", (dir_ / "dets.json").string()});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("add it to --outputs"), std::string::npos) << bad.err;
  // With detections, the batch's stack has the detection channel.
  RunOk(db_, {"context", "--all", "--out", (dir_ / "ctx2").string(), "--outputs", "seg_features",
              "--detections", (dir_ / "dets.json").string()});
  EXPECT_EQ(ReadNpy(dir_ / "ctx2" / "north" / "seg_features.npy").shape[2], 38u);
}

TEST_F(SegContextDb, UnknownImagesAndBadDetectionsAreRefused) {
  const std::string out = (dir_ / "seg").string();
  const CliResult unknown = RunGeolift(db_, {"seg-context", "--image", "south", "--out", out});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_NE(unknown.err.find("no posed image named 'south'"), std::string::npos) << unknown.err;
  std::ofstream(dir_ / "broken.json") << R"({"images": [{"image": "north", "detections": [)";
  const CliResult broken = RunGeolift(db_, {"seg-context", "--image", "north", "--out", out,
                                            "--detections", (dir_ / "broken.json").string()});
  EXPECT_EQ(broken.exit_code, 1);
  EXPECT_NE(broken.err.find("broken.json: not valid JSON"), std::string::npos) << broken.err;
  std::ofstream(dir_ / "inverted.json")
      << R"({"images": [{"image": "north", "detections": [{"box": [50, 10, 20, 40], "score": 1}]}]})";
  const CliResult inverted = RunGeolift(db_, {"seg-context", "--image", "north", "--out", out,
                                              "--detections", (dir_ / "inverted.json").string()});
  EXPECT_EQ(inverted.exit_code, 1);
  EXPECT_NE(inverted.err.find("detection 0: the box [50, 10, 20, 40] is empty or inverted"),
            std::string::npos)
      << inverted.err;
  const CliResult dtype =
      RunGeolift(db_, {"seg-context", "--image", "north", "--out", out, "--dtype", "float64"});
  EXPECT_EQ(dtype.exit_code, 2);
  EXPECT_FALSE(fs::exists(dir_ / "seg" / "seg_features.npy"));
  // An image the file does not list: a warning and a channel of zeros.
  std::ofstream(dir_ / "other.json") << R"({"images": [{"image": "other", "detections": []}]})";
  const CliResult other = RunGeolift(db_, {"seg-context", "--image", "north", "--out", out,
                                           "--detections", (dir_ / "other.json").string()});
  EXPECT_EQ(other.exit_code, 0) << other.err;
  EXPECT_NE(other.err.find("lists no detections for north"), std::string::npos) << other.err;
}

}  // namespace
}  // namespace geolift
