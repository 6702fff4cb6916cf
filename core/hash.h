// Content hashes (SHA-256, hex) of files and byte strings, for "already ingested" checks.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace geolift {

// Streams SHA-256 over the files in the given order, each prefixed by its size so that moving bytes
// between files changes the hash. Throws Error naming the file that cannot be read.
std::string Sha256OfFiles(const std::vector<std::filesystem::path>& files);
std::string Sha256OfBytes(std::string_view bytes);

}  // namespace geolift
