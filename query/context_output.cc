#include "query/context_output.h"

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>
#include <sstream>

#include "core/error.h"
#include "core/npy.h"
#include "query/context_files.h"
#include "query/context_images.h"

namespace fs = std::filesystem;

namespace geolift::query {

namespace {

constexpr const char* kOutputNames =
    "depth, range, normals, labels, feature_ids, png, contact_sheet, seg_features";

void WriteTextAtomically(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) Fail("cannot write {}", tmp.string());
    out << text;
    out.flush();
    if (!out) Fail("cannot write {} (disk full?)", tmp.string());
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    Fail("cannot rename {} onto {}", tmp.string(), path.string());
  }
}

std::vector<LegendEntry> Legend(const LabelLegend& legend) {
  std::vector<LegendEntry> extra;
  for (const auto& [id, name] : legend.names) {
    auto colour = legend.colours.find(id);
    extra.push_back(
        {id, name,
         colour != legend.colours.end() ? colour->second : std::array<uint8_t, 3>{0, 0, 0}});
  }
  return BuildLegend(extra);
}

// The normals with NaN (the TIFF's NoData) where there is no surface: the maps hold 0 there.
std::vector<float> NormalsWithNoData(const std::vector<float>& normals_map) {
  std::vector<float> out = normals_map;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (size_t i = 0; i + 2 < out.size(); i += 3) {
    if (out[i] == 0.0f && out[i + 1] == 0.0f && out[i + 2] == 0.0f)
      out[i] = out[i + 1] = out[i + 2] = nan;
  }
  return out;
}

// feature_ids.tif as Int32 (which OpenCV, Pillow and most viewers read) when every id fits, else
// Int64; -1 where nothing is hit either way.
void WriteFeatureIdTiff(const fs::path& path, const ContextMaps& maps) {
  const std::vector<int64_t>& ids = maps.feature_ids;
  const bool fits = std::all_of(ids.begin(), ids.end(), [](int64_t id) {
    return id >= std::numeric_limits<int32_t>::min() && id <= std::numeric_limits<int32_t>::max();
  });
  if (!fits) {
    WriteGeoTiff(path, ids.data(), maps.width, maps.height, 1, {{"feature_id"}});
    return;
  }
  const std::vector<int32_t> narrow(ids.begin(), ids.end());
  WriteGeoTiff(path, narrow.data(), maps.width, maps.height, 1, {{"feature_id"}});
}

}  // namespace

OutputSelection OutputSelection::Parse(const std::string& comma_separated) {
  OutputSelection s;
  s.depth = s.range = s.normals = s.labels = s.feature_ids = s.png = s.contact_sheet = false;
  s.seg_features = false;
  std::stringstream in(comma_separated);
  std::string name;
  int count = 0;
  while (std::getline(in, name, ',')) {
    name.erase(0, name.find_first_not_of(" \t"));
    name.erase(name.find_last_not_of(" \t") + 1);
    if (name.empty()) continue;
    ++count;
    if (name == "depth")
      s.depth = true;
    else if (name == "range")
      s.range = true;
    else if (name == "normals")
      s.normals = true;
    else if (name == "labels")
      s.labels = true;
    else if (name == "feature_ids")
      s.feature_ids = true;
    else if (name == "png")
      s.png = true;
    else if (name == "contact_sheet")
      s.contact_sheet = true;
    else if (name == "seg_features")
      s.seg_features = true;
    else if (name == "all")
      s.depth = s.range = s.normals = s.labels = s.feature_ids = s.png = s.contact_sheet = true;
    else
      FailUsage("unknown output '{}' (choose from {}, or all)", name, kOutputNames);
  }
  if (count == 0) FailUsage("--outputs names nothing to write (choose from {})", kOutputNames);
  return s;
}

std::string OutputSelection::Text() const {
  std::string out;
  auto add = [&](bool on, const char* name) {
    if (on) out += (out.empty() ? "" : ",") + std::string(name);
  };
  add(depth, "depth");
  add(range, "range");
  add(normals, "normals");
  add(labels, "labels");
  add(feature_ids, "feature_ids");
  add(png, "png");
  add(contact_sheet, "contact_sheet");
  add(seg_features, "seg_features");
  return out;
}

RenderOptions OutputSelection::ToRenderOptions(RenderOptions base) const {
  const bool pictures = png || contact_sheet;
  base.depth = depth || pictures || seg_features;
  base.range = range;
  base.normals = normals || contact_sheet || seg_features;
  base.labels = labels || pictures || seg_features;
  base.feature_ids = feature_ids;
  return base;
}

void ContextWriteOptions::Check() const {
  if (compress && format == ArrayFormat::kTiff)
    FailUsage(
        "--compress writes one compressed context.npz; TIFF output is already DEFLATE-compressed");
}

nlohmann::json LabelsJson(const LabelLegend& legend) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [id, name] : legend.names) j[std::to_string(id)] = name;
  return j;
}

bool ContextComplete(const fs::path& dir) {
  const fs::path path = dir / "context.json";
  if (!fs::is_regular_file(path)) return false;
  std::ifstream in(path, std::ios::binary);
  const nlohmann::json context = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (!context.is_object()) return false;  // cut short (or emptied) by a crash
  auto sizes = context.find("file_bytes");
  if (sizes == context.end()) return true;  // written before sizes were recorded
  if (!sizes->is_object()) return false;
  for (const auto& [name, bytes] : sizes->items()) {
    std::error_code ec;
    const auto size = fs::file_size(dir / name, ec);
    if (ec || !bytes.is_number_unsigned() || size != bytes.get<uint64_t>()) return false;
  }
  return true;
}

double WriteContextFiles(const fs::path& dir, const ContextMaps& maps, const LabelLegend& legend,
                         nlohmann::json context, const ContextWriteOptions& options,
                         const std::string& title, const Camera* camera) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    Fail("cannot create the output folder {}: {}", dir.string(), ec.message());
  fs::remove(dir / "context.json", ec);  // the folder is incomplete until the end
  const OutputSelection& o = options.outputs;
  const size_t h = static_cast<size_t>(maps.height), w = static_cast<size_t>(maps.width);
  std::vector<std::string> files;
  auto need = [&](bool selected, size_t got, size_t want, const char* what) {
    if (selected && got != want) Fail("internal: the {} map was not computed", what);
    return selected;
  };
  const bool depth = need(o.depth, maps.depth_m.size(), h * w, "depth");
  const bool range = need(o.range, maps.range_m.size(), h * w, "range");
  const bool normals = need(o.normals, maps.normals_map.size(), 3 * h * w, "normals");
  const bool labels = need(o.labels, maps.labels.size(), h * w, "labels");
  const bool features = need(o.feature_ids, maps.feature_ids.size(), h * w, "feature_ids");

  if (options.format == ArrayFormat::kTiff) {
    const int W = maps.width, H = maps.height;
    if (depth)
      WriteGeoTiff(dir / "depth.tif", maps.depth_m.data(), W, H, 1, {{"depth_m"}}),
          files.push_back("depth.tif");
    if (range)
      WriteGeoTiff(dir / "range.tif", maps.range_m.data(), W, H, 1, {{"range_m"}}),
          files.push_back("range.tif");
    if (normals) {
      WriteGeoTiff(dir / "normals.tif", NormalsWithNoData(maps.normals_map).data(), W, H, 3,
                   {{"east", "north", "up"}});
      files.push_back("normals.tif");
    }
    if (labels)
      WriteGeoTiff(dir / "labels.tif", maps.labels.data(), W, H, 1, {{"label_id"}}),
          files.push_back("labels.tif");
    if (features) {
      WriteFeatureIdTiff(dir / "feature_ids.tif", maps);
      files.push_back("feature_ids.tif");
    }
  } else if (options.compress) {
    std::vector<std::pair<std::string, NpyArrayView>> arrays;
    if (depth) arrays.emplace_back("depth", NpyArrayView(maps.depth_m, {h, w}));
    if (range) arrays.emplace_back("range", NpyArrayView(maps.range_m, {h, w}));
    if (normals) arrays.emplace_back("normals", NpyArrayView(maps.normals_map, {h, w, 3}));
    if (labels) arrays.emplace_back("labels", NpyArrayView(maps.labels, {h, w}));
    if (features) arrays.emplace_back("feature_ids", NpyArrayView(maps.feature_ids, {h, w}));
    WriteNpz(dir / "context.npz", arrays, true, options.sync_files);
    files.push_back("context.npz");
  } else {
    const bool sync = options.sync_files;
    if (depth)
      WriteNpy(dir / "depth.npy", maps.depth_m, {h, w}, sync), files.push_back("depth.npy");
    if (range)
      WriteNpy(dir / "range.npy", maps.range_m, {h, w}, sync), files.push_back("range.npy");
    if (normals) {
      WriteNpy(dir / "normals.npy", maps.normals_map, {h, w, 3}, sync);
      files.push_back("normals.npy");
    }
    if (labels)
      WriteNpy(dir / "labels.npy", maps.labels, {h, w}, sync), files.push_back("labels.npy");
    if (features) {
      WriteNpy(dir / "feature_ids.npy", maps.feature_ids, {h, w}, sync);
      files.push_back("feature_ids.npy");
    }
  }
  if (labels) {
    WriteTextAtomically(dir / "labels.json", LabelsJson(legend).dump(2) + "\n");
    files.push_back("labels.json");
  }
  if (o.png || o.contact_sheet) {
    const std::vector<LegendEntry> entries = Legend(legend);
    if (o.png) {
      WriteLabelPng(dir / "labels.png", maps, entries);
      std::optional<DepthRange> used;
      WritePng(dir / "depth.png", DepthColourImage(maps, {}, &used));
      int64_t beyond = 0;
      WritePng(dir / "depth_mm.png", DepthMillimetreImage(maps, &beyond));
      files.push_back("labels.png");
      files.push_back("depth.png");
      files.push_back("depth_mm.png");
      if (used) context["depth_png_range_m"] = {used->near_m, used->far_m};
      context["depth_mm_png"] = {{"metres_per_unit", 0.001},
                                 {"no_depth", 0},
                                 {"max_depth_m", kMaxDepthMillimetreImageM},
                                 {"pixels_beyond_max_depth", beyond}};
    }
    if (o.contact_sheet) {
      ContactSheetOptions sheet;
      sheet.title = title;
      WritePng(dir / "contact_sheet.png", ContactSheet(maps, entries, sheet));
      files.push_back("contact_sheet.png");
    }
  }
  if (o.seg_features) {
    if (!options.seg_features_writer || !camera)
      Fail("internal: seg_features asked for without its writer or the camera");
    for (std::string& name :
         options.seg_features_writer(dir, maps, *camera, title, options.sync_files))
      files.push_back(std::move(name));
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  context["files"] = files;
  nlohmann::json file_bytes = nlohmann::json::object();
  for (const std::string& name : files) {
    std::error_code size_error;
    const auto bytes = fs::file_size(dir / name, size_error);
    if (size_error) Fail("{} was not written: {}", (dir / name).string(), size_error.message());
    file_bytes[name] = static_cast<uint64_t>(bytes);
  }
  context["file_bytes"] = file_bytes;
  context["timings_s"]["write"] = seconds;
  WriteTextAtomically(dir / "context.json", context.dump(2) + "\n");
  return seconds;
}

}  // namespace geolift::query
