#include "core/bbox.h"

#include <fmt/format.h>

#include <charconv>
#include <cmath>

namespace geolift {

BboxParse ParseBbox(std::string_view text) {
  BboxParse out;
  std::array<double, 4> v{};
  size_t n = 0, start = 0;
  while (start <= text.size()) {
    const size_t comma = std::min(text.find(',', start), text.size());
    const std::string_view part = text.substr(start, comma - start);
    if (n == 4) {
      out.error = "more than four numbers; give MINX,MINY,MAXX,MAXY";
      return out;
    }
    double x = 0;
    const auto [end, error] = std::from_chars(part.data(), part.data() + part.size(), x);
    if (part.empty() || error != std::errc() || end != part.data() + part.size() ||
        !std::isfinite(x)) {
      out.error =
          fmt::format("'{}' is not a finite number; give MINX,MINY,MAXX,MAXY", part.substr(0, 40));
      return out;
    }
    v[n++] = x;
    start = comma + 1;
  }
  if (n != 4) {
    out.error = fmt::format("{} number(s); give four: MINX,MINY,MAXX,MAXY", n);
    return out;
  }
  if (!(v[0] < v[2] && v[1] < v[3])) {
    out.error = "MINX < MAXX and MINY < MAXY are needed";
    return out;
  }
  out.box = v;
  return out;
}

}  // namespace geolift
