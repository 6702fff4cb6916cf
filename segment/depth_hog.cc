#include "segment/depth_hog.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/error.h"
#include "core/parallel.h"

namespace geolift::segment {
namespace {

// The depth used for gradients: capped, and far where nothing is hit.
inline float Capped(float d, float max_depth) {
  return std::isfinite(d) ? std::min(d, max_depth) : max_depth;
}

// The raw histogram of one row of cells (cy): every pixel of those rows adds its magnitude to
// the two orientation bins nearest its gradient's.
void CellRowHistograms(const std::vector<float>& depth, int width, int height, int cell, int cy,
                       int cells_x, float max_depth, float* hist) {
  std::fill(hist, hist + static_cast<size_t>(cells_x) * kHogBins, 0.0f);
  const float bin_rad = static_cast<float>(std::numbers::pi / kHogBins);
  const int v1 = std::min(height, (cy + 1) * cell);
  for (int v = cy * cell; v < v1; ++v) {
    const float* up = depth.data() + static_cast<size_t>(std::max(v - 1, 0)) * width;
    const float* down = depth.data() + static_cast<size_t>(std::min(v + 1, height - 1)) * width;
    const float* row = depth.data() + static_cast<size_t>(v) * width;
    // One-sided differences at the border: half the span of the central ones.
    const float sy = (v == 0 || v == height - 1) ? 1.0f : 0.5f;
    for (int u = 0; u < width; ++u) {
      const int ul = std::max(u - 1, 0), ur = std::min(u + 1, width - 1);
      const float sx = (ul == u || ur == u) ? 1.0f : 0.5f;
      // Central differences in metres per pixel: (d(u+1) - d(u-1)) / 2.
      const float gx = sx * (Capped(row[ur], max_depth) - Capped(row[ul], max_depth));
      const float gy = sy * (Capped(down[u], max_depth) - Capped(up[u], max_depth));
      const float magnitude = std::sqrt(gx * gx + gy * gy);
      if (magnitude == 0.0f) continue;
      float angle = std::atan2(gy, gx);
      if (angle < 0) angle += static_cast<float>(std::numbers::pi);
      float b = angle / bin_rad;  // in [0, 9]
      int lo = static_cast<int>(b);
      const float frac = b - static_cast<float>(lo);
      lo %= kHogBins;
      const int hi = (lo + 1) % kHogBins;
      float* h = hist + static_cast<size_t>(u / cell) * kHogBins;
      h[lo] += magnitude * (1.0f - frac);
      h[hi] += magnitude * frac;
    }
  }
}

}  // namespace

std::vector<float> DepthHogCells(const std::vector<float>& depth_m, int width, int height,
                                 const DepthHogOptions& options, int* cells_x_out,
                                 int* cells_y_out) {
  if (options.cell_px < 1 || options.cell_px > 256) Fail("the HOG cell must be 1 to 256 pixels");
  if (width <= 0 || height <= 0 ||
      depth_m.size() != static_cast<size_t>(width) * static_cast<size_t>(height))
    Fail("the depth map's {} values do not make a {} x {} image", depth_m.size(), width, height);
  const int cell = options.cell_px;
  const int cells_x = (width + cell - 1) / cell, cells_y = (height + cell - 1) / cell;
  const size_t row_size = static_cast<size_t>(cells_x) * kHogBins;
  std::vector<float> raw(row_size * cells_y);
  const float max_depth = static_cast<float>(options.max_depth_m);
  ParallelFor(
      static_cast<size_t>(cells_y),
      [&](size_t cy) {
        CellRowHistograms(depth_m, width, height, cell, static_cast<int>(cy), cells_x, max_depth,
                          raw.data() + cy * row_size);
      },
      options.threads, 4);
  // Each cell's energy, then the norm of its 3 x 3 neighbourhood.
  std::vector<float> energy(static_cast<size_t>(cells_x) * cells_y);
  for (size_t i = 0; i < energy.size(); ++i) {
    float e = 0;
    for (int k = 0; k < kHogBins; ++k) e += raw[i * kHogBins + k] * raw[i * kHogBins + k];
    energy[i] = e;
  }
  std::vector<float> out(raw.size());
  for (int cy = 0; cy < cells_y; ++cy) {
    for (int cx = 0; cx < cells_x; ++cx) {
      double sum = 0;
      for (int y = std::max(cy - 1, 0); y <= std::min(cy + 1, cells_y - 1); ++y)
        for (int x = std::max(cx - 1, 0); x <= std::min(cx + 1, cells_x - 1); ++x)
          sum += energy[static_cast<size_t>(y) * cells_x + x];
      const float scale = static_cast<float>(1.0 / (options.epsilon + std::sqrt(sum)));
      const size_t i = (static_cast<size_t>(cy) * cells_x + cx) * kHogBins;
      for (int k = 0; k < kHogBins; ++k) out[i + k] = raw[i + k] * scale;
    }
  }
  *cells_x_out = cells_x;
  *cells_y_out = cells_y;
  return out;
}

void DepthHog(const std::vector<float>& depth_m, int width, int height,
              const DepthHogOptions& options, float* out, size_t stride, size_t offset) {
  int cells_x = 0, cells_y = 0;
  const std::vector<float> cells =
      DepthHogCells(depth_m, width, height, options, &cells_x, &cells_y);
  const int cell = options.cell_px;
  ParallelFor(
      static_cast<size_t>(height),
      [&](size_t v) {
        const float* cell_row = cells.data() + (v / cell) * static_cast<size_t>(cells_x) * kHogBins;
        float* o = out + v * static_cast<size_t>(width) * stride + offset;
        for (int u = 0; u < width; ++u, o += stride)
          std::copy_n(cell_row + static_cast<size_t>(u / cell) * kHogBins, kHogBins, o);
      },
      options.threads, 32);
}

}  // namespace geolift::segment
