// The photos a command is given: files as they are, folders as the photo files in them.
#pragma once

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/error.h"

namespace geolift::cli {

inline bool IsPhotoFile(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".tif" || ext == ".tiff";
}

// Files as given, folders as their photo files (sorted); a name twice is a usage error, since the
// posed image (and a detection file's entry) is named by it.
inline std::vector<std::filesystem::path> ExpandPhotos(const std::vector<std::string>& given) {
  namespace fs = std::filesystem;
  std::vector<fs::path> out;
  for (const std::string& g : given) {
    std::error_code ec;
    if (fs::is_directory(g, ec)) {
      std::vector<fs::path> in;
      for (const auto& e : fs::directory_iterator(g, ec))
        if (e.is_regular_file() && IsPhotoFile(e.path())) in.push_back(e.path());
      std::sort(in.begin(), in.end());
      if (in.empty()) Fail("{}: no photos (.jpg, .png, .tif) in this folder", g);
      out.insert(out.end(), in.begin(), in.end());
    } else {
      out.emplace_back(g);
    }
  }
  std::map<std::string, fs::path> seen;
  for (const auto& p : out) {
    const auto [it, fresh] = seen.emplace(p.filename().string(), p);
    if (!fresh)
      FailUsage("two photos are named {} ({} and {}): the posed image takes the file name",
                p.filename().string(), it->second.string(), p.string());
  }
  return out;
}

}  // namespace geolift::cli
