// The model's repeat offsets on two identical facades 24 m apart, each with a grid of identical
// windows 3 m apart and 3.3 m floors: the twins' offset is found, the windows' and floors' are not.
#include "resect/twin_shifts.h"

#include <gtest/gtest.h>

#include <random>

#include "core/error.h"

namespace geolift::resect {
namespace {

TEST(TwinShifts, RepeatOffsetsAreTheTwinsNotTheWindows) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> byte(0, 80), jitter(-3, 3);
  auto random_descriptor = [&] {
    std::vector<uint8_t> d(kSiftDims);
    for (auto& b : d) b = static_cast<uint8_t>(byte(rng));
    return d;
  };
  const std::vector<uint8_t> window = random_descriptor();
  std::vector<std::vector<uint8_t>> unique;
  std::vector<Eigen::Vector3d> unique_at;
  for (int i = 0; i < 40; ++i) {
    unique.push_back(random_descriptor());
    unique_at.emplace_back(0.37 * i, 0, 0.5 + 0.2 * (i % 7));
  }
  std::vector<Eigen::Vector3d> points;
  std::vector<uint8_t> descriptors;
  auto add = [&](const Eigen::Vector3d& x, const std::vector<uint8_t>& d) {
    points.push_back(x);
    for (uint8_t b : d)
      descriptors.push_back(static_cast<uint8_t>(std::clamp(b + jitter(rng), 0, 255)));
  };
  for (const double facade_x : {0.0, 24.0}) {
    for (int column = 0; column < 5; ++column)
      for (int floor = 0; floor < 3; ++floor)
        add({facade_x + 1 + 3.0 * column, 0, 1 + 3.3 * floor}, window);
    for (size_t i = 0; i < unique.size(); ++i)
      add(unique_at[i] + Eigen::Vector3d(facade_x, 0, 0), unique[i]);
  }
  const DescriptorIndex index(descriptors);
  const std::vector<Eigen::Vector3d> offsets = RepeatOffsets(points, descriptors, index);
  ASSERT_FALSE(offsets.empty());
  EXPECT_LT((offsets[0] - Eigen::Vector3d(24, 0, 0)).norm(), 0.05) << offsets[0].transpose();
  for (const Eigen::Vector3d& d : offsets) {
    EXPECT_GE(d.norm(), 10.0) << d.transpose();
    EXPECT_LE(std::abs(d.z()), 1.0) << d.transpose();
  }

  TwinShiftOptions bad;
  bad.min_support = 2;
  EXPECT_THROW(RepeatOffsets(points, descriptors, index, bad), UsageError);
  EXPECT_THROW(RepeatOffsets(points, {1, 2, 3}, index), Error);
}

}  // namespace
}  // namespace geolift::resect
