// The per-pixel geosemantic context of one posed image: what ray casting the lifted model gives.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace geolift::query {

// Row-major H x W maps (index v * width + u for pixel column u, row v); pixel (u, v) is the ray
// through the image point (u + 0.5, v + 0.5).
struct ContextMaps {
  int width = 0;
  int height = 0;
  std::vector<float> depth_m;      // z-depth along the optical axis; NaN where nothing is hit
  std::vector<float> range_m;      // distance along the ray; NaN where nothing is hit
  std::vector<float> normals_map;  // H x W x 3 unit normals (east, north, up); 0 where no hit
  std::vector<uint8_t> labels;  // label ids (geolift.labels); sky above the horizon, else unknown
  std::vector<int64_t> feature_ids;  // geolift.features id; -1 where nothing is hit

  size_t Pixels() const { return static_cast<size_t>(width) * static_cast<size_t>(height); }
  // Sizes the maps that `with_*` ask for (the others stay empty) and fills them with "no hit".
  void Allocate(int width_px, int height_px, bool with_depth = true, bool with_range = true,
                bool with_normals = true, bool with_labels = true, bool with_feature_ids = true);
};

}  // namespace geolift::query
