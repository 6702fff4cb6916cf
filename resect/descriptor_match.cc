#include "resect/descriptor_match.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/flann.hpp>

#include "core/error.h"

namespace geolift::resect {

void ToRootSiftBytes(const float* sift, uint8_t* out) {
  double l1 = 0;
  for (int i = 0; i < kSiftDims; ++i) l1 += std::abs(sift[i]);
  for (int i = 0; i < kSiftDims; ++i) {
    const double root = l1 > 0 ? std::sqrt(std::abs(sift[i]) / l1) : 0.0;
    out[i] = static_cast<uint8_t>(std::min(255.0, std::round(512.0 * root)));
  }
}

void MatchOptions::Check() const {
  if (!(ratio > 0 && ratio <= 1)) FailUsage("the ratio test takes (0, 1], not {}", ratio);
  if (trees < 1 || trees > 64) FailUsage("the k-d trees must number 1..64");
  if (checks < 1) FailUsage("the matcher must check at least one leaf");
  if (max_repeats < 1 || max_repeats > 16) FailUsage("the repeats per match must number 1..16");
  if (!(repeat_max_distance > 0)) FailUsage("the repeats' distance must be positive");
}

struct DescriptorIndex::Impl {
  cv::Mat points;  // N x 128 float
  std::unique_ptr<cv::flann::Index> index;
  MatchOptions options;
};

DescriptorIndex::DescriptorIndex(const std::vector<uint8_t>& descriptors,
                                 const MatchOptions& options)
    : impl_(std::make_unique<Impl>()) {
  options.Check();
  if (descriptors.size() % kSiftDims != 0)
    Fail("descriptors: {} bytes is not a whole number of {}-byte descriptors", descriptors.size(),
         kSiftDims);
  impl_->options = options;
  const int n = static_cast<int>(descriptors.size() / kSiftDims);
  cv::Mat(n, kSiftDims, CV_8U, const_cast<uint8_t*>(descriptors.data()))
      .convertTo(impl_->points, CV_32F);
  if (n >= 2) {
    impl_->index = std::make_unique<cv::flann::Index>(
        impl_->points, cv::flann::KDTreeIndexParams(options.trees), cvflann::FLANN_DIST_L2);
  }
}

DescriptorIndex::~DescriptorIndex() = default;
DescriptorIndex::DescriptorIndex(DescriptorIndex&&) noexcept = default;
DescriptorIndex& DescriptorIndex::operator=(DescriptorIndex&&) noexcept = default;

size_t DescriptorIndex::Size() const { return static_cast<size_t>(impl_->points.rows); }

// The k nearest of each query row: indices (-1 where fewer) and squared distances, n x k each;
// false when there is no index or no query.
bool DescriptorIndex::Search(const std::vector<uint8_t>& query, int k, cv::Mat& indices,
                             cv::Mat& squared) const {
  if (query.size() % kSiftDims != 0)
    Fail("query descriptors: {} bytes is not a whole number of {}-byte descriptors", query.size(),
         kSiftDims);
  const int n = static_cast<int>(query.size() / kSiftDims);
  if (!impl_->index || n == 0) return false;
  cv::Mat q;
  cv::Mat(n, kSiftDims, CV_8U, const_cast<uint8_t*>(query.data())).convertTo(q, CV_32F);
  indices.create(n, k, CV_32S);
  squared.create(n, k, CV_32F);
  impl_->index->knnSearch(q, indices, squared, k, cv::flann::SearchParams(impl_->options.checks));
  return true;
}

std::vector<std::vector<DescriptorMatch>> DescriptorIndex::Nearest(
    const std::vector<uint8_t>& query, int k, double max_distance) const {
  std::vector<std::vector<DescriptorMatch>> nearest(query.size() / kSiftDims);
  k = std::min(k, static_cast<int>(Size()));
  cv::Mat indices, squared;
  if (k < 1 || !Search(query, k, indices, squared)) return nearest;
  const float max_sq = static_cast<float>(max_distance * max_distance);
  for (int i = 0; i < indices.rows; ++i) {
    const int* idx = indices.ptr<int>(i);
    const float* d = squared.ptr<float>(i);
    for (int j = 0; j < k && idx[j] >= 0 && d[j] <= max_sq; ++j)
      nearest[i].push_back({i, idx[j], std::sqrt(d[j])});
  }
  return nearest;
}

std::vector<DescriptorMatch> DescriptorIndex::Match(const std::vector<uint8_t>& query) const {
  std::vector<DescriptorMatch> matches;
  // One neighbour more than the repeats, to see that the group of equals ends.
  const int k = std::min(static_cast<int>(Size()), std::max(2, impl_->options.max_repeats + 1));
  cv::Mat indices, squared;
  if (!Search(query, k, indices, squared)) return matches;
  const int n = indices.rows;
  const float ratio_sq = static_cast<float>(impl_->options.ratio * impl_->options.ratio);
  const float repeat_sq =
      static_cast<float>(impl_->options.repeat_max_distance * impl_->options.repeat_max_distance);
  for (int i = 0; i < n; ++i) {
    const int* idx = indices.ptr<int>(i);
    const float* d = squared.ptr<float>(i);
    if (idx[0] < 0 || idx[1] < 0) continue;
    if (d[0] <= ratio_sq * d[1]) {
      matches.push_back({i, idx[0], std::sqrt(d[0])});
      continue;
    }
    if (impl_->options.max_repeats < 2 || d[0] > repeat_sq) continue;
    // The equals of the nearest: those within the ratio of it; the group must end inside the k
    // neighbours, clearly before the next.
    int group = 1;
    while (group < k && idx[group] >= 0 && ratio_sq * d[group] <= d[0]) ++group;
    if (group > impl_->options.max_repeats || group == k) continue;
    if (idx[group] >= 0 && d[group - 1] > ratio_sq * d[group]) continue;
    for (int j = 0; j < group; ++j) matches.push_back({i, idx[j], std::sqrt(d[j])});
  }
  return matches;
}

}  // namespace geolift::resect
