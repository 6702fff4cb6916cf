// What the fuzz targets share: the input written to files in a private temporary directory (the
// parsers read files), split into several files where a format needs more than one, and the rule
// for what a parser may do with bad input.
//
// A parser given any bytes must return or throw geolift::Error (a message for the user). A crash,
// a sanitizer report, a hang or a huge allocation is a finding. Another exception (std::bad_alloc,
// nlohmann::json's, yaml-cpp's) reaches the user as "internal error" (exit 3): it is tolerated
// unless GEOLIFT_FUZZ_STRICT=1 is set, when it aborts so that libFuzzer keeps the input.
// GEOLIFT_FUZZ_VERBOSE=1 prints every message caught (to see why a seed is refused).
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace geolift::fuzz {

// The line that separates the files of a multi-file input (COLMAP's three files, Bundler's
// bundle.out and list.txt). Missing parts are empty files.
inline constexpr std::string_view kPartSeparator = "\n--geolift-fuzz-part--\n";

// Splits `input` into exactly `count` parts at the first count - 1 separators; the last part holds
// the rest (separators included).
std::vector<std::string_view> SplitParts(std::string_view input, size_t count);

// A directory of this process for `target`'s files, emptied on each call (under /dev/shm when it
// exists: the targets write a file per input).
std::filesystem::path FreshDir(const std::string& target);

// Writes `bytes` to `dir / name` as a new file and returns the path.
std::filesystem::path WriteInput(const std::filesystem::path& dir, const std::string& name,
                                 std::string_view bytes);

// Runs `parse`, accepting geolift::Error; see the head of this file for other exceptions.
void RunParser(const std::function<void()>& parse);

inline std::string_view AsText(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace geolift::fuzz
