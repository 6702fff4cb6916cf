// JSON a user names: parse errors reported as "WHERE: not valid JSON: ..." (the file, or what the
// text came from), the file read as core/input_file.h reads text.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace geolift {

// Fails with "WHERE: not valid JSON: (the parser's message)" unless `text` is JSON.
nlohmann::json ParseJsonText(std::string_view text, const std::string& where);

// ParseJsonText of the regular file's text (ReadTextFile), its path the WHERE.
nlohmann::json ReadJsonFile(const std::filesystem::path& path);

}  // namespace geolift
