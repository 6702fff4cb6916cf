// What route handlers read from a request and write back, shared by the route files: numbers and
// counts from query parameters (HttpError 400 naming the parameter when they are not), a bbox,
// a path segment percent-encoded, and a JSON body.
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

namespace httplib {
struct Response;
}  // namespace httplib

namespace geolift::serve {

// A finite number, all of `text`; else HttpError 400 naming `name`.
double ParseNumber(const std::string& text, const char* name);

// A whole number 0..max, all of `text`; else HttpError 400 naming `name`.
int64_t ParseCount(const std::string& text, const char* name, int64_t max);

// "minx,miny,maxx,maxy" with min <= max; with `allow_3d` also "minx,miny,minz,maxx,maxy,maxz",
// whose heights are dropped. Else HttpError 400 naming `name`.
std::array<double, 4> ParseBbox(const std::string& text, const char* name = "bbox",
                                bool allow_3d = false);

// A path segment or query value: everything but unreserved characters percent-encoded ("/" too).
std::string PercentEncode(const std::string& text);

// The body as application/json (or `type`); invalid UTF-8 in strings is replaced, not thrown.
void SendJson(httplib::Response& res, const nlohmann::json& body,
              const char* type = "application/json");

}  // namespace geolift::serve
