// What the render benchmark's optimisations rely on (bench/render_bench.cc, RESULTS.md "Render and
// context"): a ContextMaps reused from frame to frame (as RenderContextBatch does) gives exactly
// what a fresh one gives; files written without fsync are the same bytes; and ContextComplete
// refuses a folder whose files were cut short (as after a power loss before they reached the disk).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "core/npy.h"
#include "query/context_output.h"
#include "query/raycaster.h"

namespace fs = std::filesystem;

namespace geolift::query {
namespace {

// A street: ground, two rows of boxes, a raised plaza; in the local frame.
SceneTriangles Street() {
  SceneTriangles scene;
  auto box = [&](Eigen::Vector3d lo, Eigen::Vector3d hi, int64_t id, uint8_t label) {
    std::vector<Eigen::Vector3d> v;
    for (int i = 0; i < 8; ++i)
      v.emplace_back(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
    scene.Add(v,
              {{0, 2, 1},
               {1, 2, 3},
               {4, 5, 6},
               {5, 7, 6},
               {0, 1, 4},
               {1, 5, 4},
               {2, 6, 3},
               {3, 6, 7},
               {0, 4, 2},
               {2, 4, 6},
               {1, 3, 5},
               {3, 7, 5}},
              id, label);
  };
  scene.Add({{-100, -100, 0}, {100, -100, 0}, {-100, 100, 0}, {100, 100, 0}},
            {{0, 1, 3}, {0, 3, 2}}, 1, 3);
  for (int k = 0; k < 8; ++k) {
    box({-12, 10.0 * k, 0}, {-6, 10.0 * k + 8, 8.0 + k}, 10 + k, 1);
    box({6, 10.0 * k + 3, 0}, {14, 10.0 * k + 9, 12.0 - k}, 20 + k, 1);
  }
  box({-3, 50, 0}, {3, 60, 0.5}, 40, 3);
  return scene;
}

template <typename T>
bool SameBits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

void ExpectSame(const ContextMaps& a, const ContextMaps& b) {
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  EXPECT_TRUE(SameBits(a.depth_m, b.depth_m));
  EXPECT_TRUE(SameBits(a.range_m, b.range_m));
  EXPECT_TRUE(SameBits(a.normals_map, b.normals_map));
  EXPECT_TRUE(SameBits(a.labels, b.labels));
  EXPECT_TRUE(SameBits(a.feature_ids, b.feature_ids));
}

TEST(RenderBench, ReusedMapsEqualFreshOnesForEveryApiAndOutputSet) {
  const RayScene scene(Street());
  Camera camera;
  camera.model = CameraModel::kPinhole;
  camera.width = 203;  // not a multiple of the tiles, blocks or packets
  camera.height = 97;
  camera.params = {150, 150, 101.5, 48.5};
  const PixelRays rays(camera);
  const Rigid3d a = CamFromWorldLookingAt({0, -5, 1.6}, {1, 40, 3}),
                b = CamFromWorldLookingAt({2, 30, 2.5}, {-20, 35, 4});
  for (RayApi api : {RayApi::kSingle, RayApi::kPacket16, RayApi::kStream}) {
    for (int tile : {1, 7, 16, 64}) {
      RenderOptions all;
      all.api = api;
      all.tile_px = tile;
      RenderOptions some = all;
      some.range = some.feature_ids = false;
      ContextMaps reused;
      // Stale content from another pose and another output set, then the frame of interest.
      scene.Render(rays, a, reused, some);
      scene.Render(rays, a, reused, all);
      scene.Render(rays, b, reused, all);
      ContextMaps fresh;
      const RenderStats stats = scene.Render(rays, b, fresh, all);
      ASSERT_GT(stats.hits, stats.rays / 2);
      ASSERT_LT(stats.hits, stats.rays);  // some sky too
      ExpectSame(reused, fresh);
      // A new ContextMaps holding garbage of the right size.
      ContextMaps garbage = fresh;
      std::mt19937 rng(7);
      for (float& x : garbage.depth_m) x = static_cast<float>(rng());
      for (float& x : garbage.normals_map) x = static_cast<float>(rng());
      for (uint8_t& x : garbage.labels) x = static_cast<uint8_t>(rng());
      for (int64_t& x : garbage.feature_ids) x = static_cast<int64_t>(rng());
      scene.Render(rays, b, garbage, all);
      ExpectSame(garbage, fresh);
      // Fewer outputs: the others are emptied.
      scene.Render(rays, a, reused, some);
      EXPECT_TRUE(reused.range_m.empty() && reused.feature_ids.empty());
      EXPECT_EQ(reused.depth_m.size(), rays.camera().width * size_t{97});
    }
  }
}

TEST(RenderBench, NpyWithoutSyncWritesTheSameBytes) {
  const fs::path dir = fs::temp_directory_path() / ("geolift_rb_npy_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::vector<float> values(1000);
  for (size_t i = 0; i < values.size(); ++i) values[i] = 0.5f * static_cast<float>(i);
  WriteNpy(dir / "a.npy", values, {10, 100}, true);
  WriteNpy(dir / "b.npy", values, {10, 100}, false);
  WriteNpz(dir / "a.npz", {{"x", NpyArrayView(values, {1000})}}, true, true);
  WriteNpz(dir / "b.npz", {{"x", NpyArrayView(values, {1000})}}, true, false);
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  EXPECT_EQ(bytes(dir / "a.npy"), bytes(dir / "b.npy"));
  EXPECT_EQ(ReadNpz(dir / "b.npz").at("x").AsFloat(), values);
  for (const auto& e : fs::directory_iterator(dir))  // no temporary files left
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  fs::remove_all(dir);
}

TEST(RenderBench, ContextCompleteRefusesFilesCutShort) {
  const fs::path dir = fs::temp_directory_path() / ("geolift_rb_ctx_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ContextMaps maps;
  maps.Allocate(40, 30);
  LabelLegend legend;
  legend.names = {{0, "unknown"}, {1, "building"}, {5, "sky"}};
  ContextWriteOptions write;
  write.outputs = OutputSelection::Parse("depth,normals,labels");
  write.sync_files = false;
  WriteContextFiles(dir, maps, legend, {{"name", "x"}}, write, "x");
  EXPECT_TRUE(ContextComplete(dir));
  // A data file emptied (its data never reached the disk).
  fs::resize_file(dir / "normals.npy", 0);
  EXPECT_FALSE(ContextComplete(dir));
  WriteContextFiles(dir, maps, legend, {{"name", "x"}}, write, "x");
  EXPECT_TRUE(ContextComplete(dir));
  // context.json itself emptied.
  fs::resize_file(dir / "context.json", 0);
  EXPECT_FALSE(ContextComplete(dir));
  // A context.json from before sizes were recorded still counts.
  { std::ofstream(dir / "context.json") << R"({"name": "x", "files": ["depth.npy"]})"; }
  EXPECT_TRUE(ContextComplete(dir));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace geolift::query
