#include "segment/disc_histograms.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace geolift::segment {
namespace {

// Fractions by brute force: every offset of the disc, each pixel inside the image counted.
std::vector<float> BruteForce(const ClassMap& m, double radius_px, int u, int v) {
  std::vector<int> count(static_cast<size_t>(m.classes), 0);
  int total = 0;
  const int R = static_cast<int>(std::ceil(radius_px));
  for (int dy = -R; dy <= R; ++dy)
    for (int dx = -R; dx <= R; ++dx) {
      if (double(dx) * dx + double(dy) * dy > radius_px * radius_px) continue;
      const int x = u + dx, y = v + dy;
      if (x < 0 || y < 0 || x >= m.width || y >= m.height) continue;
      ++total;
      const uint8_t id = m.ids[static_cast<size_t>(y) * m.width + x];
      if (id < m.classes) ++count[id];
    }
  std::vector<float> out;
  for (int c : count) out.push_back(static_cast<float>(c) / static_cast<float>(total));
  return out;
}

// Left half class 0 (building), right half class 1 (sky).
ClassMap Halves(int width, int height) {
  ClassMap m{width, height, 2, std::vector<uint8_t>(static_cast<size_t>(width) * height)};
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u)
      m.ids[static_cast<size_t>(v) * width + u] = u < width / 2 ? 0 : 1;
  return m;
}

std::vector<float> Fractions(const ClassMap& m, double radius_px) {
  std::vector<float> out(static_cast<size_t>(m.width) * m.height * m.classes, -1.0f);
  DiscClassFractions(m, radius_px, out.data(), m.classes, 0, 2);
  return out;
}

TEST(DiscHistograms, HalfWidthsAreTheDigitalDisc) {
  EXPECT_EQ(DiscHalfWidths(0), (std::vector<int>{0}));
  // R = 3: dy 0 -> 3, dy 1 -> 2 (1 + 4 <= 9 < 1 + 9), dy 2 -> 2 (4 + 4 <= 9), dy 3 -> 0.
  EXPECT_EQ(DiscHalfWidths(3), (std::vector<int>{3, 2, 2, 0}));
  EXPECT_EQ(DiscHalfWidths(2.5), (std::vector<int>{2, 2, 1}));
  // 5^2 = 3^2 + 4^2: the point (4, 3) lies on the circle and belongs to the disc.
  EXPECT_EQ(DiscHalfWidths(5)[3], 4);
}

TEST(DiscHistograms, DiscAcrossAnEdgeHasItsAreaFractions) {
  const ClassMap m = Halves(40, 30);
  const std::vector<float> out = Fractions(m, 3);
  // Pixel (19, 15), the last building column: the R = 3 disc has 7 + 2 * 5 + 2 * 5 + 2 * 1 = 29
  // pixels; those right of it (dx >= 1) are 3 (dy 0) + 2 * 2 (dy +-1) + 2 * 2 (dy +-2) = 11.
  const size_t i = (15 * 40 + 19) * 2;
  EXPECT_FLOAT_EQ(out[i], 18.0f / 29.0f);
  EXPECT_FLOAT_EQ(out[i + 1], 11.0f / 29.0f);
  // Pixel (0, 0): the quarter disc inside the image, 4 + 3 + 3 + 1 = 11 pixels, all building.
  EXPECT_FLOAT_EQ(out[0], 1.0f);
  EXPECT_FLOAT_EQ(out[1], 0.0f);
  // Far from the edge: one class alone.
  EXPECT_FLOAT_EQ(out[(15 * 40 + 5) * 2], 1.0f);
  EXPECT_FLOAT_EQ(out[(15 * 40 + 30) * 2 + 1], 1.0f);
}

TEST(DiscHistograms, RadiusZeroIsThePixelsOwnClass) {
  ClassMap m{7, 5, 3, {}};
  std::mt19937 rng(3);
  for (int i = 0; i < 35; ++i) m.ids.push_back(static_cast<uint8_t>(rng() % 4));  // 3: untracked
  const std::vector<float> out = Fractions(m, 0);
  for (size_t p = 0; p < 35; ++p)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(out[p * 3 + k], m.ids[p] == k ? 1.0f : 0.0f) << p;
}

TEST(DiscHistograms, EqualsBruteForceOnRandomMaps) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 6; ++trial) {
    const int width = 13 + trial * 7, height = 9 + trial * 3, classes = 1 + trial % 4;
    ClassMap m{width, height, classes, {}};
    // Runs of random length, so that rows hold both long runs and single pixels; 250 is untracked.
    while (m.ids.size() < static_cast<size_t>(width) * height) {
      const uint8_t id = rng() % 5 == 0 ? 250 : static_cast<uint8_t>(rng() % classes);
      const size_t run = 1 + rng() % 6;
      for (size_t k = 0; k < run && m.ids.size() < static_cast<size_t>(width) * height; ++k)
        m.ids.push_back(id);
    }
    for (double radius : {0.0, 1.0, 1.5, 2.9, 4.0, 7.3, 25.0}) {
      const std::vector<float> out = Fractions(m, radius);
      for (int v = 0; v < height; ++v)
        for (int u = 0; u < width; ++u) {
          const std::vector<float> want = BruteForce(m, radius, u, v);
          for (int k = 0; k < classes; ++k)
            ASSERT_FLOAT_EQ(out[(static_cast<size_t>(v) * width + u) * classes + k], want[k])
                << "trial " << trial << " radius " << radius << " pixel " << u << "," << v
                << " class " << k;
        }
    }
  }
}

TEST(DiscHistograms, WritesOnlyItsChannels) {
  const ClassMap m = Halves(6, 4);
  std::vector<float> out(6 * 4 * 5, -7.0f);
  DiscClassFractions(m, 1, out.data(), 5, 2, 1);
  for (size_t p = 0; p < 24; ++p) {
    EXPECT_EQ(out[p * 5 + 0], -7.0f);
    EXPECT_EQ(out[p * 5 + 1], -7.0f);
    EXPECT_EQ(out[p * 5 + 4], -7.0f);
    EXPECT_FLOAT_EQ(out[p * 5 + 2] + out[p * 5 + 3], 1.0f);
  }
}

TEST(DiscHistograms, BadInputIsRefused) {
  ClassMap m = Halves(6, 4);
  std::vector<float> out(6 * 4 * 2);
  EXPECT_THROW(DiscClassFractions(m, -1, out.data(), 2, 0), std::exception);
  EXPECT_THROW(DiscClassFractions(m, NAN, out.data(), 2, 0), std::exception);
  m.ids.pop_back();
  EXPECT_THROW(DiscClassFractions(m, 1, out.data(), 2, 0), std::exception);
}

}  // namespace
}  // namespace geolift::segment
