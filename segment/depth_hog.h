// HOG of a depth map (Dalal and Triggs' histograms of oriented gradients, on depth instead of
// intensity), one 9-bin histogram per cell, upsampled to every pixel of the cell.
//
// Gradient: central differences (one-sided at the border) of the depth, with no-hit (NaN) and
// farther depths set to max_depth_m. Orientation: unsigned, atan2(gy, gx) in [0, 180) degrees,
// shared linearly between the two nearest of 9 bins centred at 0, 20, ..., 160 degrees, weighted by
// the gradient's magnitude. Cells: cell_px x cell_px pixels from the top-left corner (the last
// row and column of cells may be smaller). Normalisation: each cell's histogram divided by
// (epsilon + the L2 norm of the histograms of its 3 x 3 cell neighbourhood, cut by the grid), one
// normalisation per cell instead of the four 2 x 2 blocks of the original, to keep 9 channels.
#pragma once

#include <cstddef>
#include <vector>

namespace geolift::segment {

struct DepthHogOptions {
  int cell_px = 8;
  double max_depth_m = 1000;
  double epsilon = 1;
  unsigned threads = 0;
};
inline constexpr int kHogBins = 9;

// The normalised histograms, cells_y x cells_x x 9.
std::vector<float> DepthHogCells(const std::vector<float>& depth_m, int width, int height,
                                 const DepthHogOptions& options, int* cells_x, int* cells_y);

// Writes the 9 bins of each pixel's cell into out[pixel * stride + offset + k].
void DepthHog(const std::vector<float>& depth_m, int width, int height,
              const DepthHogOptions& options, float* out, size_t stride, size_t offset);

}  // namespace geolift::segment
