// Label maps on disk: H x W uint8 ids of core/labels.h (0 unknown), as .npy (any integer dtype
// with values 0..255, H x W or 1 x H x W) or as a one-band 8-bit raster (.png, grey or indexed:
// the value is the id, as geolift render's labels.png).
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

namespace geolift::segment {

struct LabelImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> ids;  // row-major
};

LabelImage ReadLabelImage(const std::filesystem::path& path);
// .npy (uint8 H x W, what geolift eval labels reads) or .png (indexed, the canonical colours).
void WriteLabelImage(const std::filesystem::path& path, const LabelImage& labels);

}  // namespace geolift::segment
