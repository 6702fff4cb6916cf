#include "segment/disc_histograms.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/parallel.h"

namespace geolift::segment {
namespace {

constexpr uint8_t kOutside = 254;  // the slot of "beyond the row": not counted at all

// The two running sums of the second differences along u, and the fractions out of them, with the
// slot count known at compile time for the common cases (the inner loop then unrolls).
template <int kSlots>
void Sweep(const int32_t* second, int slots_runtime, int classes, int R, int width, float* out_row,
           size_t stride, size_t offset) {
  const int slots = kSlots > 0 ? kSlots : slots_runtime;
  int32_t slope[256] = {}, count[256] = {};
  for (int u = -R - 1; u < width; ++u) {
    const int32_t* s = second + static_cast<size_t>(u + R + 1) * slots;
    int32_t total = 0;
    for (int k = 0; k < slots; ++k) {
      slope[k] += s[k];
      count[k] += slope[k];
      total += count[k];
    }
    if (u < 0) continue;
    float* o = out_row + static_cast<size_t>(u) * stride + offset;
    const float inv = total > 0 ? 1.0f / static_cast<float>(total) : 0.0f;
    for (int k = 0; k < classes; ++k) o[k] = static_cast<float>(count[k]) * inv;
  }
}

}  // namespace

std::vector<int> DiscHalfWidths(double radius_px) {
  if (!std::isfinite(radius_px) || radius_px < 0 || radius_px > 65535)
    Fail("disc radius {} px is not in [0, 65535]", radius_px);
  const int R = static_cast<int>(std::floor(radius_px));
  std::vector<int> w(static_cast<size_t>(R) + 1);
  const double r2 = radius_px * radius_px;
  for (int dy = 0; dy <= R; ++dy) {
    // floor(sqrt(.)) then fixed up in integers, so that dx^2 + dy^2 <= R^2 holds exactly.
    int x = static_cast<int>(std::floor(std::sqrt(std::max(0.0, r2 - double(dy) * dy))));
    while (x > 0 && double(x) * x + double(dy) * dy > r2) --x;
    while (double(x + 1) * (x + 1) + double(dy) * dy <= r2) ++x;
    w[static_cast<size_t>(dy)] = x;
  }
  return w;
}

DiscCounter::DiscCounter(const ClassMap& map, const std::vector<double>& radii_px, unsigned threads)
    : map_(map) {
  if (map.classes < 1 || map.classes > 250) Fail("a class map needs 1 to 250 classes");
  if (map.width <= 0 || map.height <= 0 ||
      map.ids.size() != static_cast<size_t>(map.width) * static_cast<size_t>(map.height))
    Fail("the class map's {} ids do not make a {} x {} image", map.ids.size(), map.width,
         map.height);
  size_t max_r = 0;
  for (double r : radii_px) {
    half_widths_.push_back(DiscHalfWidths(r));
    max_r = std::max(max_r, half_widths_.back().size() - 1);
  }
  // u runs over [-R - 1, width + R + 1].
  scratch_size_ = (static_cast<size_t>(map.width) + 2 * max_r + 3) * (map.classes + 1);
  // Where the slot (class, or `classes` for any other id) changes along each row: at column x
  // (0 .. width), from the slot of x - 1 to that of x; the row's ends change from and to outside.
  changes_.resize(static_cast<size_t>(map.height));
  ParallelFor(
      static_cast<size_t>(map.height),
      [&](size_t r) {
        std::vector<Change>& changes = changes_[r];
        const uint8_t* row = map.ids.data() + r * map.width;
        uint8_t previous = kOutside;
        for (int x = 0; x < map.width; ++x) {
          const uint8_t slot = row[x] < map.classes ? row[x] : static_cast<uint8_t>(map.classes);
          if (slot != previous) changes.push_back({x, previous, slot});
          previous = slot;
        }
        changes.push_back({map.width, previous, kOutside});
      },
      threads, 32);
}

void DiscCounter::Row(int v, size_t radius_index, std::vector<int32_t>& second, float* out_row,
                      size_t stride, size_t offset) const {
  const std::vector<int>& half_widths = half_widths_.at(radius_index);
  const int R = static_cast<int>(half_widths.size()) - 1;
  const int slots = map_.classes + 1;
  const int shift = R + 1;
  second.resize(scratch_size_);
  std::fill_n(second.begin(), (static_cast<size_t>(map_.width) + 2 * R + 3) * slots, 0);
  auto add = [&](int u, uint8_t slot, int32_t delta) {
    if (slot != kOutside) second[static_cast<size_t>(u + shift) * slots + slot] += delta;
  };
  for (int dy = -R; dy <= R; ++dy) {
    const int r = v + dy;
    if (r < 0 || r >= map_.height) continue;
    const int w = half_widths[static_cast<size_t>(std::abs(dy))];
    for (const Change& c : changes_[static_cast<size_t>(r)]) {
      // The indicator of `to` steps up and that of `from` down at x: the row's prefix sum taken
      // at u + w bends there at u = x - w, and the one subtracted at u - w - 1 at u = x + w + 1.
      add(c.x - w, c.to, 1);
      add(c.x - w, c.from, -1);
      add(c.x + w + 1, c.to, -1);
      add(c.x + w + 1, c.from, 1);
    }
  }
  switch (slots) {
    case 4:
      return Sweep<4>(second.data(), slots, map_.classes, R, map_.width, out_row, stride, offset);
    case 5:
      return Sweep<5>(second.data(), slots, map_.classes, R, map_.width, out_row, stride, offset);
    default:
      return Sweep<0>(second.data(), slots, map_.classes, R, map_.width, out_row, stride, offset);
  }
}

void DiscClassFractions(const ClassMap& map, double radius_px, float* out, size_t stride,
                        size_t offset, unsigned threads) {
  const DiscCounter counter(map, {radius_px}, threads);
  if (offset + static_cast<size_t>(map.classes) > stride)
    Fail("internal: {} disc channels from {} do not fit in {}", map.classes, offset, stride);
  const size_t rows_per_chunk = 16;
  const size_t chunks = (static_cast<size_t>(map.height) + rows_per_chunk - 1) / rows_per_chunk;
  ParallelFor(
      chunks,
      [&](size_t chunk) {
        std::vector<int32_t> scratch(counter.ScratchSize());
        const int v1 = std::min<int>(map.height, static_cast<int>((chunk + 1) * rows_per_chunk));
        for (int v = static_cast<int>(chunk * rows_per_chunk); v < v1; ++v)
          counter.Row(v, 0, scratch, out + static_cast<size_t>(v) * map.width * stride, stride,
                      offset);
      },
      threads, 1);
}

}  // namespace geolift::segment
