// Colour images, contact sheet, PNG and GeoTIFF writers of ContextMaps: real files in a temporary
// directory, read back with OpenCV and GDAL. One suite named after the file, so that
// `ctest -R images` selects these tests.
#include "query/context_images.h"

#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/labels.h"

namespace geolift::query {
namespace {

namespace fs = std::filesystem;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "none";
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    path_ =
        fs::temp_directory_path() / ("geolift_images_" + name + "_" + std::to_string(::getpid()) +
                                     "_" + std::to_string(counter++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  fs::path operator/(const std::string& name) const { return path_ / name; }
  // The names in the directory (to see that no temporary file is left behind).
  std::vector<std::string> Names() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(path_)) names.push_back(e.path().filename());
    std::sort(names.begin(), names.end());
    return names;
  }

 private:
  fs::path path_;
};

template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const geolift::Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a geolift::Error";
  return "";
}

cv::Vec3b BgrOf(const std::array<uint8_t, 3>& rgb) { return {rgb[2], rgb[1], rgb[0]}; }

const LegendEntry& EntryFor(const std::vector<LegendEntry>& legend, int id) {
  for (const LegendEntry& e : legend) {
    if (e.id == id) return e;
  }
  throw std::runtime_error("no legend entry " + std::to_string(id));
}

size_t CountColour(const cv::Mat& bgr, const cv::Vec3b& colour) {
  size_t n = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    for (int x = 0; x < bgr.cols; ++x) n += bgr.at<cv::Vec3b>(y, x) == colour;
  }
  return n;
}

// The index (0..255) of the colour map entry nearest to `c`.
int LutIndex(const cv::Vec3b& c, int cv_map) {
  cv::Mat ramp(1, 256, CV_8UC1), lut;
  for (int i = 0; i < 256; ++i) ramp.at<uint8_t>(0, i) = static_cast<uint8_t>(i);
  cv::applyColorMap(ramp, lut, cv_map);
  int best = -1;
  double best_d = 1e9;
  for (int i = 0; i < 256; ++i) {
    const double d = cv::norm(cv::Vec3d(lut.at<cv::Vec3b>(0, i)) - cv::Vec3d(c));
    if (d < best_d) best_d = d, best = i;
  }
  EXPECT_LT(best_d, 1e-9) << "colour not on the colour map";
  return best;
}

// ---------------------------------------------------------------------------------------------
// Legend and labels.

TEST(context_images, LegendIsCanonicalPlusExtras) {
  const std::vector<LegendEntry> legend = BuildLegend();
  ASSERT_EQ(legend.size(), CanonicalLabels().size());
  for (size_t i = 0; i < legend.size(); ++i) {
    EXPECT_EQ(legend[i].id, CanonicalLabels()[i].id);
    EXPECT_EQ(legend[i].name, CanonicalLabels()[i].name);
    EXPECT_EQ(legend[i].rgb, CanonicalLabels()[i].rgb);
  }
  const auto extended =
      BuildLegend({{7, "dirt", ColourForExtraLabel(7)}, {2, "lawn", {10, 200, 10}}});
  ASSERT_EQ(extended.size(), 7u);
  EXPECT_EQ(extended.back().name, "dirt");
  EXPECT_EQ(EntryFor(extended, 2).name, "lawn");  // replaced
  EXPECT_EQ(ErrorOf([] {
              BuildLegend({{300, "big", {}}});
            }),
            "legend: label id 300 (\"big\") is outside 0..255");
  EXPECT_EQ(ErrorOf([] {
              BuildLegend({{7, "a", {}}, {7, "b", {}}});
            }),
            "legend: label id 7 appears more than once");
  EXPECT_EQ(ErrorOf([] { BuildLegend({{8, "", {}}}); }), "legend: label id 8 has no name");
}

TEST(context_images, LabelPngReadBackHasTheLegendColours) {
  TempDir dir;
  ContextMaps maps;
  maps.Allocate(4, 3, false, false, false, true, false);
  // Rows: sky sky building building / plants pavement water unknown / 17 (not in legend) ...
  maps.labels = {5, 5, 1, 1, 2, 3, 4, 0, 17, 1, 2, 3};
  const auto legend = BuildLegend();
  const cv::Mat image = LabelColourImage(maps, legend);
  ASSERT_EQ(image.type(), CV_8UC3);
  const fs::path png = dir / "labels.png";
  WritePng(png, image);
  EXPECT_EQ(dir.Names(), std::vector<std::string>{"labels.png"});
  const cv::Mat back = cv::imread(png.string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(back.type(), CV_8UC3);
  ASSERT_EQ(back.cols, 4);
  ASSERT_EQ(back.rows, 3);
  for (int v = 0; v < 3; ++v) {
    for (int u = 0; u < 4; ++u) {
      const int id = maps.labels[v * 4 + u];
      const cv::Vec3b expected = id == 17 ? cv::Vec3b(0, 0, 0) : BgrOf(EntryFor(legend, id).rgb);
      EXPECT_EQ(back.at<cv::Vec3b>(v, u), expected) << "pixel " << u << "," << v << " id " << id;
    }
  }
  // Spelled out once in BGR: building is maroon (R 128), water pure blue, sky cyan.
  EXPECT_EQ(back.at<cv::Vec3b>(0, 2), cv::Vec3b(0, 0, 128));
  EXPECT_EQ(back.at<cv::Vec3b>(1, 2), cv::Vec3b(255, 0, 0));
  EXPECT_EQ(back.at<cv::Vec3b>(0, 0), cv::Vec3b(255, 255, 0));

  const auto present = PresentLabels(maps, legend);
  std::vector<int> ids;
  for (const auto& e : present) ids.push_back(e.id);
  EXPECT_EQ(ids, (std::vector<int>{0, 1, 2, 3, 4, 5, 17}));
  EXPECT_EQ(present.back().name, "label 17");
}

TEST(context_images, LabelImageRefusesMissingOrMisSizedLabels) {
  ContextMaps maps;
  maps.Allocate(4, 3, true, false, false, false, false);
  EXPECT_EQ(ErrorOf([&] { LabelColourImage(maps, BuildLegend()); }),
            "context maps: labels was not computed");
  maps.labels.assign(5, 1);
  EXPECT_EQ(ErrorOf([&] { LabelColourImage(maps, BuildLegend()); }),
            "context maps: labels has 5 values, expected 4 x 3 = 12");
}

// ---------------------------------------------------------------------------------------------
// Depth.

TEST(context_images, DepthNanIsBlackAndColoursAreMonotoneAlongTheMap) {
  ContextMaps maps;
  maps.Allocate(101, 1, true, false, false, false, false);
  for (int u = 0; u < 100; ++u) maps.depth_m[u] = 1.0f + u;  // 1 .. 100 m
  maps.depth_m[100] = kNaN;

  std::optional<DepthRange> range;
  const cv::Mat image = DepthColourImage(maps, {}, &range);
  ASSERT_TRUE(range);
  // 2nd and 98th percentile of 1..100 (linear interpolation between order statistics).
  EXPECT_NEAR(range->near_m, 2.98, 1e-9);
  EXPECT_NEAR(range->far_m, 98.02, 1e-9);
  EXPECT_FALSE(range->log_scale);
  EXPECT_EQ(image.at<cv::Vec3b>(0, 100), cv::Vec3b(0, 0, 0));

  // Along the depth ramp the colour map index never increases (near = warm = high index).
  int previous = 256;
  for (int u = 0; u < 100; ++u) {
    const int index = LutIndex(image.at<cv::Vec3b>(0, u), cv::COLORMAP_TURBO);
    EXPECT_LE(index, previous) << "at " << maps.depth_m[u] << " m";
    previous = index;
  }
  EXPECT_EQ(LutIndex(image.at<cv::Vec3b>(0, 0), cv::COLORMAP_TURBO), 255);  // clamped near
  EXPECT_EQ(LutIndex(image.at<cv::Vec3b>(0, 99), cv::COLORMAP_TURBO), 0);   // clamped far
  EXPECT_NE(image.at<cv::Vec3b>(0, 10), image.at<cv::Vec3b>(0, 60));
  // Near is warm: more red than blue; far is cold.
  EXPECT_GT(image.at<cv::Vec3b>(0, 5)[2], image.at<cv::Vec3b>(0, 5)[0]);
  EXPECT_GT(image.at<cv::Vec3b>(0, 95)[0], image.at<cv::Vec3b>(0, 95)[2]);

  // A given range, a log scale and viridis.
  DepthColourOptions options;
  options.near_m = 1.0;
  options.far_m = 100.0;
  options.log_scale = true;
  options.colour_map = DepthColourMap::kViridis;
  const cv::Mat log_image = DepthColourImage(maps, options, &range);
  EXPECT_DOUBLE_EQ(range->near_m, 1.0);
  EXPECT_DOUBLE_EQ(range->far_m, 100.0);
  EXPECT_TRUE(range->log_scale);
  EXPECT_EQ(LutIndex(log_image.at<cv::Vec3b>(0, 0), cv::COLORMAP_VIRIDIS), 255);
  EXPECT_EQ(LutIndex(log_image.at<cv::Vec3b>(0, 9), cv::COLORMAP_VIRIDIS), 128);  // 10 m: middle
  EXPECT_EQ(LutIndex(log_image.at<cv::Vec3b>(0, 99), cv::COLORMAP_VIRIDIS), 0);
  EXPECT_EQ(log_image.at<cv::Vec3b>(0, 100), cv::Vec3b(0, 0, 0));
}

TEST(context_images, DepthRangeEdgeCasesAndErrors) {
  ContextMaps maps;
  maps.Allocate(3, 1, true, true, false, false, false);
  // No finite depth: all black, no range.
  std::optional<DepthRange> range = DepthRange{};
  const cv::Mat black = DepthColourImage(maps, {}, &range);
  EXPECT_FALSE(range);
  EXPECT_EQ(cv::countNonZero(black.reshape(1)), 0);
  // One distinct depth: widened around it.
  maps.depth_m = {20.0f, 20.0f, kNaN};
  range = ChooseDepthRange(maps);
  ASSERT_TRUE(range);
  EXPECT_DOUBLE_EQ(range->near_m, 20.0);
  EXPECT_DOUBLE_EQ(range->far_m, 21.0);
  // range_m instead of depth_m.
  maps.range_m = {5.0f, 6.0f, 7.0f};
  DepthColourOptions options;
  options.use_range = true;
  options.low_percentile = 0;
  options.high_percentile = 100;
  range = ChooseDepthRange(maps, options);
  EXPECT_DOUBLE_EQ(range->near_m, 5.0);
  EXPECT_DOUBLE_EQ(range->far_m, 7.0);

  options = {};
  options.near_m = 10;
  options.far_m = 5;
  EXPECT_THROW(ChooseDepthRange(maps, options), UsageError);
  options = {};
  options.log_scale = true;
  options.near_m = 0;
  EXPECT_THROW(ChooseDepthRange(maps, options), UsageError);
  maps.depth_m.clear();
  EXPECT_EQ(ErrorOf([&] { DepthColourImage(maps); }), "context maps: depth_m was not computed");
}

// ---------------------------------------------------------------------------------------------
// Normals.

TEST(context_images, NormalAxesMapToRgbAndNoHitIsBlack) {
  ContextMaps maps;
  maps.Allocate(4, 1, false, false, true, false, false);
  maps.normals_map = {0, 0, 1, 1, 0, 0, 0, -1, 0, 0, 0, 0};  // up, east, south, no hit
  const cv::Mat image = NormalColourImage(maps);
  auto rgb = [&](int u) {
    const cv::Vec3b c = image.at<cv::Vec3b>(0, u);
    return cv::Vec3i(c[2], c[1], c[0]);
  };
  auto near = [](cv::Vec3i a, cv::Vec3i b) { return cv::norm(a - b, cv::NORM_INF) <= 1; };
  EXPECT_TRUE(near(rgb(0), {128, 128, 255})) << rgb(0);
  EXPECT_TRUE(near(rgb(1), {255, 128, 128})) << rgb(1);
  EXPECT_TRUE(near(rgb(2), {128, 0, 128})) << rgb(2);
  EXPECT_EQ(rgb(3), cv::Vec3i(0, 0, 0));
}

// ---------------------------------------------------------------------------------------------
// A synthetic street scene, ray cast analytically: a camera 1.7 m above a ground plane (road,
// lawns, a pond) looking north, slightly down, at two box buildings; sky above the horizon.

struct Box {
  double min[3], max[3];
  int64_t id;
};

ContextMaps SyntheticStreet(int width, int height) {
  ContextMaps maps;
  maps.Allocate(width, height);
  const double f = 0.8 * width, cx = width / 2.0, cy = height / 2.0;
  const double pitch = 6.0 * M_PI / 180.0;  // looking down
  const double centre[3] = {0.0, 0.0, 1.7};
  const double right[3] = {1, 0, 0}, forward[3] = {0, std::cos(pitch), -std::sin(pitch)};
  const double down[3] = {0, -std::sin(pitch), -std::cos(pitch)};
  const Box boxes[] = {{{6, 14, 0}, {18, 34, 12}, 10},
                       {{-16, 40, 0}, {-6, 58, 22}, 11},
                       {{-3, 90, 0}, {9, 110, 35}, 12}};
  const double kGroundExtent = 250.0;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const double xn = (u + 0.5 - cx) / f, yn = (v + 0.5 - cy) / f;
      double dir[3];
      for (int k = 0; k < 3; ++k) dir[k] = right[k] * xn + down[k] * yn + forward[k];
      double best_t = std::numeric_limits<double>::infinity();
      float normal[3] = {0, 0, 0};
      int label = dir[2] > 0 ? 5 : 0;  // sky above the horizon, else unknown
      int64_t feature = -1;
      if (dir[2] < 0) {  // the ground plane z = 0
        const double t = -centre[2] / dir[2];
        const double x = centre[0] + t * dir[0], y = centre[1] + t * dir[1];
        if (std::abs(x) < kGroundExtent && y < kGroundExtent) {
          best_t = t;
          normal[2] = 1;
          const bool pond = x > -30 && x < -8 && y > 20 && y < 38;
          label = pond ? 4 : std::abs(x) < 4.5 ? 3 : 2;
          feature = pond ? 3 : std::abs(x) < 4.5 ? 1 : 2;
        }
      }
      for (const Box& b : boxes) {  // slab test, entry face gives the normal
        double t0 = -std::numeric_limits<double>::infinity(), t1 = -t0;
        int axis = -1;
        double sign = 0;
        for (int k = 0; k < 3; ++k) {
          if (std::abs(dir[k]) < 1e-12) {
            if (centre[k] < b.min[k] || centre[k] > b.max[k]) t0 = t1 + 1;
            continue;
          }
          double ta = (b.min[k] - centre[k]) / dir[k], tb = (b.max[k] - centre[k]) / dir[k];
          const double s = ta < tb ? -1 : 1;  // entering through min face: normal -axis
          if (ta > tb) std::swap(ta, tb);
          if (ta > t0) t0 = ta, axis = k, sign = s;
          t1 = std::min(t1, tb);
        }
        if (axis >= 0 && t0 <= t1 && t0 > 0 && t0 < best_t) {
          best_t = t0;
          normal[0] = normal[1] = normal[2] = 0;
          normal[axis] = static_cast<float>(sign);
          label = 1;
          feature = b.id;
        }
      }
      const size_t i = static_cast<size_t>(v) * width + u;
      maps.labels[i] = static_cast<uint8_t>(label);
      if (std::isfinite(best_t)) {
        maps.depth_m[i] = static_cast<float>(best_t);  // forward component of dir is 1
        maps.range_m[i] = static_cast<float>(
            best_t * std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]));
        for (int k = 0; k < 3; ++k) maps.normals_map[3 * i + k] = normal[k];
        maps.feature_ids[i] = feature;
      }
    }
  }
  return maps;
}

TEST(context_images, ContactSheetFitsTheWidthAndShowsThePresentLabels) {
  const ContextMaps maps = SyntheticStreet(1600, 1000);
  const auto legend = BuildLegend({{9, "dirt", ColourForExtraLabel(9)}});
  ContactSheetOptions options;
  options.title = "img_0042.jpg";
  const cv::Mat sheet = ContactSheet(maps, legend, options);
  ASSERT_EQ(sheet.type(), CV_8UC3);
  EXPECT_LE(sheet.cols, options.max_width_px);
  EXPECT_GT(sheet.cols, options.max_width_px - 10);  // and uses it
  for (const LegendEntry& e : PresentLabels(maps, legend)) {
    if (e.id == 0) continue;  // black: also the no-depth colour
    EXPECT_GT(CountColour(sheet, BgrOf(e.rgb)), 100u) << e.name;
  }
  // The label panel is nearest-neighbour scaled: no blended label colours. The extra label does
  // not occur, so its swatch is not drawn.
  EXPECT_EQ(CountColour(sheet, BgrOf(ColourForExtraLabel(9))), 0u);

  options.max_width_px = 900;
  EXPECT_LE(ContactSheet(maps, legend, options).cols, 900);
  options.max_width_px = 100;
  EXPECT_THROW(ContactSheet(maps, legend, options), UsageError);
}

TEST(context_images, ContactSheetSmallImagesAndMissingMaps) {
  ContextMaps maps = SyntheticStreet(64, 40);
  maps.normals_map.clear();  // not computed: a grey panel
  const cv::Mat sheet = ContactSheet(maps, BuildLegend());
  EXPECT_LE(sheet.cols, 1800);
  EXPECT_GE(sheet.cols, 3 * 320);  // enlarged to readable panels
  EXPECT_GT(CountColour(sheet, BgrOf(EntryFor(BuildLegend(), 1).rgb)), 100u);
  maps.depth_m.clear();
  maps.labels.clear();
  EXPECT_NO_THROW(ContactSheet(maps, BuildLegend()));
  maps.labels.assign(3, 0);
  EXPECT_EQ(ErrorOf([&] { ContactSheet(maps, BuildLegend()); }),
            "context maps: labels has 3 values, expected 64 x 40 = 2560");
}

// Renders the example sheet; with GEOLIFT_CONTACT_SHEET_OUT=path it is also kept there to look at.
TEST(context_images, ContactSheetExampleStreetScene) {
  TempDir dir;
  const ContextMaps maps = SyntheticStreet(1280, 800);
  ContactSheetOptions options;
  options.title = "synthetic street: ground plane, road, lawns, pond and three box buildings";
  const cv::Mat sheet = ContactSheet(maps, BuildLegend(), options);
  WritePng(dir / "sheet.png", sheet);
  const cv::Mat back = cv::imread((dir / "sheet.png").string());
  ASSERT_FALSE(back.empty());
  EXPECT_EQ(cv::norm(back, sheet, cv::NORM_INF), 0.0);
  if (const char* out = std::getenv("GEOLIFT_CONTACT_SHEET_OUT")) WritePng(out, sheet);
}

// ---------------------------------------------------------------------------------------------
// GeoTIFF.

struct DatasetCloser {
  void operator()(GDALDataset* ds) const { GDALClose(GDALDataset::ToHandle(ds)); }
};
using DatasetPtr = std::unique_ptr<GDALDataset, DatasetCloser>;

DatasetPtr OpenRaster(const fs::path& path) {
  GDALAllRegister();
  DatasetPtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  EXPECT_TRUE(ds) << path;
  return ds;
}

template <typename T>
std::vector<T> ReadAll(GDALDataset& ds, GDALDataType type) {
  const int w = ds.GetRasterXSize(), h = ds.GetRasterYSize(), bands = ds.GetRasterCount();
  std::vector<T> data(static_cast<size_t>(w) * h * bands);
  const GSpacing pixel = static_cast<GSpacing>(sizeof(T)) * bands;
  EXPECT_EQ(ds.RasterIO(GF_Read, 0, 0, w, h, data.data(), w, h, type, bands, nullptr, pixel,
                        pixel * w, sizeof(T), nullptr),
            CE_None);
  return data;
}

TEST(context_images, GeoTiffFloat32NormalsRoundTripBitExactly) {
  TempDir dir;
  const ContextMaps maps = SyntheticStreet(301, 259);  // 2 x 2 tiles, partly filled
  std::vector<float> normals = maps.normals_map;
  normals[5] = kNaN;
  normals[6] = -0.0f;
  normals[7] = std::numeric_limits<float>::denorm_min();
  const fs::path tif = dir / "normals.tif";
  WriteGeoTiff(tif, normals.data(), maps.width, maps.height, 3,
               {.band_descriptions = {"east", "north", "up"}});
  EXPECT_EQ(dir.Names(), std::vector<std::string>{"normals.tif"});  // no temp or .aux.xml
  DatasetPtr ds = OpenRaster(tif);
  ASSERT_TRUE(ds);
  EXPECT_STREQ(ds->GetDriver()->GetDescription(), "GTiff");
  EXPECT_EQ(ds->GetRasterXSize(), 301);
  EXPECT_EQ(ds->GetRasterYSize(), 259);
  ASSERT_EQ(ds->GetRasterCount(), 3);
  EXPECT_STREQ(ds->GetMetadataItem("COMPRESSION", "IMAGE_STRUCTURE"), "DEFLATE");
  EXPECT_STREQ(ds->GetMetadataItem("INTERLEAVE", "IMAGE_STRUCTURE"), "PIXEL");
  const char* names[] = {"east", "north", "up"};
  for (int b = 1; b <= 3; ++b) {
    GDALRasterBand* band = ds->GetRasterBand(b);
    EXPECT_EQ(band->GetRasterDataType(), GDT_Float32);
    EXPECT_STREQ(band->GetDescription(), names[b - 1]);
    int block_w = 0, block_h = 0;
    band->GetBlockSize(&block_w, &block_h);
    EXPECT_EQ(block_w, 256);
    EXPECT_EQ(block_h, 256);
    int has_nodata = 0;
    EXPECT_TRUE(std::isnan(band->GetNoDataValue(&has_nodata)));
    EXPECT_TRUE(has_nodata);
  }
  const std::vector<float> back = ReadAll<float>(*ds, GDT_Float32);
  ASSERT_EQ(back.size(), normals.size());
  EXPECT_EQ(std::memcmp(back.data(), normals.data(), normals.size() * sizeof(float)), 0);
}

TEST(context_images, GeoTiffDepthInt64AndUint8RoundTrip) {
  TempDir dir;
  const ContextMaps maps = SyntheticStreet(120, 80);
  WriteGeoTiff(dir / "depth.tif", maps.depth_m.data(), maps.width, maps.height, 1,
               {.band_descriptions = {"depth_m"}});
  {
    DatasetPtr ds = OpenRaster(dir / "depth.tif");
    ASSERT_TRUE(ds);
    const auto back = ReadAll<float>(*ds, GDT_Float32);
    EXPECT_EQ(std::memcmp(back.data(), maps.depth_m.data(), back.size() * sizeof(float)), 0);
    EXPECT_GT(std::count_if(back.begin(), back.end(), [](float d) { return std::isnan(d); }), 0);
  }
  std::vector<int64_t> ids = maps.feature_ids;
  ids[0] = std::numeric_limits<int64_t>::max();
  ids[1] = std::numeric_limits<int64_t>::min();
  ids[2] = int64_t{1} << 53 | 1;  // not representable as a double
  WriteGeoTiff(dir / "ids.tif", ids.data(), maps.width, maps.height, 1);
  {
    DatasetPtr ds = OpenRaster(dir / "ids.tif");
    ASSERT_TRUE(ds);
    GDALRasterBand* band = ds->GetRasterBand(1);
    EXPECT_EQ(band->GetRasterDataType(), GDT_Int64);
    int has_nodata = 0;
    EXPECT_EQ(band->GetNoDataValueAsInt64(&has_nodata), -1);
    EXPECT_TRUE(has_nodata);
    EXPECT_EQ(ReadAll<int64_t>(*ds, GDT_Int64), ids);
  }
  WriteGeoTiff(dir / "labels.tif", maps.labels.data(), maps.width, maps.height, 1);
  {
    DatasetPtr ds = OpenRaster(dir / "labels.tif");
    ASSERT_TRUE(ds);
    GDALRasterBand* band = ds->GetRasterBand(1);
    EXPECT_EQ(band->GetRasterDataType(), GDT_Byte);
    int has_nodata = 1;
    band->GetNoDataValue(&has_nodata);
    EXPECT_FALSE(has_nodata);
    EXPECT_EQ(ReadAll<uint8_t>(*ds, GDT_Byte), maps.labels);
  }
  // Rewriting replaces the file.
  std::vector<uint8_t> ones(maps.labels.size(), 1);
  WriteGeoTiff(dir / "labels.tif", ones.data(), maps.width, maps.height, 1);
  {
    DatasetPtr ds = OpenRaster(dir / "labels.tif");
    ASSERT_TRUE(ds);
    EXPECT_EQ(ReadAll<uint8_t>(*ds, GDT_Byte), ones);
  }
  EXPECT_EQ(dir.Names(), (std::vector<std::string>{"depth.tif", "ids.tif", "labels.tif"}));
}

// ---------------------------------------------------------------------------------------------
// Write failures.

TEST(context_images, WriteFailuresNameThePathAndLeaveNothing) {
  TempDir dir;
  { std::ofstream(dir / "file") << "not a directory"; }
  const fs::path bad = dir / "file" / "out.png";  // ENOTDIR, even for root
  const cv::Mat image(4, 4, CV_8UC3, cv::Scalar(1, 2, 3));
  std::string message = ErrorOf([&] { WritePng(bad, image); });
  EXPECT_NE(message.find(bad.string()), std::string::npos) << message;
  EXPECT_NE(message.find("Not a directory"), std::string::npos) << message;

  const fs::path bad_tif = dir / "missing" / "out.tif";
  const std::vector<float> data(16, 1.0f);
  message = ErrorOf([&] { WriteGeoTiff(bad_tif, data.data(), 4, 4, 1); });
  EXPECT_NE(message.find("cannot write GeoTIFF " + bad_tif.string()), std::string::npos) << message;

  // A directory in the way of the rename.
  fs::create_directory(dir / "taken.png");
  fs::create_directory(dir / "taken.png" / "child");
  message = ErrorOf([&] { WritePng(dir / "taken.png", image); });
  EXPECT_NE(message.find((dir / "taken.png").string()), std::string::npos) << message;
  message = ErrorOf([&] { WriteGeoTiff(dir / "taken.png", data.data(), 4, 4, 1); });
  EXPECT_NE(message.find((dir / "taken.png").string()), std::string::npos) << message;

  EXPECT_EQ(ErrorOf([&] { WritePng(dir / "empty.png", cv::Mat()); }),
            fmt::format("cannot write PNG {}: the image is empty", (dir / "empty.png").string()));
  EXPECT_EQ(ErrorOf([&] {
              WriteGeoTiff(dir / "n.tif", data.data(), 4, 4, 3, {.band_descriptions = {"a"}});
            }),
            fmt::format("cannot write GeoTIFF {}: 1 band descriptions for 3 bands",
                        (dir / "n.tif").string()));
  EXPECT_EQ(ErrorOf([&] { WriteGeoTiff(dir / "z.tif", data.data(), 0, 4, 1); }),
            fmt::format("cannot write GeoTIFF {}: invalid size 0 x 4 px x 1 bands",
                        (dir / "z.tif").string()));
  // Only what was there before: no temporary files.
  EXPECT_EQ(dir.Names(), (std::vector<std::string>{"file", "taken.png"}));
}

}  // namespace
}  // namespace geolift::query
