// Synthetic photos for the segmenter's tests (segment/segmenter_test.cc,
// tests/segment_cli_test.cc): grey building left of a random column, grey pavement right of it, of
// the same grey and noise, so that colour cannot tell them apart and the model's context (labels,
// normals, depth) can.
#pragma once

#include <fmt/format.h>

#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "segment/label_image.h"
#include "segment/seg_context.h"

namespace geolift::segment::testing {

struct SyntheticImage {
  std::filesystem::path image, truth, context;
};

inline Camera Pinhole(int width, int height, double f) {
  Camera c;
  c.width = width;
  c.height = height;
  c.params = {f, f, width / 2.0, height / 2.0};
  return c;
}

// Grey building left of a random column, grey pavement right of it, the same grey and noise: colour
// cannot tell them apart, the model's labels and normals (the context) can.
inline SyntheticImage MakeImage(const std::filesystem::path& dir, int index, std::mt19937& rng) {
  const int W = 48, H = 32;
  const int split = 12 + static_cast<int>(rng() % 24);
  cv::Mat bgr(H, W, CV_8UC3);
  std::normal_distribution<double> noise(0, 12);
  query::ContextMaps maps;
  maps.Allocate(W, H, true, false, true, true, false);
  LabelImage truth{W, H, std::vector<uint8_t>(W * H)};
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const uint8_t g = cv::saturate_cast<uint8_t>(128 + noise(rng));
      bgr.at<cv::Vec3b>(v, u) = {g, g, g};
      const size_t i = static_cast<size_t>(v) * W + u;
      const bool building = u < split;
      truth.ids[i] = maps.labels[i] = building ? 1 : 3;
      maps.depth_m[i] = building ? 8.0f : 4.0f + 0.1f * v;
      maps.normals_map[3 * i + (building ? 1 : 2)] = 1.0f;
    }
  SyntheticImage out;
  out.image = dir / fmt::format("img_{}.png", index);
  out.truth = dir / fmt::format("truth_{}.npy", index);
  out.context = dir / fmt::format("ctx_{}", index);
  cv::imwrite(out.image.string(), bgr);
  WriteLabelImage(out.truth, truth);
  WriteSegStack(out.context, ComputeSegContext(maps, Pinhole(W, H, 40), nullptr),
                NpyDtype::kFloat16, {});
  return out;
}

}  // namespace geolift::segment::testing
