// Where the real public test data lives: $GEOLIFT_SHARED_DATA, else ../shared/data beside the
// checkout, else the workplace's /work/shared/data. Header-only so that every test binary can use
// it.
#pragma once

#include <cstdlib>
#include <filesystem>

namespace geolift::testing {

inline std::filesystem::path SharedDataDir() {
  if (const char* env = std::getenv("GEOLIFT_SHARED_DATA"); env && *env) return env;
#ifdef GEOLIFT_SOURCE_DIR
  const std::filesystem::path beside =
      std::filesystem::path(GEOLIFT_SOURCE_DIR).parent_path() / "shared" / "data";
  if (std::filesystem::exists(beside / "README.md")) return beside;
#endif
  return "/work/shared/data";
}

}  // namespace geolift::testing
