#include "serve/request_values.h"

#include <charconv>
#include <cmath>
#include <sstream>
#include <vector>

#include "serve/http_error.h"

// After Eigen: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace geolift::serve {

double ParseNumber(const std::string& text, const char* name) {
  double v = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || error != std::errc() || end != text.data() + text.size() || !std::isfinite(v))
    FailBadRequest("{}={}: not a finite number", name, text.substr(0, 64));
  return v;
}

int64_t ParseCount(const std::string& text, const char* name, int64_t max) {
  int64_t v = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || error != std::errc() || end != text.data() + text.size() || v < 0 || v > max)
    FailBadRequest("{}={}: give a whole number 0..{}", name, text.substr(0, 64), max);
  return v;
}

std::array<double, 4> ParseBbox(const std::string& text, const char* name, bool allow_3d) {
  std::vector<double> values;
  std::istringstream parts(text);
  std::string part;
  // At most 7 parts are read: a longer list is refused without parsing the rest.
  while (values.size() < 7 && std::getline(parts, part, ','))
    values.push_back(ParseNumber(part, name));
  const size_t n = values.size();
  std::array<double, 4> box{};
  if (n == 4) box = {values[0], values[1], values[2], values[3]};
  if (n == 6 && allow_3d) box = {values[0], values[1], values[3], values[4]};
  const bool counted = n == 4 || (n == 6 && allow_3d);
  if (!counted || text.back() == ',' || box[0] > box[2] || box[1] > box[3]) {
    FailBadRequest("{}={}: give minx,miny,maxx,maxy, four numbers with min <= max{}", name,
                   text.substr(0, 128), allow_3d ? " (or six with minz and maxz)" : "");
  }
  return box;
}

std::string PercentEncode(const std::string& text) {
  std::string out;
  for (const unsigned char c : text) {
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += fmt::format("%{:02X}", c);
    }
  }
  return out;
}

void SendJson(httplib::Response& res, const nlohmann::json& body, const char* type) {
  res.set_content(body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), type);
}

}  // namespace geolift::serve
