// Checked access to JSON documents for the OpenMVG and OpenSfM readers: every failure names the
// file and the JSON path ("sfm_data.json: views[3].value: missing key \"ptr_wrapper\"").
#pragma once

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/input_file.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

using Json = nlohmann::json;

class JsonDoc {
 public:
  explicit JsonDoc(const fs::path& path) : file_(path.string()) {
    const std::string text = ReadWholeFile(path);
    try {
      root_ = Json::parse(StripUtf8Bom(text));
    } catch (const Json::parse_error& e) {
      Fail("{}: not valid JSON: {}", file_, e.what());
    } catch (const Json::exception& e) {
      // out_of_range.406: a number such as 1e999 that no double holds.
      Fail("{}: not usable JSON: {}", file_, e.what());
    }
  }

  const Json& root() const { return root_; }
  const std::string& file() const { return file_; }

  [[noreturn]] void FailAt(const std::string& where, std::string_view reason) const {
    Fail("{}: {}: {}", file_, where, reason);
  }

  // obj[key], failing when obj is not an object or lacks the key.
  const Json& Member(const Json& obj, const char* key, const std::string& where) const {
    if (!obj.is_object()) FailAt(where, fmt::format("expected an object, got {}", obj.type_name()));
    const auto it = obj.find(key);
    if (it == obj.end()) FailAt(where, fmt::format("missing key \"{}\"", key));
    return *it;
  }

  const Json* OptionalMember(const Json& obj, const char* key) const {
    if (!obj.is_object()) return nullptr;
    const auto it = obj.find(key);
    return it == obj.end() ? nullptr : &*it;
  }

  double Number(const Json& value, const std::string& where) const {
    if (!value.is_number()) {
      FailAt(where, fmt::format("expected a number, got {}", Describe(value)));
    }
    const double v = value.get<double>();
    if (!std::isfinite(v)) FailAt(where, fmt::format("the value {} is not finite", Num(v)));
    return v;
  }

  // A finite number; JSON cannot hold NaN, but a reader may see huge values overflow to inf.
  double Number(const Json& obj, const char* key, const std::string& where) const {
    return Number(Member(obj, key, where), where + "." + key);
  }

  int64_t Integer(const Json& value, const std::string& where) const {
    if (value.is_number_unsigned()) {
      const uint64_t u = value.get<uint64_t>();
      if (u > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        FailAt(where, fmt::format("the integer {} is too large", u));
      }
      return static_cast<int64_t>(u);
    }
    if (value.is_number_integer()) return value.get<int64_t>();
    if (value.is_number_float()) {
      const double d = value.get<double>();
      if (std::isfinite(d) && d == std::floor(d) && std::abs(d) < 9e15) {
        return static_cast<int64_t>(d);
      }
    }
    FailAt(where, fmt::format("expected an integer, got {}", Describe(value)));
  }

  int64_t Integer(const Json& obj, const char* key, const std::string& where) const {
    return Integer(Member(obj, key, where), where + "." + key);
  }

  std::string String(const Json& value, const std::string& where) const {
    if (!value.is_string())
      FailAt(where, fmt::format("expected a string, got {}", Describe(value)));
    return value.get<std::string>();
  }

  const Json& Array(const Json& value, const std::string& where) const {
    if (!value.is_array()) FailAt(where, fmt::format("expected an array, got {}", Describe(value)));
    return value;
  }

  // An array of exactly `size` finite numbers (any size when `size` is 0).
  std::vector<double> Numbers(const Json& value, size_t size, const std::string& where) const {
    Array(value, where);
    if (size != 0 && value.size() != size) {
      FailAt(where, fmt::format("expected {} numbers, got {}", size, value.size()));
    }
    std::vector<double> out;
    out.reserve(value.size());
    for (size_t i = 0; i < value.size(); ++i) {
      out.push_back(Number(value[i], fmt::format("{}[{}]", where, i)));
    }
    return out;
  }

  static std::string Describe(const Json& value) {
    std::string text = value.dump();
    if (text.size() > 40) text = text.substr(0, 37) + "...";
    return fmt::format("{} {}", value.type_name(), text);
  }

 private:
  std::string file_;
  Json root_;
};

}  // namespace geolift::ingest::sfm_internal
