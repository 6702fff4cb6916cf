// A 2D box as users type it: "MINX,MINY,MAXX,MAXY", four finite numbers with min < max. Parsed in
// one place for every command and route that takes one, each adding its own context (an option
// name, a query parameter) to the message.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>

namespace geolift {

struct BboxParse {
  std::optional<std::array<double, 4>> box;  // minx, miny, maxx, maxy
  std::string error;                         // why not, when box is empty: "'x' is not a number"
};

BboxParse ParseBbox(std::string_view text);

}  // namespace geolift
