#include "query/context_maps.h"

#include <limits>

#include "core/labels.h"

namespace geolift::query {

void ContextMaps::Allocate(int width_px, int height_px, bool with_depth, bool with_range,
                           bool with_normals, bool with_labels, bool with_feature_ids) {
  width = width_px;
  height = height_px;
  const size_t n = Pixels();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  depth_m.assign(with_depth ? n : 0, nan);
  range_m.assign(with_range ? n : 0, nan);
  normals_map.assign(with_normals ? 3 * n : 0, 0.0f);
  labels.assign(with_labels ? n : 0, static_cast<uint8_t>(kUnknownLabelId));
  feature_ids.assign(with_feature_ids ? n : 0, -1);
}

}  // namespace geolift::query
