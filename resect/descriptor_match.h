// Matching a photo's SIFT descriptors to the reconstruction's points: RootSIFT (Arandjelovic and
// Zisserman: L1-normalised, square-rooted), stored as COLMAP stores it (uint8, 512 x RootSIFT,
// clamped), searched approximately with FLANN's randomised k-d trees, kept where the nearest point
// is clearly nearer than the second (Lowe's ratio test), or, where a few points are equally near
// (the same feature on repeated facades), kept with each of them.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

namespace cv {
class Mat;
}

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
  // Repeated structure: where the ratio test fails because up to this many points are all about as
  // near as the nearest (within the ratio of it) and clearly nearer than the next one, and near in
  // absolute terms, each of them is kept as a match of the descriptor (one-to-many), and RANSAC
  // finds which twin agrees with the others. 1: the plain ratio test.
  int max_repeats = 3;
  double repeat_max_distance = 250;  // L2 of RootSIFT x 512 bytes (same keypoint ~50, else ~450)
  int trees = 4;                     // randomised k-d trees
  int checks = 64;                   // leaves visited per query (more: slower, closer to exact)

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
  // Matches of `query` (uint8 RootSIFT rows) that pass the ratio test, or its repeated-structure
  // form (MatchOptions::max_repeats; a query can then have several matches, nearest first); with
  // fewer than two descriptors in the index there is no ratio and no match.
  std::vector<DescriptorMatch> Match(const std::vector<uint8_t>& query) const;
  // Per query row, its up to k nearest descriptors (approximately, as Match searches) no further
  // than max_distance (L2, RootSIFT x 512 units), nearest first.
  std::vector<std::vector<DescriptorMatch>> Nearest(const std::vector<uint8_t>& query, int k,
                                                    double max_distance) const;

 private:
  bool Search(const std::vector<uint8_t>& query, int k, cv::Mat& indices, cv::Mat& squared) const;

  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace geolift::resect
