// Class histograms over discs around every pixel, in time that does not grow with the disc's area:
// the fractions of a disc's pixels in each class, for a class map (one class per pixel).
//
// How: along a row, the count of class k in the disc around (u, v) is a sum over the disc's rows
// r = v + dy of row prefix sums, P_k(r, u + w_dy) - P_k(r, u - w_dy - 1). As a function of u its
// second difference is non-zero only where a run of equal classes starts or ends in one of those
// rows (shifted by +-w_dy). So each output row costs O(W * classes) for the sweep plus O(number of
// class changes in the 2R+1 rows it covers): on a rendered model's maps, whose rows hold a few
// dozen runs, that is nearly independent of R, and the result is exact (integer counts), equal to
// a brute-force sum over the disc.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace geolift::segment {

// A class map: class ids 0 .. classes-1 are counted; any other value (kUntracked) is a pixel of no
// counted class, which still counts in the disc's pixel total N.
struct ClassMap {
  int width = 0;
  int height = 0;
  int classes = 0;
  std::vector<uint8_t> ids;  // row-major, width * height
};
inline constexpr uint8_t kUntracked = 255;

// The digital disc of radius R pixels: offsets (dx, dy) with dx^2 + dy^2 <= R^2. half_widths[|dy|]
// = floor(sqrt(R^2 - dy^2)) for |dy| <= floor(R); radius 0 is the pixel alone.
std::vector<int> DiscHalfWidths(double radius_px);

// Disc fractions row by row, for callers that fill every channel of a row before the next (one
// pass over a large interleaved stack): the class map's runs are found once, for all radii.
class DiscCounter {
 public:
  // Keeps a reference to `map`, which must outlive the counter.
  DiscCounter(const ClassMap& map, const std::vector<double>& radii_px, unsigned threads = 0);
  // Scratch ints one thread needs for Row().
  size_t ScratchSize() const { return scratch_size_; }
  // Writes row v's fractions for radius `radius_index` into out_row[u * stride + offset + k].
  void Row(int v, size_t radius_index, std::vector<int32_t>& scratch, float* out_row, size_t stride,
           size_t offset) const;

 private:
  struct Change {
    int x;
    uint8_t from, to;
  };
  const ClassMap& map_;
  std::vector<std::vector<int>> half_widths_;  // per radius
  std::vector<std::vector<Change>> changes_;   // per row, along it
  size_t scratch_size_ = 0;
};

// Writes, for every pixel and class k, count_k / N into out[(v * width + u) * stride + offset + k],
// where N counts the disc's pixels inside the image (a disc that overhangs the border is cut by
// it). Rows are shared among up to `threads` threads (0: one per core).
void DiscClassFractions(const ClassMap& map, double radius_px, float* out, size_t stride,
                        size_t offset, unsigned threads = 0);

}  // namespace geolift::segment
