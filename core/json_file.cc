#include "core/json_file.h"

#include "core/error.h"
#include "core/input_file.h"

namespace geolift {

nlohmann::json ParseJsonText(std::string_view text, const std::string& where) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: not valid JSON: {}", where, e.what());
  }
}

nlohmann::json ReadJsonFile(const std::filesystem::path& path) {
  return ParseJsonText(ReadTextFile(path), path.string());
}

}  // namespace geolift
