// Reading an SfM reconstruction or point cloud the way `geolift ingest sfm` does, to the last
// point.
#pragma once

#include <filesystem>

#include "ingest/sfm/reconstruction.h"

namespace geolift::fuzz {

// Reads `path` as `format` and drains its points (PLY and LAS stream them).
void ReadAllOf(const std::filesystem::path& path, ingest::SfmFormat format);

}  // namespace geolift::fuzz
