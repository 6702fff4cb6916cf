// Format names, COLMAP's camera model table, format detection and dispatch to the readers.
#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/input_file.h"
#include "ingest/sfm/readers.h"
#include "ingest/sfm/reconstruction.h"

namespace geolift::ingest {

namespace fs = std::filesystem;
using sfm_internal::DescribeStart;

namespace {

struct ColmapModelInfo {
  int model_id;
  const char* name;
  int num_params;
};

// COLMAP's camera models (src/colmap/sensor/models.h), indexed by their numeric id.
constexpr std::array<ColmapModelInfo, 12> kColmapModels = {{
    {0, "SIMPLE_PINHOLE", 3},
    {1, "PINHOLE", 4},
    {2, "SIMPLE_RADIAL", 4},
    {3, "RADIAL", 5},
    {4, "OPENCV", 8},
    {5, "OPENCV_FISHEYE", 8},
    {6, "FULL_OPENCV", 12},
    {7, "FOV", 5},
    {8, "SIMPLE_RADIAL_FISHEYE", 4},
    {9, "RADIAL_FISHEYE", 5},
    {10, "THIN_PRISM_FISHEYE", 12},
    {11, "RAD_TAN_THIN_PRISM_FISHEYE", 16},
}};

struct FormatName {
  SfmFormat format;
  const char* name;
};
constexpr std::array<FormatName, 7> kFormatNames = {{
    {SfmFormat::kAuto, "auto"},
    {SfmFormat::kColmap, "colmap"},
    {SfmFormat::kOpenMvg, "openmvg"},
    {SfmFormat::kOpenSfm, "opensfm"},
    {SfmFormat::kBundler, "bundler"},
    {SfmFormat::kPly, "ply"},
    {SfmFormat::kLas, "las"},
}};

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool StartsWith(std::string_view s, std::string_view prefix) {
  return s.substr(0, prefix.size()) == prefix;
}

bool IsPlyMagic(std::string_view s) { return StartsWith(s, "ply\n") || StartsWith(s, "ply\r\n"); }

// Decides between OpenMVG and OpenSfM from the JSON structure without building the document, and
// stops as soon as it knows: OpenMVG is an object with "views" and "intrinsics" at the top level,
// OpenSfM an array of objects with "shots".
class JsonSniffer : public nlohmann::json_sax<nlohmann::json> {
 public:
  std::optional<SfmFormat> result;

  bool null() override { return true; }
  bool boolean(bool) override { return true; }
  bool number_integer(number_integer_t) override { return true; }
  bool number_unsigned(number_unsigned_t) override { return true; }
  bool number_float(number_float_t, const string_t&) override { return true; }
  bool string(string_t&) override { return true; }
  bool binary(binary_t&) override { return true; }
  bool start_object(std::size_t) override {
    stack_.push_back(true);
    return true;
  }
  bool end_object() override {
    stack_.pop_back();
    return true;
  }
  bool start_array(std::size_t) override {
    stack_.push_back(false);
    return true;
  }
  bool end_array() override {
    stack_.pop_back();
    return true;
  }
  bool key(string_t& key) override {
    if (stack_.size() == 1 && stack_[0]) {
      views_ |= key == "views";
      intrinsics_ |= key == "intrinsics";
      if (views_ && intrinsics_) {
        result = SfmFormat::kOpenMvg;
        return false;
      }
    } else if (stack_.size() == 2 && !stack_[0] && stack_[1] && key == "shots") {
      result = SfmFormat::kOpenSfm;
      return false;
    }
    return true;
  }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception&) override {
    return false;
  }

 private:
  std::vector<bool> stack_;  // true: object
  bool views_ = false;
  bool intrinsics_ = false;
};

SfmFormat DetectJson(const fs::path& path) {
  RequireRegularFile(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot open", path.string());
  JsonSniffer sniffer;
  nlohmann::json::sax_parse(in, &sniffer, nlohmann::json::input_format_t::json, false);
  if (sniffer.result) return *sniffer.result;
  Fail(
      "{}: a JSON file that is neither an OpenMVG sfm_data.json (an object with \"views\" and "
      "\"intrinsics\") nor an OpenSfM reconstruction.json (an array of objects with \"shots\")",
      path.string());
}

std::optional<fs::path> BundleOutIn(const fs::path& dir) {
  std::error_code ec;
  for (const fs::path& candidate : {dir / "bundle.out", dir / "bundle" / "bundle.out"}) {
    if (fs::is_regular_file(candidate, ec)) return candidate;
  }
  return std::nullopt;
}

bool IsColmapFileName(const std::string& name) {
  for (const char* stem : {"cameras", "images", "points3D"}) {
    for (const char* ext : {".bin", ".txt"}) {
      if (name == std::string(stem) + ext) return true;
    }
  }
  return false;
}

SfmFormat DetectDirectory(const fs::path& dir) {
  std::error_code ec;
  if (sfm_internal::FindColmapModelIn(dir)) return SfmFormat::kColmap;
  if (fs::is_regular_file(dir / "reconstruction.json", ec)) return SfmFormat::kOpenSfm;
  if (fs::is_regular_file(dir / "sfm_data.json", ec)) return SfmFormat::kOpenMvg;
  if (BundleOutIn(dir)) return SfmFormat::kBundler;
  // Part of a COLMAP model: say what is missing rather than "unrecognised".
  for (const char* ext : {".bin", ".txt"}) {
    std::vector<std::string> present, missing;
    for (const char* stem : {"cameras", "images", "points3D"}) {
      const std::string name = std::string(stem) + ext;
      (fs::is_regular_file(dir / name, ec) ? present : missing).push_back(name);
    }
    if (!present.empty()) {
      Fail("{}: an incomplete COLMAP model: it has {} but not {}", dir.string(),
           fmt::join(present, ", "), fmt::join(missing, ", "));
    }
  }
  if (sfm_internal::FindColmapModel(dir)) return SfmFormat::kColmap;
  Fail(
      "{}: a directory without a COLMAP model (cameras, images, points3D as .bin or .txt), "
      "reconstruction.json (OpenSfM), sfm_data.json (OpenMVG) or bundle.out (Bundler)",
      dir.string());
}

SfmFormat DetectFile(const fs::path& path) {
  const std::string head = sfm_internal::ReadFilePrefix(path, 64);
  const std::string name = path.filename().string();
  const std::string ext = Lower(path.extension().string());
  if (ext == ".las" || ext == ".laz") {
    if (!StartsWith(head, "LASF")) {
      Fail("{}: not a LAS file ({}; a LAS file starts with \"LASF\")", path.string(),
           DescribeStart(head));
    }
    return SfmFormat::kLas;
  }
  if (ext == ".ply") {
    if (!IsPlyMagic(head)) {
      Fail("{}: not a PLY file ({}; a PLY file starts with \"ply\" on its own line)", path.string(),
           DescribeStart(head));
    }
    return SfmFormat::kPly;
  }
  if (name == "sfm_data.json") return SfmFormat::kOpenMvg;
  if (ext == ".json") return DetectJson(path);
  if (name == "bundle.out" || ext == ".out") {
    if (!StartsWith(head, "# Bundle file")) {
      Fail("{}: not a Bundler file ({}; a Bundler file starts with \"# Bundle file v0.3\")",
           path.string(), DescribeStart(head));
    }
    return SfmFormat::kBundler;
  }
  if (IsColmapFileName(name)) {
    Fail("{}: one file of a COLMAP model; give its directory ({}) instead", path.string(),
         path.parent_path().string());
  }
  // Unknown extension: go by content.
  if (StartsWith(head, "LASF")) return SfmFormat::kLas;
  if (IsPlyMagic(head)) return SfmFormat::kPly;
  if (StartsWith(head, "# Bundle file")) return SfmFormat::kBundler;
  const size_t first = head.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && (head[first] == '{' || head[first] == '[')) {
    return DetectJson(path);
  }
  Fail(
      "{}: not a recognised reconstruction or point cloud ({}); expected a COLMAP model "
      "directory, sfm_data.json, reconstruction.json, bundle.out, .ply or .las",
      path.string(), DescribeStart(head));
}

// The file of `format` that `path` names, when `path` is a directory holding it.
fs::path FileFor(const fs::path& path, SfmFormat format) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return path;
  switch (format) {
    case SfmFormat::kOpenMvg:
      return path / "sfm_data.json";
    case SfmFormat::kOpenSfm:
      return path / "reconstruction.json";
    case SfmFormat::kBundler:
      if (auto bundle = BundleOutIn(path)) return *bundle;
      Fail("{}: no bundle.out in this directory (or in bundle/)", path.string());
    default:
      Fail("{}: a directory, but {} reads a file", path.string(), SfmFormatName(format));
  }
}

}  // namespace

SfmFormat ParseSfmFormat(const std::string& name) {
  const std::string lower = Lower(name);
  for (const auto& entry : kFormatNames) {
    if (lower == entry.name) return entry.format;
  }
  FailUsage(
      "unknown reconstruction format \"{}\" (expected auto, colmap, openmvg, opensfm, "
      "bundler, ply or las)",
      name);
}

const char* SfmFormatName(SfmFormat format) {
  for (const auto& entry : kFormatNames) {
    if (entry.format == format) return entry.name;
  }
  return "unknown";
}

std::optional<int> ColmapModelParamCount(const std::string& model) {
  for (const auto& info : kColmapModels) {
    if (model == info.name) return info.num_params;
  }
  return std::nullopt;
}

std::optional<std::string> ColmapModelName(int model_id) {
  if (model_id < 0 || model_id >= static_cast<int>(kColmapModels.size())) return std::nullopt;
  return std::string(kColmapModels[model_id].name);
}

SfmFormat DetectSfmFormat(const fs::path& path) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (!fs::exists(status)) Fail("{}: no such file or directory", path.string());
  if (fs::is_directory(status)) return DetectDirectory(path);
  return DetectFile(path);
}

Reconstruction ReadReconstruction(const fs::path& path, SfmFormat format) {
  std::error_code ec;
  if (!fs::exists(path, ec)) Fail("{}: no such file or directory", path.string());
  if (format == SfmFormat::kAuto) format = DetectSfmFormat(path);
  switch (format) {
    case SfmFormat::kColmap: {
      if (!fs::is_directory(path, ec)) {
        Fail(
            "{}: COLMAP models are directories (with cameras, images and points3D .bin or "
            ".txt); give the directory",
            path.string());
      }
      auto model = sfm_internal::FindColmapModel(path);
      return sfm_internal::ReadColmap(model ? model->dir : path);
    }
    case SfmFormat::kOpenMvg:
      return sfm_internal::ReadOpenMvg(FileFor(path, format));
    case SfmFormat::kOpenSfm:
      return sfm_internal::ReadOpenSfm(FileFor(path, format));
    case SfmFormat::kBundler:
      return sfm_internal::ReadBundler(FileFor(path, format));
    case SfmFormat::kPly:
      return sfm_internal::ReadPly(FileFor(path, format));
    case SfmFormat::kLas:
      return sfm_internal::ReadLas(FileFor(path, format));
    case SfmFormat::kAuto:
      break;
  }
  Fail("{}: no reader for format {}", path.string(), static_cast<int>(format));
}

}  // namespace geolift::ingest
