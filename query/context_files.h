// The context files made for other tools' conventions: depth as 16-bit millimetres, labels as an
// indexed PNG whose values are label ids, feature ids as Int32 GeoTIFF. Implemented with the other
// pictures and rasters in context_images.cc.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "query/context_images.h"

namespace geolift::query {

// The largest depth a 16-bit millimetre depth image holds: 65.535 m.
constexpr double kMaxDepthMillimetreImageM = 65.535;

// Depth as 16-bit millimetres (CV_16UC1), the convention of depth PNGs in KITTI-style and RGB-D
// data sets: value = round(1000 * depth_m), 0 where there is no depth. A depth beyond
// kMaxDepthMillimetreImageM cannot be stored and is 0 as well; `beyond_range`, when given,
// receives how many pixels that was. Throws when maps.depth_m is empty or mis-sized.
cv::Mat DepthMillimetreImage(const ContextMaps& maps, int64_t* beyond_range = nullptr);

// Writes maps.labels as an 8-bit indexed (palette) PNG: each pixel's value is its label id and the
// palette gives every id of `legend` its colour (256 entries; ids the legend lacks are black), so
// segmentation tools read the file as a label map and viewers show the colours. Written like
// WritePng. Throws when maps.labels is empty or mis-sized, or the legend has an id twice.
void WriteLabelPng(const std::filesystem::path& path, const ContextMaps& maps,
                   const std::vector<LegendEntry>& legend);

// WriteGeoTiff for int32 rasters (NoData -1): what OpenCV and Pillow read, unlike Int64.
void WriteGeoTiff(const std::filesystem::path& path, const int32_t* data, int width, int height,
                  int bands, const GeoTiffOptions& options = {});

}  // namespace geolift::query
