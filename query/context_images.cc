#include "query/context_images.h"

#include <cpl_conv.h>
#include <cpl_error.h>
#include <cpl_string.h>
#include <gdal_priv.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <system_error>

#include "core/error.h"
#include "core/labels.h"
#include "query/context_files.h"

namespace geolift::query {

namespace fs = std::filesystem;

namespace {

// ---------------------------------------------------------------------------------------------
// Map validation.

void CheckSize(const ContextMaps& maps) {
  if (maps.width <= 0 || maps.height <= 0) {
    Fail("context maps have no size ({} x {} px)", maps.width, maps.height);
  }
}

// Throws when a non-empty map does not have `channels` values per pixel; returns whether it is
// there at all.
bool HasMap(const ContextMaps& maps, size_t values, int channels, const char* name) {
  CheckSize(maps);
  if (values == 0) return false;
  const size_t expected = maps.Pixels() * static_cast<size_t>(channels);
  if (values != expected) {
    Fail("context maps: {} has {} values, expected {} x {}{} = {}", name, values, maps.width,
         maps.height, channels == 1 ? "" : fmt::format(" x {}", channels), expected);
  }
  return true;
}

void RequireMap(const ContextMaps& maps, size_t values, int channels, const char* name) {
  if (!HasMap(maps, values, channels, name)) Fail("context maps: {} was not computed", name);
}

void CheckLegend(const std::vector<LegendEntry>& legend) {
  std::array<int, 256> seen{};
  for (const LegendEntry& e : legend) {
    if (e.id < 0 || e.id > 255) {
      Fail("legend: label id {} (\"{}\") is outside 0..255", e.id, e.name);
    }
    if (seen[e.id]++ > 0) Fail("legend: label id {} appears more than once", e.id);
  }
}

cv::Vec3b Bgr(const std::array<uint8_t, 3>& rgb) { return {rgb[2], rgb[1], rgb[0]}; }
cv::Scalar BgrScalar(const std::array<uint8_t, 3>& rgb) {
  return {1.0 * rgb[2], 1.0 * rgb[1], 1.0 * rgb[0]};
}

// ---------------------------------------------------------------------------------------------
// Depth colouring.

const std::vector<float>& DepthValues(const ContextMaps& maps, const DepthColourOptions& options) {
  const std::vector<float>& values = options.use_range ? maps.range_m : maps.depth_m;
  RequireMap(maps, values.size(), 1, options.use_range ? "range_m" : "depth_m");
  return values;
}

bool Usable(float d, bool log_scale) { return std::isfinite(d) && (!log_scale || d > 0.0f); }

// The p-th percentile (0..100) with linear interpolation between order statistics; reorders v.
double Percentile(std::vector<float>& v, double p) {
  const double pos = p / 100.0 * static_cast<double>(v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(lo), v.end());
  const double a = v[lo];
  const double frac = pos - static_cast<double>(lo);
  if (frac <= 0.0 || lo + 1 >= v.size()) return a;
  const double b = *std::min_element(v.begin() + static_cast<std::ptrdiff_t>(lo) + 1, v.end());
  return a + frac * (b - a);
}

// 256 BGR colours; index 255 is the warm (near) end.
const cv::Mat& ColourMapLut(DepthColourMap map) {
  auto make = [](int cv_map) {
    cv::Mat ramp(1, 256, CV_8UC1);
    for (int i = 0; i < 256; ++i) ramp.at<uint8_t>(0, i) = static_cast<uint8_t>(i);
    cv::Mat lut;
    cv::applyColorMap(ramp, lut, cv_map);
    return lut;
  };
  static const cv::Mat kTurbo = make(cv::COLORMAP_TURBO);
  static const cv::Mat kViridis = make(cv::COLORMAP_VIRIDIS);
  return map == DepthColourMap::kViridis ? kViridis : kTurbo;
}

// Position along the colour map (0 far .. 255 near) of a usable depth.
int ColourIndex(double d, const DepthRange& range) {
  double t;
  if (range.log_scale) {
    const double ln = std::log(range.near_m);
    t = (std::log(std::max(d, range.near_m)) - ln) / (std::log(range.far_m) - ln);
  } else {
    t = (d - range.near_m) / (range.far_m - range.near_m);
  }
  t = std::clamp(t, 0.0, 1.0);
  return static_cast<int>(std::lround((1.0 - t) * 255.0));
}

cv::Mat ColourBar(int width, int height, const DepthRange& range, DepthColourMap map) {
  const cv::Mat& lut = ColourMapLut(map);
  cv::Mat bar(height, width, CV_8UC3);
  for (int x = 0; x < width; ++x) {
    const double t = width > 1 ? static_cast<double>(x) / (width - 1) : 0.0;
    const double d = range.log_scale ? range.near_m * std::pow(range.far_m / range.near_m, t)
                                     : range.near_m + t * (range.far_m - range.near_m);
    const cv::Vec3b c = lut.at<cv::Vec3b>(0, ColourIndex(d, range));
    for (int y = 0; y < height; ++y) bar.at<cv::Vec3b>(y, x) = c;
  }
  return bar;
}

// ---------------------------------------------------------------------------------------------
// Drawing helpers for the contact sheet.

const cv::Scalar kBackground(247, 247, 247);
const cv::Scalar kInk(40, 40, 40);
const cv::Scalar kGreyInk(105, 105, 105);
const cv::Scalar kFrame(185, 185, 185);
const cv::Scalar kSwatchFrame(110, 110, 110);
const cv::Scalar kPlaceholder(226, 226, 226);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

struct TextStyle {
  double scale;
  int thickness;
  cv::Scalar colour;
};
const TextStyle kTitleStyle{0.8, 2, kInk};
const TextStyle kCaptionStyle{0.55, 1, kInk};
const TextStyle kSmallStyle{0.45, 1, kGreyInk};
const TextStyle kLegendStyle{0.45, 1, kInk};

cv::Size TextSize(const std::string& text, const TextStyle& style) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, style.scale, style.thickness, &baseline);
}

// The height a line of `style` takes: cap height plus descenders.
int LineHeight(const TextStyle& style) {
  int baseline = 0;
  const cv::Size s = cv::getTextSize("Hgjpqy", kFont, style.scale, style.thickness, &baseline);
  return s.height + baseline + style.thickness;
}

// Draws `text` with its line box's top-left corner at `top_left`.
void DrawText(cv::Mat& img, const std::string& text, cv::Point top_left, const TextStyle& style) {
  int baseline = 0;
  const cv::Size s = cv::getTextSize("Hgjpqy", kFont, style.scale, style.thickness, &baseline);
  cv::putText(img, text, {top_left.x, top_left.y + s.height}, kFont, style.scale, style.colour,
              style.thickness, cv::LINE_AA);
}

// `text` cut (with "...") to at most `max_width` pixels.
std::string FitText(const std::string& text, const TextStyle& style, int max_width) {
  if (TextSize(text, style).width <= max_width) return text;
  std::string cut = text;
  while (!cut.empty() && TextSize(cut + "...", style).width > max_width) cut.pop_back();
  return cut + "...";
}

std::string PrintableAscii(const std::string& text) {
  std::string out;
  for (unsigned char c : text) out.push_back(c >= 32 && c < 127 ? static_cast<char>(c) : '?');
  return out;
}

std::string FormatMetres(double m) {
  const double a = std::abs(m);
  if (a >= 100.0) return fmt::format("{:.0f} m", m);
  if (a >= 10.0) return fmt::format("{:.1f} m", m);
  return fmt::format("{:.2f} m", m);
}

std::string FormatShare(double fraction) {
  const double p = 100.0 * fraction;
  if (p == 0.0) return "0%";
  if (p >= 10.0) return fmt::format("{:.0f}%", p);
  if (p >= 0.1) return fmt::format("{:.1f}%", p);
  return "<0.1%";
}

struct Swatch {
  cv::Scalar bgr;
  std::string text;
};

constexpr int kSwatchSize = 14;
constexpr int kSwatchTextGap = 6;
constexpr int kSwatchItemGap = 18;
constexpr int kSwatchRowGap = 8;

// Lays `items` out in rows of at most `width` pixels starting at `origin`, draws them when `img`
// is given, and returns the height used.
int LayoutSwatches(const std::vector<Swatch>& items, int width, cv::Point origin, cv::Mat* img) {
  if (items.empty()) return 0;
  const int row_h = std::max(kSwatchSize, LineHeight(kLegendStyle));
  int x = 0, y = 0;
  for (const Swatch& item : items) {
    const std::string text =
        FitText(item.text, kLegendStyle, std::max(1, width - kSwatchSize - kSwatchTextGap));
    const int w = kSwatchSize + kSwatchTextGap + TextSize(text, kLegendStyle).width;
    if (x > 0 && x + w > width) {
      x = 0;
      y += row_h + kSwatchRowGap;
    }
    if (img) {
      const cv::Point p = origin + cv::Point(x, y);
      const int sy = p.y + (row_h - kSwatchSize) / 2;
      cv::rectangle(*img, cv::Rect(p.x, sy, kSwatchSize, kSwatchSize), item.bgr, cv::FILLED);
      cv::rectangle(*img, cv::Rect(p.x, sy, kSwatchSize, kSwatchSize), kSwatchFrame, 1);
      const int ty = p.y + (row_h - LineHeight(kLegendStyle)) / 2;
      DrawText(*img, text, {p.x + kSwatchSize + kSwatchTextGap, ty}, kLegendStyle);
    }
    x += w + kSwatchItemGap;
  }
  return y + row_h;
}

cv::Mat Placeholder(cv::Size size, const std::string& text) {
  cv::Mat panel(size, CV_8UC3, kPlaceholder);
  const std::string fitted = FitText(text, kCaptionStyle, std::max(1, size.width - 8));
  const cv::Size ts = TextSize(fitted, kCaptionStyle);
  DrawText(panel, fitted,
           {(size.width - ts.width) / 2, (size.height - LineHeight(kCaptionStyle)) / 2},
           kCaptionStyle);
  return panel;
}

// `image` resized to `size`: nearest neighbour for labels and for enlarging (crisp pixels), area
// averaging for shrinking colour images.
cv::Mat FitPanel(const cv::Mat& image, cv::Size size, bool labels) {
  if (image.size() == size) return image;
  const bool shrinking = size.width < image.cols;
  cv::Mat out;
  cv::resize(image, out, size, 0, 0,
             labels || !shrinking ? cv::INTER_NEAREST_EXACT : cv::INTER_AREA);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Files.

// A temporary file next to the target; removed on destruction unless committed (renamed).
class PendingFile {
 public:
  explicit PendingFile(const fs::path& target, const char* kind) : target_(target), kind_(kind) {
    if (target.filename().empty())
      Fail("cannot write {} {}: not a file name", kind, target.string());
    static std::atomic<unsigned> counter{0};
    temp_ = target.parent_path() /
            fmt::format(".{}.tmp-{}-{}", target.filename().string(), ::getpid(), counter++);
  }
  ~PendingFile() {
    if (committed_) return;
    std::error_code ec;
    fs::remove(temp_, ec);
    fs::remove(fs::path(temp_.string() + ".aux.xml"), ec);
  }
  PendingFile(const PendingFile&) = delete;
  PendingFile& operator=(const PendingFile&) = delete;

  const fs::path& temp() const { return temp_; }

  void Commit() {
    std::error_code ec;
    fs::rename(temp_, target_, ec);
    if (ec) {
      Fail("cannot write {} {}: renaming the temporary file {} onto it failed: {}", kind_,
           target_.string(), temp_.filename().string(), ec.message());
    }
    committed_ = true;
  }

 private:
  fs::path target_;
  const char* kind_;
  fs::path temp_;
  bool committed_ = false;
};

void RegisterGdalDrivers() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

struct DatasetCloser {
  void operator()(GDALDataset* ds) const { GDALClose(GDALDataset::ToHandle(ds)); }
};
using DatasetPtr = std::unique_ptr<GDALDataset, DatasetCloser>;

// While alive, GDAL's failures are recorded instead of printed (warnings go to the debug log).
class GdalErrors {
 public:
  GdalErrors() { CPLPushErrorHandlerEx(&GdalErrors::Handler, this); }
  ~GdalErrors() { CPLPopErrorHandler(); }
  GdalErrors(const GdalErrors&) = delete;
  GdalErrors& operator=(const GdalErrors&) = delete;

  bool failed() const { return !failures_.empty(); }
  std::string Message(const char* fallback) const {
    if (failures_.empty()) return fallback;
    std::string out;
    for (const std::string& f : failures_) out += (out.empty() ? "" : "; ") + f;
    return out;
  }

 private:
  static void CPL_STDCALL Handler(CPLErr level, CPLErrorNum /*code*/, const char* message) {
    auto* self = static_cast<GdalErrors*>(CPLGetErrorHandlerUserData());
    if (!self || !message) return;
    if (level == CE_Failure || level == CE_Fatal) {
      self->failures_.emplace_back(message);
    } else if (level == CE_Warning) {
      spdlog::debug("GDAL: {}", message);
    }
  }
  std::vector<std::string> failures_;
};

template <typename T>
struct GdalType;
template <>
struct GdalType<float> {
  static constexpr GDALDataType kType = GDT_Float32;
  static constexpr const char* kPredictor = "3";  // floating-point predictor
};
template <>
struct GdalType<uint8_t> {
  static constexpr GDALDataType kType = GDT_Byte;
  static constexpr const char* kPredictor = "2";  // horizontal differencing
};
template <>
struct GdalType<int32_t> {
  static constexpr GDALDataType kType = GDT_Int32;
  static constexpr const char* kPredictor = "2";
};
template <>
struct GdalType<int64_t> {
  static constexpr GDALDataType kType = GDT_Int64;
  static constexpr const char* kPredictor = "2";
};

template <typename T>
void WriteGeoTiffImpl(const fs::path& path, const T* data, int width, int height, int bands,
                      const GeoTiffOptions& options) {
  options.Check();
  const std::string where = path.string();
  if (data == nullptr) Fail("cannot write GeoTIFF {}: no data", where);
  if (width <= 0 || height <= 0 || bands <= 0) {
    Fail("cannot write GeoTIFF {}: invalid size {} x {} px x {} bands", where, width, height,
         bands);
  }
  if (!options.band_descriptions.empty() &&
      options.band_descriptions.size() != static_cast<size_t>(bands)) {
    Fail("cannot write GeoTIFF {}: {} band descriptions for {} bands", where,
         options.band_descriptions.size(), bands);
  }
  RegisterGdalDrivers();

  GdalErrors errors;
  GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("GTiff");
  if (driver == nullptr) Fail("cannot write GeoTIFF {}: GDAL has no GTiff driver", where);

  PendingFile pending(path, "GeoTIFF");
  CPLStringList create_options;
  create_options.SetNameValue("COMPRESS", "DEFLATE");
  create_options.SetNameValue("ZLEVEL", std::to_string(options.deflate_level).c_str());
  create_options.SetNameValue("PREDICTOR", GdalType<T>::kPredictor);
  create_options.SetNameValue("INTERLEAVE", "PIXEL");
  create_options.SetNameValue("TILED", "YES");  // 256 x 256 blocks, as GIS tools like them
  create_options.SetNameValue("BIGTIFF", "IF_SAFER");
  {
    DatasetPtr ds(driver->Create(pending.temp().c_str(), width, height, bands, GdalType<T>::kType,
                                 create_options.List()));
    if (!ds) Fail("cannot write GeoTIFF {}: {}", where, errors.Message("GDAL cannot create it"));
    for (int b = 0; b < bands; ++b) {
      GDALRasterBand* band = ds->GetRasterBand(b + 1);
      CPLErr err = CE_None;
      if constexpr (std::is_same_v<T, float>) {
        err = band->SetNoDataValue(std::numeric_limits<double>::quiet_NaN());
      } else if constexpr (std::is_same_v<T, int32_t>) {
        err = band->SetNoDataValue(-1);
      } else if constexpr (std::is_same_v<T, int64_t>) {
        err = band->SetNoDataValueAsInt64(-1);
      }
      if (err != CE_None) {
        Fail("cannot write GeoTIFF {}: {}", where, errors.Message("setting nodata failed"));
      }
      if (!options.band_descriptions.empty()) {
        band->SetDescription(options.band_descriptions[b].c_str());
      }
    }
    const GSpacing pixel_space = static_cast<GSpacing>(sizeof(T)) * bands;
    const CPLErr err = ds->RasterIO(GF_Write, 0, 0, width, height, const_cast<T*>(data), width,
                                    height, GdalType<T>::kType, bands, nullptr, pixel_space,
                                    pixel_space * width, static_cast<GSpacing>(sizeof(T)), nullptr);
    if (err != CE_None) {
      Fail("cannot write GeoTIFF {}: {}", where, errors.Message("writing the pixels failed"));
    }
    ds->FlushCache();
  }  // closed here: the rest of the file is written
  if (errors.failed()) Fail("cannot write GeoTIFF {}: {}", where, errors.Message(""));
  pending.Commit();
}

}  // namespace

// -----------------------------------------------------------------------------------------------
// Legend and label images.

std::vector<LegendEntry> BuildLegend(const std::vector<LegendEntry>& extra) {
  CheckLegend(extra);
  std::vector<LegendEntry> legend;
  for (const LabelInfo& l : CanonicalLabels()) legend.push_back({l.id, l.name, l.rgb});
  for (const LegendEntry& e : extra) {
    if (e.name.empty()) Fail("legend: label id {} has no name", e.id);
    auto same = std::find_if(legend.begin(), legend.end(),
                             [&](const LegendEntry& l) { return l.id == e.id; });
    if (same != legend.end()) {
      *same = e;
    } else {
      legend.push_back(e);
    }
  }
  std::stable_sort(legend.begin(), legend.end(),
                   [](const LegendEntry& a, const LegendEntry& b) { return a.id < b.id; });
  return legend;
}

std::vector<LegendEntry> PresentLabels(const ContextMaps& maps,
                                       const std::vector<LegendEntry>& legend) {
  CheckLegend(legend);
  if (!HasMap(maps, maps.labels.size(), 1, "labels")) return {};
  std::array<bool, 256> present{};
  for (uint8_t id : maps.labels) present[id] = true;
  std::vector<LegendEntry> out;
  for (int id = 0; id < 256; ++id) {
    if (!present[id]) continue;
    auto it = std::find_if(legend.begin(), legend.end(),
                           [&](const LegendEntry& l) { return l.id == id; });
    out.push_back(it != legend.end() ? *it : LegendEntry{id, fmt::format("label {}", id), {}});
  }
  return out;
}

cv::Mat LabelColourImage(const ContextMaps& maps, const std::vector<LegendEntry>& legend) {
  RequireMap(maps, maps.labels.size(), 1, "labels");
  CheckLegend(legend);
  std::array<cv::Vec3b, 256> lut{};
  for (const LegendEntry& e : legend) lut[e.id] = Bgr(e.rgb);
  cv::Mat out(maps.height, maps.width, CV_8UC3);
  for (int v = 0; v < maps.height; ++v) {
    auto* row = out.ptr<cv::Vec3b>(v);
    const uint8_t* labels = maps.labels.data() + static_cast<size_t>(v) * maps.width;
    for (int u = 0; u < maps.width; ++u) row[u] = lut[labels[u]];
  }
  return out;
}

// -----------------------------------------------------------------------------------------------
// Depth.

void DepthColourOptions::Check() const {
  for (const auto& [end, name] : {std::pair{near_m, "near"}, std::pair{far_m, "far"}}) {
    if (end && !std::isfinite(*end)) FailUsage("depth colour map: the {} end is not finite", name);
    if (end && log_scale && *end <= 0.0) {
      FailUsage("depth colour map: the {} end must be positive for a log scale (got {})", name,
                *end);
    }
  }
  if (near_m && far_m && !(*near_m < *far_m)) {
    FailUsage("depth colour map: near ({} m) must be less than far ({} m)", *near_m, *far_m);
  }
  if (!(low_percentile >= 0.0 && high_percentile <= 100.0 && low_percentile < high_percentile)) {
    FailUsage("depth colour map: percentiles must satisfy 0 <= low < high <= 100 (got {} and {})",
              low_percentile, high_percentile);
  }
}

std::optional<DepthRange> ChooseDepthRange(const ContextMaps& maps,
                                           const DepthColourOptions& options) {
  options.Check();
  const std::vector<float>& values = DepthValues(maps, options);
  std::optional<double> near_m = options.near_m, far_m = options.far_m;
  if (!near_m || !far_m) {
    std::vector<float> usable;
    usable.reserve(values.size());
    for (float d : values) {
      if (Usable(d, options.log_scale)) usable.push_back(d);
    }
    if (usable.empty()) return std::nullopt;
    if (!near_m) near_m = Percentile(usable, options.low_percentile);
    if (!far_m) far_m = Percentile(usable, options.high_percentile);
  }
  if (!(*far_m > *near_m)) {
    // One distinct depth, or a given end beyond the data's other end: widen around the end that is
    // fixed.
    if (options.far_m) {
      near_m = options.log_scale ? *far_m / 1.5 : *far_m - std::max(0.5, 0.05 * std::abs(*far_m));
    } else {
      far_m = options.log_scale ? *near_m * 1.5 : *near_m + std::max(0.5, 0.05 * std::abs(*near_m));
    }
  }
  return DepthRange{*near_m, *far_m, options.log_scale};
}

cv::Mat DepthColourImage(const ContextMaps& maps, const DepthColourOptions& options,
                         std::optional<DepthRange>* range_used) {
  const std::vector<float>& values = DepthValues(maps, options);
  const std::optional<DepthRange> range = ChooseDepthRange(maps, options);
  if (range_used) *range_used = range;
  cv::Mat out(maps.height, maps.width, CV_8UC3, cv::Scalar::all(0));
  if (!range) return out;
  const cv::Mat& lut = ColourMapLut(options.colour_map);
  const auto* colours = lut.ptr<cv::Vec3b>(0);
  for (int v = 0; v < maps.height; ++v) {
    auto* row = out.ptr<cv::Vec3b>(v);
    const float* d = values.data() + static_cast<size_t>(v) * maps.width;
    for (int u = 0; u < maps.width; ++u) {
      // With a log scale depths <= 0 cannot be placed; they are shown at the near end.
      if (std::isfinite(d[u])) row[u] = colours[ColourIndex(d[u], *range)];
    }
  }
  return out;
}

// -----------------------------------------------------------------------------------------------
// Normals.

cv::Mat DepthMillimetreImage(const ContextMaps& maps, int64_t* beyond_range) {
  RequireMap(maps, maps.depth_m.size(), 1, "depth");
  cv::Mat out(maps.height, maps.width, CV_16UC1);
  int64_t beyond = 0;
  for (int v = 0; v < maps.height; ++v) {
    auto* row = out.ptr<uint16_t>(v);
    const float* d = maps.depth_m.data() + static_cast<size_t>(v) * maps.width;
    for (int u = 0; u < maps.width; ++u) {
      const double depth_mm = std::round(1000.0 * static_cast<double>(d[u]));
      if (!std::isfinite(depth_mm) || d[u] <= 0.0f) {
        row[u] = 0;
      } else if (depth_mm > 65535.0) {
        row[u] = 0;
        ++beyond;
      } else {
        row[u] = static_cast<uint16_t>(std::max(1.0, depth_mm));  // 0 means no depth
      }
    }
  }
  if (beyond_range != nullptr) *beyond_range = beyond;
  return out;
}

cv::Mat NormalColourImage(const ContextMaps& maps) {
  RequireMap(maps, maps.normals_map.size(), 3, "normals_map");
  cv::Mat out(maps.height, maps.width, CV_8UC3, cv::Scalar::all(0));
  auto channel = [](float c) {
    return cv::saturate_cast<uint8_t>((std::clamp(c, -1.0f, 1.0f) + 1.0f) * 0.5f * 255.0f);
  };
  for (int v = 0; v < maps.height; ++v) {
    auto* row = out.ptr<cv::Vec3b>(v);
    const float* n = maps.normals_map.data() + static_cast<size_t>(v) * maps.width * 3;
    for (int u = 0; u < maps.width; ++u, n += 3) {
      const bool finite = std::isfinite(n[0]) && std::isfinite(n[1]) && std::isfinite(n[2]);
      if (!finite || (n[0] == 0.0f && n[1] == 0.0f && n[2] == 0.0f)) continue;
      row[u] = {channel(n[2]), channel(n[1]), channel(n[0])};  // B = up, G = north, R = east
    }
  }
  return out;
}

// -----------------------------------------------------------------------------------------------
// Contact sheet.

void ContactSheetOptions::Check() const {
  if (max_width_px < 480) {
    FailUsage("contact sheet: max_width_px must be at least 480 (got {})", max_width_px);
  }
  if (min_panel_width_px < 1) {
    FailUsage("contact sheet: min_panel_width_px must be positive (got {})", min_panel_width_px);
  }
  depth.Check();
}

cv::Mat ContactSheet(const ContextMaps& maps, const std::vector<LegendEntry>& legend,
                     const ContactSheetOptions& options) {
  options.Check();
  CheckSize(maps);
  CheckLegend(legend);
  const bool has_depth =
      HasMap(maps, (options.depth.use_range ? maps.range_m : maps.depth_m).size(), 1,
             options.depth.use_range ? "range_m" : "depth_m");
  const bool has_normals = HasMap(maps, maps.normals_map.size(), 3, "normals_map");
  const bool has_labels = HasMap(maps, maps.labels.size(), 1, "labels");

  // Panel size: the image's, shrunk to fit max_width_px or enlarged by a whole factor up to
  // min_panel_width_px.
  constexpr int kMargin = 24, kGap = 20;
  const int max_panel_w = (options.max_width_px - 2 * kMargin - 2 * kGap) / 3;
  int panel_w = maps.width;
  if (panel_w > max_panel_w) {
    panel_w = max_panel_w;
  } else if (panel_w < options.min_panel_width_px) {
    int factor = (options.min_panel_width_px + maps.width - 1) / maps.width;
    factor = std::max(1, std::min(factor, max_panel_w / maps.width));
    panel_w = maps.width * factor;
  }
  const double scale = static_cast<double>(panel_w) / maps.width;
  const int panel_h = std::max(1, static_cast<int>(std::lround(maps.height * scale)));
  const cv::Size panel_size(panel_w, panel_h);
  const int sheet_w = 2 * kMargin + 3 * panel_w + 2 * kGap;

  // Panels and the content under them.
  std::optional<DepthRange> range;
  cv::Mat depth_panel, normals_panel, labels_panel;
  if (has_depth) {
    depth_panel = FitPanel(DepthColourImage(maps, options.depth, &range), panel_size, false);
  } else {
    depth_panel = Placeholder(
        panel_size, options.depth.use_range ? "range not computed" : "depth not computed");
  }
  normals_panel = has_normals ? FitPanel(NormalColourImage(maps), panel_size, false)
                              : Placeholder(panel_size, "normals not computed");
  labels_panel = has_labels ? FitPanel(LabelColourImage(maps, legend), panel_size, true)
                            : Placeholder(panel_size, "labels not computed");

  std::vector<Swatch> label_items;
  if (has_labels) {
    std::array<size_t, 256> counts{};
    for (uint8_t id : maps.labels) ++counts[id];
    for (const LegendEntry& e : PresentLabels(maps, legend)) {
      const double share = static_cast<double>(counts[e.id]) / static_cast<double>(maps.Pixels());
      label_items.push_back(
          {BgrScalar(e.rgb), fmt::format("{} {}", PrintableAscii(e.name), FormatShare(share))});
    }
  }
  std::vector<Swatch> normal_items;
  if (has_normals) {
    const std::pair<const char*, std::array<float, 3>> kDirections[] = {{"up", {0, 0, 1}},
                                                                        {"east", {1, 0, 0}},
                                                                        {"west", {-1, 0, 0}},
                                                                        {"north", {0, 1, 0}},
                                                                        {"south", {0, -1, 0}}};
    for (const auto& [name, n] : kDirections) {
      auto c = [](float x) { return std::round((x + 1.0f) * 0.5f * 255.0f); };
      normal_items.push_back({cv::Scalar(c(n[2]), c(n[1]), c(n[0])), name});
    }
  }

  // Vertical layout.
  const int title_h = LineHeight(kTitleStyle), small_h = LineHeight(kSmallStyle);
  const int caption_h = LineHeight(kCaptionStyle);
  constexpr int kBarHeight = 14;
  const int y_title = kMargin;
  const int y_subtitle = y_title + title_h + 6;
  const int y_caption = y_subtitle + small_h + 18;
  const int y_panel = y_caption + caption_h + 8;
  const int y_below = y_panel + panel_h + 12;
  const int depth_below_h = has_depth ? kBarHeight + 6 + small_h : 0;
  const int below_h = std::max({depth_below_h, LayoutSwatches(normal_items, panel_w, {}, nullptr),
                                LayoutSwatches(label_items, panel_w, {}, nullptr)});
  const int sheet_h = y_below + below_h + kMargin;

  cv::Mat sheet(sheet_h, sheet_w, CV_8UC3, kBackground);
  const int content_w = sheet_w - 2 * kMargin;
  const std::string title = options.title.empty() ? "context maps" : PrintableAscii(options.title);
  DrawText(sheet, FitText(title, kTitleStyle, content_w), {kMargin, y_title}, kTitleStyle);
  std::string subtitle = fmt::format("{} x {} px", maps.width, maps.height);
  if (panel_w != maps.width) subtitle += fmt::format(", shown at {:.0f}%", 100.0 * scale);
  if (HasMap(maps, maps.feature_ids.size(), 1, "feature_ids")) {
    const auto hits = std::count_if(maps.feature_ids.begin(), maps.feature_ids.end(),
                                    [](int64_t id) { return id >= 0; });
    subtitle += fmt::format(", the model covers {} of the image",
                            FormatShare(static_cast<double>(hits) / maps.Pixels()));
  }
  DrawText(sheet, FitText(subtitle, kSmallStyle, content_w), {kMargin, y_subtitle}, kSmallStyle);

  // Captions: the long form where it fits, else the short one.
  const bool turbo = options.depth.colour_map == DepthColourMap::kTurbo;
  const std::string depth_name = options.depth.use_range ? "range" : "depth";
  const std::string log_note = options.depth.log_scale ? ", log scale" : "";
  const std::pair<std::string, std::string> captions[3] = {
      {fmt::format("{}{}, {} near / {} far", depth_name, log_note, turbo ? "red" : "yellow",
                   turbo ? "blue" : "purple"),
       depth_name + (options.depth.log_scale ? " (log)" : "")},
      {"normals (R east, G north, B up)", "normals"},
      {"labels", "labels"}};
  const cv::Mat* panels[3] = {&depth_panel, &normals_panel, &labels_panel};
  for (int i = 0; i < 3; ++i) {
    const int x = kMargin + i * (panel_w + kGap);
    const auto& [long_caption, short_caption] = captions[i];
    const std::string caption = TextSize(long_caption, kCaptionStyle).width <= panel_w
                                    ? long_caption
                                    : FitText(short_caption, kCaptionStyle, panel_w);
    DrawText(sheet, caption, {x, y_caption}, kCaptionStyle);
    panels[i]->copyTo(sheet(cv::Rect(x, y_panel, panel_w, panel_h)));
    cv::rectangle(sheet, cv::Rect(x - 1, y_panel - 1, panel_w + 2, panel_h + 2), kFrame, 1);
  }

  // Under the depth panel: the colour bar with metres at its ends and in the middle.
  if (has_depth) {
    const int x = kMargin;
    if (range) {
      ColourBar(panel_w, kBarHeight, *range, options.depth.colour_map)
          .copyTo(sheet(cv::Rect(x, y_below, panel_w, kBarHeight)));
      cv::rectangle(sheet, cv::Rect(x - 1, y_below - 1, panel_w + 2, kBarHeight + 2), kFrame, 1);
      const double mid = range->log_scale ? std::sqrt(range->near_m * range->far_m)
                                          : 0.5 * (range->near_m + range->far_m);
      const std::string left = FormatMetres(range->near_m), right = FormatMetres(range->far_m);
      const std::string centre = FormatMetres(mid);
      const int ty = y_below + kBarHeight + 6;
      DrawText(sheet, left, {x, ty}, kSmallStyle);
      DrawText(sheet, right, {x + panel_w - TextSize(right, kSmallStyle).width, ty}, kSmallStyle);
      const int cw = TextSize(centre, kSmallStyle).width;
      if (cw + TextSize(left, kSmallStyle).width + TextSize(right, kSmallStyle).width + 24 <
          panel_w) {
        DrawText(sheet, centre, {x + (panel_w - cw) / 2, ty}, kSmallStyle);
        cv::line(sheet, {x + panel_w / 2, y_below + kBarHeight - 4},
                 {x + panel_w / 2, y_below + kBarHeight}, kInk, 1);
      }
    } else {
      DrawText(sheet, "no pixel has a depth", {x, y_below}, kSmallStyle);
    }
  }
  LayoutSwatches(normal_items, panel_w, {kMargin + panel_w + kGap, y_below}, &sheet);
  LayoutSwatches(label_items, panel_w, {kMargin + 2 * (panel_w + kGap), y_below}, &sheet);
  return sheet;
}

// -----------------------------------------------------------------------------------------------
// Writers.

namespace {

// Writes `mem` (an in-memory dataset) to `path` as PNG by GDAL's PNG driver (libpng), through a
// temporary file renamed onto `path`.
void CopyToPng(const fs::path& path, GDALDataset* mem, GdalErrors& errors) {
  const std::string where = path.string();
  GDALDriver* png = GetGDALDriverManager()->GetDriverByName("PNG");
  if (png == nullptr) Fail("cannot write PNG {}: GDAL has no PNG driver", where);
  PendingFile pending(path, "PNG");
  CPLStringList create_options;
  create_options.SetNameValue("ZLEVEL", "1");  // fast, as OpenCV's default
  {
    DatasetPtr out(png->CreateCopy(pending.temp().c_str(), mem, FALSE, create_options.List(),
                                   nullptr, nullptr));
    if (!out) Fail("cannot write PNG {}: {}", where, errors.Message("GDAL cannot write it"));
  }
  if (errors.failed()) Fail("cannot write PNG {}: {}", where, errors.Message(""));
  pending.Commit();
}

DatasetPtr MemDataset(const fs::path& path, int width, int height, int bands, GDALDataType type,
                      GdalErrors& errors) {
  RegisterGdalDrivers();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  if (mem == nullptr) Fail("cannot write PNG {}: GDAL has no MEM driver", path.string());
  DatasetPtr ds(mem->Create("", width, height, bands, type, nullptr));
  if (!ds) Fail("cannot write PNG {}: {}", path.string(), errors.Message("GDAL cannot create it"));
  return ds;
}

}  // namespace

void WritePng(const fs::path& path, const cv::Mat& image) {
  if (image.empty()) Fail("cannot write PNG {}: the image is empty", path.string());
  if ((image.depth() != CV_8U && image.depth() != CV_16U) ||
      (image.channels() != 1 && image.channels() != 3 && image.channels() != 4)) {
    Fail(
        "cannot write PNG {}: {} channels of OpenCV depth {} (PNG takes 8 or 16 bit, 1, 3 or 4 "
        "channels)",
        path.string(), image.channels(), image.depth());
  }
  // A copy of an in-memory dataset; OpenCV's channel order is B, G, R(, A) and PNG's R, G, B(, A).
  GdalErrors errors;
  const cv::Mat pixels = image.isContinuous() ? image : image.clone();
  const int bands = pixels.channels();
  const GDALDataType type = pixels.depth() == CV_8U ? GDT_Byte : GDT_UInt16;
  DatasetPtr ds = MemDataset(path, pixels.cols, pixels.rows, bands, type, errors);
  int band_map[4] = {1, 2, 3, 4};
  if (bands >= 3) std::swap(band_map[0], band_map[2]);
  const GSpacing pixel_space = static_cast<GSpacing>(pixels.elemSize());
  if (ds->RasterIO(GF_Write, 0, 0, pixels.cols, pixels.rows, const_cast<uint8_t*>(pixels.data),
                   pixels.cols, pixels.rows, type, bands, band_map, pixel_space,
                   static_cast<GSpacing>(pixels.step[0]), static_cast<GSpacing>(pixels.elemSize1()),
                   nullptr) != CE_None) {
    Fail("cannot write PNG {}: {}", path.string(), errors.Message("copying the pixels failed"));
  }
  CopyToPng(path, ds.get(), errors);
}

void WriteLabelPng(const fs::path& path, const ContextMaps& maps,
                   const std::vector<LegendEntry>& legend) {
  RequireMap(maps, maps.labels.size(), 1, "labels");
  CheckLegend(legend);
  GdalErrors errors;
  DatasetPtr ds = MemDataset(path, maps.width, maps.height, 1, GDT_Byte, errors);
  GDALRasterBand* band = ds->GetRasterBand(1);
  GDALColorTable palette(GPI_RGB);
  for (int id = 0; id < 256; ++id) {
    const GDALColorEntry black{0, 0, 0, 255};
    palette.SetColorEntry(id, &black);
  }
  for (const LegendEntry& e : legend) {
    const GDALColorEntry colour{e.rgb[0], e.rgb[1], e.rgb[2], 255};
    palette.SetColorEntry(e.id, &colour);
  }
  if (band->SetColorTable(&palette) != CE_None ||
      band->SetColorInterpretation(GCI_PaletteIndex) != CE_None) {
    Fail("cannot write PNG {}: {}", path.string(), errors.Message("setting the palette failed"));
  }
  if (band->RasterIO(GF_Write, 0, 0, maps.width, maps.height,
                     const_cast<uint8_t*>(maps.labels.data()), maps.width, maps.height, GDT_Byte, 0,
                     0, nullptr) != CE_None) {
    Fail("cannot write PNG {}: {}", path.string(), errors.Message("copying the pixels failed"));
  }
  CopyToPng(path, ds.get(), errors);
}

void GeoTiffOptions::Check() const {
  if (deflate_level < 1 || deflate_level > 9) {
    FailUsage("GeoTIFF: deflate_level must be 1..9 (got {})", deflate_level);
  }
}

void WriteGeoTiff(const fs::path& path, const float* data, int width, int height, int bands,
                  const GeoTiffOptions& options) {
  WriteGeoTiffImpl(path, data, width, height, bands, options);
}

void WriteGeoTiff(const fs::path& path, const uint8_t* data, int width, int height, int bands,
                  const GeoTiffOptions& options) {
  WriteGeoTiffImpl(path, data, width, height, bands, options);
}

void WriteGeoTiff(const fs::path& path, const int32_t* data, int width, int height, int bands,
                  const GeoTiffOptions& options) {
  WriteGeoTiffImpl(path, data, width, height, bands, options);
}

void WriteGeoTiff(const fs::path& path, const int64_t* data, int width, int height, int bands,
                  const GeoTiffOptions& options) {
  WriteGeoTiffImpl(path, data, width, height, bands, options);
}

}  // namespace geolift::query
