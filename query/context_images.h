// Pictures and GIS rasters of ContextMaps for people and GIS tools: colour images of labels, depth
// and normals, a contact sheet with title, colour bar and legend, and PNG / GeoTIFF writers that
// write to a temporary file next to the target and rename it (no half-written files).
//
// The images are cv::Mat (CV_8UC3, BGR as OpenCV uses it); include <opencv2/core.hpp> where they
// are handled. This header only declares cv::Mat so that OpenCV stays out of geolift's headers.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "query/context_maps.h"

namespace cv {
class Mat;
}  // namespace cv

namespace geolift::query {

struct LegendEntry {
  int id = 0;  // label id as stored in ContextMaps::labels: 0..255
  std::string name;
  std::array<uint8_t, 3> rgb{};  // legend colour, R G B
};

// The canonical labels (core/labels.h: unknown, building, plants, pavement, water, sky) followed by
// `extra` (labels a label map adds, e.g. with ColourForExtraLabel(id) as colour). An extra entry
// with the id of a canonical one replaces it. Throws when an id is outside 0..255, a name is empty
// or `extra` has an id twice.
std::vector<LegendEntry> BuildLegend(const std::vector<LegendEntry>& extra = {});

// The legend entries of the label ids that occur in maps.labels, in id order. An id the legend
// lacks gets the entry {id, "label <id>", black}. Empty when maps.labels is empty.
std::vector<LegendEntry> PresentLabels(const ContextMaps& maps,
                                       const std::vector<LegendEntry>& legend);

// Every pixel in its label's legend colour (CV_8UC3, BGR); ids the legend lacks are black.
// Throws when maps.labels is empty or not width x height, or the legend has an id twice.
cv::Mat LabelColourImage(const ContextMaps& maps, const std::vector<LegendEntry>& legend);

enum class DepthColourMap {
  kTurbo,    // OpenCV's COLORMAP_TURBO: near dark red, through yellow and green, far dark blue
  kViridis,  // OpenCV's COLORMAP_VIRIDIS: near yellow, far dark purple
};

struct DepthColourOptions {
  // The depths at the near (warm) and far (cold) ends of the colour map; depths beyond them are
  // clamped. Missing: the low / high percentile of the finite (and, with log_scale, positive)
  // depths of the image.
  std::optional<double> near_m;
  std::optional<double> far_m;
  double low_percentile = 2.0;
  double high_percentile = 98.0;
  // Colours proportional to log(depth): more contrast near the camera.
  bool log_scale = false;
  // Colour ContextMaps::range_m (distance along the ray) instead of depth_m (z-depth).
  bool use_range = false;
  DepthColourMap colour_map = DepthColourMap::kTurbo;

  // Throws UsageError on non-finite or contradictory values (near >= far, non-positive ends with
  // log_scale, percentiles outside 0..100 or low >= high).
  void Check() const;
};

// The depth interval a colour map spans, for labelling a colour bar.
struct DepthRange {
  double near_m = 0.0;
  double far_m = 0.0;
  bool log_scale = false;
};

// The range DepthColourImage uses for `maps`: the options' ends where given, else percentiles.
// A degenerate interval (one distinct depth) is widened around it. nullopt when an end must come
// from the data and the image has no finite (positive, with log_scale) depth.
std::optional<DepthRange> ChooseDepthRange(const ContextMaps& maps,
                                           const DepthColourOptions& options = {});

// Depth (or range) through a perceptual colour map, near at the warm end (CV_8UC3, BGR); pixels
// without a finite depth are black. `range_used`, when given, receives the range (nullopt when no
// pixel has a depth; the image is then all black). Throws when the map is empty or mis-sized.
cv::Mat DepthColourImage(const ContextMaps& maps, const DepthColourOptions& options = {},
                         std::optional<DepthRange>* range_used = nullptr);

// Normals as colours: (n + 1) / 2 scaled to 0..255 with east -> R, north -> G, up -> B (CV_8UC3,
// BGR), so a flat ground is (128, 128, 255) in RGB. Pixels without a hit (zero or non-finite
// normal) are black. Throws when maps.normals_map is empty or not width x height x 3.
cv::Mat NormalColourImage(const ContextMaps& maps);

struct ContactSheetOptions {
  // The title line, usually the image name.
  std::string title;
  // The sheet is at most this wide: the panels are scaled down (INTER_AREA for depth and normals,
  // nearest neighbour for labels) to fit.
  int max_width_px = 1800;
  // Images narrower than this are enlarged (nearest neighbour) so that the panels stay readable,
  // within max_width_px.
  int min_panel_width_px = 320;
  DepthColourOptions depth;

  // Throws UsageError when max_width_px < 480 or min_panel_width_px < 1, or depth is invalid.
  void Check() const;
};

// depth | normals | labels side by side on a light background under a title line, with a colour
// bar in metres under the depth panel, a key to the normal colours and a legend (swatch, name and
// share of the image) of every label that occurs. Maps that are empty get a grey "not computed"
// panel. CV_8UC3, BGR. Throws when maps has no size or a non-empty map is mis-sized.
cv::Mat ContactSheet(const ContextMaps& maps, const std::vector<LegendEntry>& legend,
                     const ContactSheetOptions& options = {});

// Writes `image` (8 or 16 bit, 1, 3 or 4 channels) as PNG: encoded in memory, written to a
// temporary file in the same folder and renamed onto `path`. Throws Error naming `path` on failure
// and leaves no temporary file behind.
void WritePng(const std::filesystem::path& path, const cv::Mat& image);

struct GeoTiffOptions {
  // One description per band ("east", "north", "up" for normals; "depth_m", ...) or none.
  std::vector<std::string> band_descriptions;
  int deflate_level = 6;  // 1..9

  // Throws UsageError when deflate_level is outside 1..9.
  void Check() const;
};

// Writes a width x height raster of `bands` bands as a DEFLATE-compressed, pixel-interleaved,
// tiled (256 x 256) TIFF through GDAL's GTiff driver, without georeferencing (image space: pixel
// (u, v) is column u, row v). `data` is row-major and pixel-interleaved:
// data[(v * width + u) * bands + b], as ContextMaps::normals_map. Nodata: NaN for float32, -1 for
// int64, none for uint8. Written to a temporary file in the same folder and renamed onto `path`;
// throws Error naming `path` on failure.
void WriteGeoTiff(const std::filesystem::path& path, const float* data, int width, int height,
                  int bands, const GeoTiffOptions& options = {});
void WriteGeoTiff(const std::filesystem::path& path, const uint8_t* data, int width, int height,
                  int bands, const GeoTiffOptions& options = {});
void WriteGeoTiff(const std::filesystem::path& path, const int64_t* data, int width, int height,
                  int bands, const GeoTiffOptions& options = {});

}  // namespace geolift::query
