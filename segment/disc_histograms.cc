#include "segment/disc_histograms.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/parallel.h"

namespace geolift::segment {
namespace {

// Where the class changes along a row: at column x (0 .. width), from the class of x - 1 to the
// class of x; the row's ends are changes from and to "outside the image".
struct Change {
  int x;
  uint8_t from, to;  // slot ids; kOutside for beyond the row
};
constexpr uint8_t kOutside = 254;

// Slot of a pixel: its class, or `classes` for a pixel of no counted class.
inline uint8_t Slot(uint8_t id, int classes) {
  return id < classes ? id : static_cast<uint8_t>(classes);
}

struct RowChanges {
  std::vector<Change> changes;
  std::vector<size_t> begin;  // changes of row r: [begin[r], begin[r + 1])
};

RowChanges FindChanges(const ClassMap& map) {
  RowChanges rc;
  rc.begin.reserve(static_cast<size_t>(map.height) + 1);
  for (int r = 0; r < map.height; ++r) {
    rc.begin.push_back(rc.changes.size());
    const uint8_t* row = map.ids.data() + static_cast<size_t>(r) * map.width;
    uint8_t previous = kOutside;
    for (int x = 0; x < map.width; ++x) {
      const uint8_t slot = Slot(row[x], map.classes);
      if (slot != previous) rc.changes.push_back({x, previous, slot});
      previous = slot;
    }
    rc.changes.push_back({map.width, previous, kOutside});
  }
  rc.begin.push_back(rc.changes.size());
  return rc;
}

// One output row: second differences of every slot's disc count along u, then two running sums.
// `second` is the caller's scratch, (width + 2R + 3) x slots.
void DiscRow(const ClassMap& map, const RowChanges& rc, const std::vector<int>& half_widths, int v,
             std::vector<int32_t>& second, float* out, size_t stride, size_t offset) {
  const int R = static_cast<int>(half_widths.size()) - 1;
  const int slots = map.classes + 1;
  const int shift = R + 1;  // index of u is u + shift, for u in [-R - 1, width + R + 1]
  std::fill(second.begin(), second.end(), 0);
  auto add = [&](int u, uint8_t slot, int32_t delta) {
    if (slot != kOutside) second[static_cast<size_t>(u + shift) * slots + slot] += delta;
  };
  for (int dy = -R; dy <= R; ++dy) {
    const int r = v + dy;
    if (r < 0 || r >= map.height) continue;
    const int w = half_widths[static_cast<size_t>(std::abs(dy))];
    for (size_t i = rc.begin[r]; i < rc.begin[r + 1]; ++i) {
      const Change& c = rc.changes[i];
      // The indicator of `to` steps up and that of `from` down at x: P(u + w) bends there at
      // u = x - w, and -P(u - w - 1) bends the other way at u = x + w + 1.
      add(c.x - w, c.to, 1);
      add(c.x - w, c.from, -1);
      add(c.x + w + 1, c.to, -1);
      add(c.x + w + 1, c.from, 1);
    }
  }
  int32_t slope[256] = {}, count[256] = {};
  for (int u = -R - 1; u < map.width; ++u) {
    const int32_t* s = second.data() + static_cast<size_t>(u + shift) * slots;
    int32_t total = 0;
    for (int k = 0; k < slots; ++k) {
      slope[k] += s[k];
      count[k] += slope[k];
      total += count[k];
    }
    if (u < 0) continue;
    float* o = out + (static_cast<size_t>(v) * map.width + u) * stride + offset;
    const float inv = total > 0 ? 1.0f / static_cast<float>(total) : 0.0f;
    for (int k = 0; k < map.classes; ++k) o[k] = static_cast<float>(count[k]) * inv;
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

void DiscClassFractions(const ClassMap& map, double radius_px, float* out, size_t stride,
                        size_t offset, unsigned threads) {
  if (map.classes < 1 || map.classes > 250) Fail("a class map needs 1 to 250 classes");
  if (map.width <= 0 || map.height <= 0 ||
      map.ids.size() != static_cast<size_t>(map.width) * static_cast<size_t>(map.height))
    Fail("the class map's {} ids do not make a {} x {} image", map.ids.size(), map.width,
         map.height);
  if (offset + static_cast<size_t>(map.classes) > stride)
    Fail("internal: {} disc channels from {} do not fit in {}", map.classes, offset, stride);
  const std::vector<int> half_widths = DiscHalfWidths(radius_px);
  const RowChanges rc = FindChanges(map);
  const size_t scratch =
      (static_cast<size_t>(map.width) + 2 * half_widths.size() + 3) * (map.classes + 1);
  const size_t rows_per_chunk = 16;
  const size_t chunks = (static_cast<size_t>(map.height) + rows_per_chunk - 1) / rows_per_chunk;
  ParallelFor(
      chunks,
      [&](size_t chunk) {
        std::vector<int32_t> second(scratch);
        const int v1 = std::min<int>(map.height, static_cast<int>((chunk + 1) * rows_per_chunk));
        for (int v = static_cast<int>(chunk * rows_per_chunk); v < v1; ++v)
          DiscRow(map, rc, half_widths, v, second, out, stride, offset);
      },
      threads, 1);
}

}  // namespace geolift::segment
