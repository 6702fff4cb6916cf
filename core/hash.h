// Content hashes of files and byte strings, for "already ingested" checks: XXH3-128 (xxHash), hex,
// prefixed "xxh128:". Not a cryptographic hash: it tells identical content from different content
// (the chance of an accidental collision is 2^-128), at memory speed, which matters for the
// hundreds of megabytes of a point cloud.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace geolift {

// Hashes the files in the given order, each prefixed by its size so that moving bytes between files
// changes the hash. Throws Error naming the file that cannot be read.
std::string ContentHashOfFiles(const std::vector<std::filesystem::path>& files);
std::string ContentHashOfBytes(std::string_view bytes);

}  // namespace geolift
