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

std::vector<DescriptorMatch> DescriptorIndex::Match(const std::vector<uint8_t>& query) const {
  if (query.size() % kSiftDims != 0)
    Fail("query descriptors: {} bytes is not a whole number of {}-byte descriptors", query.size(),
         kSiftDims);
  std::vector<DescriptorMatch> matches;
  const int n = static_cast<int>(query.size() / kSiftDims);
  if (!impl_->index || n == 0) return matches;
  cv::Mat q;
  cv::Mat(n, kSiftDims, CV_8U, const_cast<uint8_t*>(query.data())).convertTo(q, CV_32F);
  cv::Mat indices(n, 2, CV_32S), squared(n, 2, CV_32F);
  impl_->index->knnSearch(q, indices, squared, 2, cv::flann::SearchParams(impl_->options.checks));
  const double ratio_sq = impl_->options.ratio * impl_->options.ratio;
  for (int i = 0; i < n; ++i) {
    const float d0 = squared.at<float>(i, 0), d1 = squared.at<float>(i, 1);
    const int p = indices.at<int>(i, 0);
    if (p < 0 || indices.at<int>(i, 1) < 0) continue;
    if (d0 <= ratio_sq * d1) matches.push_back({i, p, std::sqrt(d0)});
  }
  return matches;
}

}  // namespace geolift::resect
