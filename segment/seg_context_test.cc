#include "segment/seg_context.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <numbers>

#include "core/error.h"
#include "core/float16.h"
#include "segment/depth_hog.h"
#include "segment/disc_histograms.h"
#include "segment/test_images.h"

namespace geolift::segment {
namespace {

using testing::Pinhole;

// The left half a building wall (label 1, normal east) 10 m away, the right half pavement
// (label 3, normal up) 20 m away.
query::ContextMaps WallAndGround(int width, int height) {
  query::ContextMaps m;
  m.Allocate(width, height, true, false, true, true, false);
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const size_t i = static_cast<size_t>(v) * width + u;
      const bool wall = u < width / 2;
      m.labels[i] = wall ? 1 : 3;
      m.depth_m[i] = wall ? 10.0f : 20.0f;
      m.normals_map[3 * i + 0] = wall ? 1.0f : 0.0f;
      m.normals_map[3 * i + 2] = wall ? 0.0f : 1.0f;
    }
  return m;
}

size_t Channel(const SegStack& s, const std::string& name) {
  const auto it = std::find(s.names.begin(), s.names.end(), name);
  EXPECT_NE(it, s.names.end()) << name;
  return static_cast<size_t>(it - s.names.begin());
}

float At(const SegStack& s, int u, int v, const std::string& name) {
  return s.data[(static_cast<size_t>(v) * s.width + u) * s.channels + Channel(s, name)];
}

TEST(SegContext, DiscRadiusFollowsTheFocalLength) {
  EXPECT_NEAR(DiscRadiusPx(Pinhole(100, 80, 1000), 5), 1000 * std::tan(5 * std::numbers::pi / 180),
              1e-9);
  EXPECT_EQ(DiscRadiusPx(Pinhole(100, 80, 1000), 0), 0);
  Camera c = Pinhole(100, 80, 1000);
  c.params = {400, 900, 50, 40};  // non-square pixels: the geometric mean, 600
  EXPECT_NEAR(DiscRadiusPx(c, 1), 600 * std::tan(std::numbers::pi / 180), 1e-9);
}

TEST(SegContext, LegendNamesSixteenLabelTwelveNormalNineHogChannels) {
  const std::vector<std::string> names = SegContextLegend({}, true);
  ASSERT_EQ(names.size(), 16u + 12u + 9u + 1u);
  EXPECT_EQ(names[0], "label_building_r0");
  EXPECT_EQ(names[3], "label_sky_r0");
  EXPECT_EQ(names[15], "label_sky_r5");
  EXPECT_EQ(names[16], "normal_up_r0");
  EXPECT_EQ(names[27], "normal_vertical_r5");
  EXPECT_EQ(names[28], "hog_depth_b0");
  EXPECT_EQ(names[37], "detection_max_score");
  EXPECT_EQ(SegContextLegend({}, false).size(), 37u);
}

TEST(SegContext, NormalClassesOfWallGroundCeilingAndRoof) {
  const double s = std::sqrt(0.5);
  const std::vector<float> normals = {1,        0, 0,        0, 0, 1, 0,    0, -1,
                                      float(s), 0, float(s), 0, 0, 0, 0.9f, 0, 0.43589f};
  // wall, ground, ceiling, a 45-degree roof (none), nothing hit (none), 25.8 degrees from
  // vertical (a wall within 30 degrees).
  EXPECT_EQ(NormalClasses(normals, 30), (std::vector<uint8_t>{2, 0, 1, kUntracked, kUntracked, 2}));
}

TEST(SegContext, WallAndGroundStackHasTheDiscFractions) {
  // f = 100 px: 1 degree is 1.745 px (R 1), 3 degrees 5.24 px, 5 degrees 8.75 px.
  const int W = 40, H = 30;
  const query::ContextMaps maps = WallAndGround(W, H);
  const SegStack s = ComputeSegContext(maps, Pinhole(W, H, 100), nullptr);
  ASSERT_EQ(s.channels, 37);
  // Radius 0: the pixel's own label and normal class.
  EXPECT_EQ(At(s, 3, 5, "label_building_r0"), 1.0f);
  EXPECT_EQ(At(s, 3, 5, "label_pavement_r0"), 0.0f);
  EXPECT_EQ(At(s, 30, 5, "label_pavement_r0"), 1.0f);
  EXPECT_EQ(At(s, 3, 5, "normal_vertical_r0"), 1.0f);
  EXPECT_EQ(At(s, 30, 5, "normal_up_r0"), 1.0f);
  EXPECT_EQ(At(s, 30, 5, "normal_down_r0"), 0.0f);
  // Radius 1 degree = 1.745 px (R^2 = 3.05 >= 1 + 1): the whole 3 x 3 block, 9 pixels. At
  // (19, 15), the last wall column, its right column (3 pixels) is ground.
  EXPECT_FLOAT_EQ(At(s, 19, 15, "label_building_r1"), 6.0f / 9.0f);
  EXPECT_FLOAT_EQ(At(s, 19, 15, "label_pavement_r1"), 3.0f / 9.0f);
  EXPECT_FLOAT_EQ(At(s, 19, 15, "normal_up_r1"), 3.0f / 9.0f);
  EXPECT_FLOAT_EQ(At(s, 19, 15, "normal_vertical_r1"), 6.0f / 9.0f);
  // Radius 3 degrees = 5.241 px (R^2 = 27.47): half widths 5, 5, 4, 4, 3, 1 (dy 0 .. 5), so 11 +
  // 2 * (11 + 9 + 9 + 7 + 3) = 89 pixels; at (20, 15), the first ground column, those left of it
  // (dx <= -1) are 5 + 2 * (5 + 4 + 4 + 3 + 1) = 39.
  EXPECT_FLOAT_EQ(At(s, 20, 15, "label_building_r3"), 39.0f / 89.0f);
  EXPECT_FLOAT_EQ(At(s, 20, 15, "label_pavement_r3"), 50.0f / 89.0f);
  EXPECT_EQ(At(s, 20, 15, "label_sky_r3"), 0.0f);
  EXPECT_EQ(At(s, 20, 15, "label_plants_r5"), 0.0f);
}

TEST(SegContext, SkyAndUnknownCountInTheTotalOnly) {
  query::ContextMaps maps = WallAndGround(10, 10);
  for (size_t i = 0; i < 10; ++i) maps.labels[i] = 4;  // the first row water: no channel
  maps.labels[55] = 5;                                 // one sky pixel
  const SegStack s = ComputeSegContext(maps, Pinhole(10, 10, 60), nullptr);  // 1 deg = 1.05 px
  // (5, 1): the disc of 5 pixels (a cross) holds the water pixel above, the wall pixel left of it
  // and 3 pavement ones.
  EXPECT_FLOAT_EQ(At(s, 5, 1, "label_pavement_r1"), 3.0f / 5.0f);
  EXPECT_FLOAT_EQ(At(s, 5, 1, "label_building_r1"), 1.0f / 5.0f);
  EXPECT_FLOAT_EQ(At(s, 5, 6, "label_sky_r1"), 1.0f / 5.0f);
  EXPECT_FLOAT_EQ(At(s, 5, 5, "label_sky_r0"), 1.0f);
}

TEST(SegContext, HogOfADepthRampPointsAlongTheRamp) {
  // depth = 0.5 u m: gradient 0.5 m/px along u everywhere (one-sided at the border too), so each
  // full 8 x 8 cell holds 64 * 0.5 = 32 in bin 0 (0 degrees). An inner cell is divided by 1 + the
  // norm of its 3 x 3 neighbourhood, sqrt(9 * 32^2) = 96; a corner cell by 1 + sqrt(4 * 32^2).
  const int W = 48, H = 32;
  std::vector<float> ramp(W * H), vertical(W * H);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) ramp[v * W + u] = 0.5f * u, vertical[v * W + u] = 2.0f * v;
  int cx = 0, cy = 0;
  const std::vector<float> cells = DepthHogCells(ramp, W, H, {}, &cx, &cy);
  ASSERT_EQ(cx, 6);
  ASSERT_EQ(cy, 4);
  const size_t inner = (1 * 6 + 2) * kHogBins;
  EXPECT_FLOAT_EQ(cells[inner], 32.0f / 97.0f);
  for (int k = 1; k < kHogBins; ++k) EXPECT_EQ(cells[inner + k], 0.0f);
  EXPECT_FLOAT_EQ(cells[0], 32.0f / 65.0f);
  // A ramp along v, 2 m/px: 90 degrees, halfway between the bins at 80 and 100 degrees, 64 in
  // each; the 3 x 3 norm is sqrt(9 * 2 * 64^2).
  const std::vector<float> up = DepthHogCells(vertical, W, H, {}, &cx, &cy);
  EXPECT_NEAR(up[inner + 4], up[inner + 5], 1e-6);  // 90 / 20 = 4.5 up to float rounding
  EXPECT_FLOAT_EQ(up[inner + 4] + up[inner + 5],
                  static_cast<float>(128.0 / (1 + 3 * 64 * std::sqrt(2.0))));
  EXPECT_EQ(up[inner + 0], 0.0f);
  // Per pixel: every pixel carries its cell's bins.
  std::vector<float> per_pixel(static_cast<size_t>(W) * H * kHogBins);
  DepthHog(ramp, W, H, {}, per_pixel.data(), kHogBins, 0);
  EXPECT_EQ(per_pixel[(static_cast<size_t>(13) * W + 17) * kHogBins], cells[inner]);
  // A fronto-parallel wall has no depth gradient: all zero.
  const std::vector<float> flat =
      DepthHogCells(std::vector<float>(W * H, 7.0f), W, H, {}, &cx, &cy);
  for (float f : flat) EXPECT_EQ(f, 0.0f);
}

TEST(SegContext, MaxScoreOfOverlappingBoxes) {
  // Boxes [2, 2, 6, 6] scored 0.5 and [4, 4, 8, 8] scored 0.8: pixel (u, v) is covered when its
  // centre (u + 0.5, v + 0.5) lies in the box, so the first covers pixels 2..5, the second 4..7.
  const std::vector<Detection> dets = {
      {{2, 2, 6, 6}, 0.5, 0}, {{4, 4, 8, 8}, 0.8, 1}, {{0, 9, 3, 10}, -2.0, -1}};
  std::vector<float> out(10 * 10, -1);
  DetectionMaxScore(dets, 10, 10, out.data(), 1, 0);
  auto at = [&](int u, int v) { return out[v * 10 + u]; };
  EXPECT_EQ(at(1, 1), 0.0f);
  EXPECT_EQ(at(2, 2), 0.5f);
  EXPECT_EQ(at(3, 5), 0.5f);
  EXPECT_EQ(at(4, 4), 0.8f);
  EXPECT_EQ(at(5, 5), 0.8f);
  EXPECT_EQ(at(7, 7), 0.8f);
  EXPECT_EQ(at(8, 8), 0.0f);
  EXPECT_EQ(at(6, 3), 0.0f);
  EXPECT_EQ(at(1, 9), 0.0f);  // a negative score reads as 0
  // Boxes beyond the image are cut by it.
  DetectionMaxScore({{{-50, -50, 1, 100}, 3.0, -1}}, 10, 10, out.data(), 1, 0);
  EXPECT_EQ(at(0, 9), 3.0f);
  EXPECT_EQ(at(1, 9), 0.0f);
}

TEST(SegContext, StacksRoundTripAsFloat16AndFloat32) {
  const query::ContextMaps maps = WallAndGround(12, 8);
  const std::vector<Detection> dets = {{{0, 0, 4, 4}, 0.3, -1}};
  const SegStack s = ComputeSegContext(maps, Pinhole(12, 8, 50), &dets);
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / "geolift_seg_context_test";
  for (NpyDtype dtype : {NpyDtype::kFloat16, NpyDtype::kFloat32}) {
    std::filesystem::remove_all(dir);
    EXPECT_EQ(WriteSegStack(dir, s, dtype, {{"image", "x.jpg"}}),
              (std::vector<std::string>{"seg_features.npy", "seg_features.json"}));
    const SegStack back = ReadSegStack(dir);
    EXPECT_EQ(back.names, s.names);
    ASSERT_EQ(back.data.size(), s.data.size());
    for (size_t i = 0; i < s.data.size(); ++i) {
      const float want =
          dtype == NpyDtype::kFloat16 ? HalfToFloat(FloatToHalf(s.data[i])) : s.data[i];
      ASSERT_EQ(back.data[i], want) << i;
    }
    EXPECT_EQ(ReadNpy(dir / "seg_features.npy").dtype, dtype);
  }
  std::filesystem::remove_all(dir);
}

TEST(SegContext, MissingMapsAndMismatchedCamerasAreRefused) {
  query::ContextMaps maps = WallAndGround(12, 8);
  EXPECT_THROW(ComputeSegContext(maps, Pinhole(13, 8, 50), nullptr), Error);
  maps.normals_map.clear();
  EXPECT_THROW(ComputeSegContext(maps, Pinhole(12, 8, 50), nullptr), Error);
  SegContextOptions bad;
  bad.radii_deg = {-1};
  EXPECT_THROW(bad.Check(), Error);
}

}  // namespace
}  // namespace geolift::segment
