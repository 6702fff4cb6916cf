#include "resect/descriptor_match.h"

#include <gtest/gtest.h>

#include <random>

#include "core/error.h"

namespace geolift::resect {
namespace {

std::vector<uint8_t> RandomDescriptors(int n, std::mt19937& rng) {
  std::vector<float> sift(kSiftDims);
  std::vector<uint8_t> out(static_cast<size_t>(n) * kSiftDims);
  std::exponential_distribution<float> e(0.05f);  // SIFT's bins: many small, a few large
  for (int i = 0; i < n; ++i) {
    for (float& v : sift) v = e(rng);
    ToRootSiftBytes(sift.data(), out.data() + static_cast<size_t>(i) * kSiftDims);
  }
  return out;
}

TEST(DescriptorMatch, RootSiftIsColmapsBytes) {
  std::vector<float> sift(kSiftDims, 3.0f);  // flat: every root is sqrt(1/128)
  std::vector<uint8_t> out(kSiftDims);
  ToRootSiftBytes(sift.data(), out.data());
  EXPECT_EQ(out[0], 45);  // round(512 * 0.0884)
  EXPECT_EQ(out[127], 45);
  std::fill(sift.begin(), sift.end(), 0.0f);
  sift[5] = 7;  // one bin: root 1, clamped to 255
  ToRootSiftBytes(sift.data(), out.data());
  EXPECT_EQ(out[5], 255);
  EXPECT_EQ(out[6], 0);
}

TEST(DescriptorMatch, NoisyCopiesFindTheirPointsAndStrangersAreRefused) {
  std::mt19937 rng(11);
  const std::vector<uint8_t> points = RandomDescriptors(2000, rng);
  const DescriptorIndex index(points);
  ASSERT_EQ(index.Size(), 2000u);
  // 200 copies of points 0, 10, 20, ... with +-6 noise per byte, then 200 unrelated descriptors.
  std::vector<uint8_t> query;
  std::uniform_int_distribution<int> jitter(-6, 6);
  for (int i = 0; i < 200; ++i) {
    for (int d = 0; d < kSiftDims; ++d) {
      const int v = points[static_cast<size_t>(10 * i) * kSiftDims + d] + jitter(rng);
      query.push_back(static_cast<uint8_t>(std::clamp(v, 0, 255)));
    }
  }
  const std::vector<uint8_t> strangers = RandomDescriptors(200, rng);
  query.insert(query.end(), strangers.begin(), strangers.end());
  int right = 0, wrong = 0, strangers_matched = 0;
  for (const DescriptorMatch& m : index.Match(query)) {
    if (m.query >= 200)
      ++strangers_matched;
    else
      (m.point == 10 * m.query ? right : wrong)++;
  }
  EXPECT_GE(right, 190);
  EXPECT_EQ(wrong, 0);
  EXPECT_LE(strangers_matched, 20);  // the ratio test refuses most descriptors with no true match
}

// Points 0-1 are twins (one descriptor, as one feature on two identical facades), 2-6 a feature
// repeated five times, the rest unrelated: a copy of a twin matches both twins, nearest first; a
// five-fold repeat is more than max_repeats and refused; max_repeats 1 is the plain ratio test.
TEST(DescriptorMatch, RepeatedFeaturesMatchEachTwinUpToMaxRepeats) {
  std::mt19937 rng(12);
  std::vector<uint8_t> points = RandomDescriptors(500, rng);
  auto copy = [&](int from, int to) {
    std::copy_n(points.begin() + from * kSiftDims, kSiftDims, points.begin() + to * kSiftDims);
  };
  copy(0, 1);
  for (int i = 3; i <= 6; ++i) copy(2, i);
  std::uniform_int_distribution<int> jitter(-4, 4);
  std::vector<uint8_t> query;
  for (int p : {0, 2, 100}) {
    for (int d = 0; d < kSiftDims; ++d)
      query.push_back(static_cast<uint8_t>(
          std::clamp(points[static_cast<size_t>(p) * kSiftDims + d] + jitter(rng), 0, 255)));
  }
  const std::vector<DescriptorMatch> m = DescriptorIndex(points).Match(query);
  std::vector<std::pair<int, int>> got;
  for (const auto& x : m) got.emplace_back(x.query, x.point);
  std::sort(got.begin(), got.end());
  EXPECT_EQ(got, (std::vector<std::pair<int, int>>{{0, 0}, {0, 1}, {2, 100}}));
  MatchOptions plain;
  plain.max_repeats = 1;
  const std::vector<DescriptorMatch> p = DescriptorIndex(points, plain).Match(query);
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0].point, 100);
  MatchOptions five;
  five.max_repeats = 5;
  EXPECT_EQ(DescriptorIndex(points, five).Match(query).size(), 8u);  // 2 + 5 + 1
  MatchOptions bad;
  bad.max_repeats = 0;
  EXPECT_THROW(DescriptorIndex(points, bad), UsageError);
}

TEST(DescriptorMatch, BadSizesAreRefused) {
  EXPECT_THROW(DescriptorIndex(std::vector<uint8_t>(100)), Error);
  const DescriptorIndex one(std::vector<uint8_t>(kSiftDims, 1));
  EXPECT_TRUE(one.Match(std::vector<uint8_t>(kSiftDims, 1)).empty()) << "no second neighbour";
  EXPECT_THROW(one.Match(std::vector<uint8_t>(5)), Error);
  MatchOptions o;
  o.ratio = 1.5;
  EXPECT_THROW(o.Check(), UsageError);
}

}  // namespace
}  // namespace geolift::resect
