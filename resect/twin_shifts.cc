#include "resect/twin_shifts.h"

#include <array>
#include <cmath>
#include <map>
#include <set>

#include "core/error.h"

namespace geolift::resect {

void TwinShiftOptions::Check() const {
  if (max_alternatives < 1 || max_alternatives > 32)
    FailUsage("the twin alternatives per point must number 1..32");
  if (!(max_distance > 0)) FailUsage("the twin descriptor distance must be positive");
  if (!(min_shift_m > 0)) FailUsage("the smallest twin shift must be positive");
  if (!(max_rise_m >= 0)) FailUsage("the twin shifts' rise must be 0 or more metres");
  if (!(shift_tolerance_m > 0)) FailUsage("the twin shift tolerance must be positive");
  if (min_support < 4) FailUsage("a twin shift needs the support of at least 4 point pairs");
  if (max_shifts < 0 || max_shifts > 64) FailUsage("the twin shifts must number 0..64");
}

namespace {

// A pair of points with near descriptors, and the offset from the first to the second.
struct Pair {
  int from = 0;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
};

using Voxel = std::array<int64_t, 3>;

Voxel VoxelOf(const Eigen::Vector3d& offset, double size_m) {
  return {static_cast<int64_t>(std::floor(offset.x() / size_m)),
          static_cast<int64_t>(std::floor(offset.y() / size_m)),
          static_cast<int64_t>(std::floor(offset.z() / size_m))};
}

// Each pair once, its offset pointing east (or north, or up).
Eigen::Vector3d Canonical(const Eigen::Vector3d& d) {
  const bool flip = d.x() < 0 || (d.x() == 0 && (d.y() < 0 || (d.y() == 0 && d.z() < 0)));
  return flip ? Eigen::Vector3d(-d) : d;
}

std::vector<Pair> NearPairs(const std::vector<Eigen::Vector3d>& points,
                            const std::vector<uint8_t>& descriptors, const DescriptorIndex& index,
                            const TwinShiftOptions& options) {
  const auto nearest =
      index.Nearest(descriptors, options.max_alternatives + 1, options.max_distance);
  std::vector<Pair> pairs;
  for (size_t p = 0; p < nearest.size(); ++p) {
    for (const DescriptorMatch& m : nearest[p]) {
      if (static_cast<size_t>(m.point) <= p) continue;  // each pair once, from its lower index
      const Eigen::Vector3d offset = points[m.point] - points[p];
      if (offset.norm() >= options.min_shift_m && std::abs(offset.z()) <= options.max_rise_m)
        pairs.push_back({static_cast<int>(p), Canonical(offset)});
    }
  }
  return pairs;
}

// The pairs not yet taken within the tolerance of `centre`.
std::vector<int> Gather(const std::vector<Pair>& pairs,
                        const std::map<Voxel, std::vector<int>>& voxels,
                        const std::vector<bool>& used, const Eigen::Vector3d& centre,
                        double tolerance_m) {
  std::vector<int> near;
  const Voxel v = VoxelOf(centre, tolerance_m);
  for (int64_t dx = -1; dx <= 1; ++dx) {
    for (int64_t dy = -1; dy <= 1; ++dy) {
      for (int64_t dz = -1; dz <= 1; ++dz) {
        const auto it = voxels.find({v[0] + dx, v[1] + dy, v[2] + dz});
        if (it == voxels.end()) continue;
        for (int a : it->second)
          if (!used[a] && (pairs[a].offset - centre).norm() <= tolerance_m) near.push_back(a);
      }
    }
  }
  return near;
}

}  // namespace

std::vector<Eigen::Vector3d> RepeatOffsets(const std::vector<Eigen::Vector3d>& points,
                                           const std::vector<uint8_t>& descriptors,
                                           const DescriptorIndex& index,
                                           const TwinShiftOptions& options) {
  options.Check();
  if (descriptors.size() != points.size() * kSiftDims)
    Fail("repeat offsets: {} points but {} descriptor bytes", points.size(), descriptors.size());
  const std::vector<Pair> pairs = NearPairs(points, descriptors, index, options);
  std::map<Voxel, std::vector<int>> voxels;
  for (size_t a = 0; a < pairs.size(); ++a)
    voxels[VoxelOf(pairs[a].offset, options.shift_tolerance_m)].push_back(static_cast<int>(a));
  std::vector<bool> used(pairs.size(), false);
  std::vector<Eigen::Vector3d> offsets;
  while (static_cast<int>(offsets.size()) < options.max_shifts) {
    // The fullest voxel of pairs not yet taken seeds the next offset.
    const std::vector<int>* fullest = nullptr;
    size_t most = 0;
    for (const auto& [voxel, members] : voxels) {
      size_t free = 0;
      for (int a : members) free += !used[a];
      if (free > most) most = free, fullest = &members;
    }
    if (!fullest || static_cast<int>(most) < options.min_support) break;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (int a : *fullest) centre += used[a] ? Eigen::Vector3d::Zero() : pairs[a].offset;
    centre /= static_cast<double>(most);
    const std::vector<int> support = Gather(pairs, voxels, used, centre, options.shift_tolerance_m);
    for (int a : *fullest) used[a] = true;
    std::set<int> distinct;  // points of the first twin, each counted once
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int a : support) {
      used[a] = true;
      distinct.insert(pairs[a].from);
      sum += pairs[a].offset;
    }
    if (static_cast<int>(distinct.size()) < options.min_support) continue;
    offsets.push_back(sum / static_cast<double>(support.size()));
  }
  return offsets;
}

}  // namespace geolift::resect
