// Matching a photo's SIFT descriptors to the reconstruction's points: RootSIFT (Arandjelovic and
// Zisserman: L1-normalised, square-rooted), stored as COLMAP stores it (uint8, 512 x RootSIFT,
// clamped), searched approximately with FLANN's randomised k-d trees, kept where the nearest point
// is clearly nearer than the second (Lowe's ratio test).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

namespace geolift::resect {

inline constexpr int kSiftDims = 128;

// One SIFT descriptor (OpenCV's float form, any positive scale) as COLMAP's uint8 RootSIFT.
void ToRootSiftBytes(const float* sift, uint8_t* out);

struct DescriptorMatch {
  int query = 0;       // index of the photo's descriptor
  int point = 0;       // index into the index's descriptors
  float distance = 0;  // L2, in RootSIFT x 512 units
};

struct MatchOptions {
  double ratio = 0.8;  // nearest / second nearest distance at most this
  int trees = 4;       // randomised k-d trees
  int checks = 64;     // leaves visited per query (more: slower, closer to exact)

  void Check() const;
};

// Descriptors (uint8 RootSIFT, kSiftDims each) in an approximate nearest-neighbour index. Built
// once and searched by many threads at once.
class DescriptorIndex {
 public:
  DescriptorIndex(const std::vector<uint8_t>& descriptors, const MatchOptions& options = {});
  ~DescriptorIndex();
  DescriptorIndex(DescriptorIndex&&) noexcept;
  DescriptorIndex& operator=(DescriptorIndex&&) noexcept;

  size_t Size() const;
  // Matches of `query` (uint8 RootSIFT rows) that pass the ratio test; with fewer than two
  // descriptors in the index there is no ratio and no match.
  std::vector<DescriptorMatch> Match(const std::vector<uint8_t>& query) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace geolift::resect
