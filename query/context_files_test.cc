// The files WriteContextFiles leaves for other tools, read back the way those tools read them:
// labels.png as an indexed PNG whose values are label ids, depth_mm.png as 16-bit millimetres,
// normals.tif with NaN (its NoData) where nothing is hit, feature_ids.tif as Int32. Read with GDAL,
// and with Python's Pillow (python3-pil) as segmentation and depth tools do.
#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <fstream>
#include <limits>
#include <memory>

#include "core/labels.h"
#include "core/process.h"
#include "query/context_output.h"

namespace geolift::query {
namespace {

namespace fs = std::filesystem;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

struct DatasetCloser {
  void operator()(GDALDataset* ds) const { GDALClose(GDALDataset::ToHandle(ds)); }
};
using DatasetPtr = std::unique_ptr<GDALDataset, DatasetCloser>;

DatasetPtr Open(const fs::path& path) {
  GDALAllRegister();
  return DatasetPtr(
      GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY, nullptr, nullptr));
}

class ContextFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("geolift_context_files_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    // 4 x 2 px: pixel 0 hits nothing (sky), the others a building, a lawn, water; 7 at 70 m.
    maps_.Allocate(4, 2);
    const float depth[8] = {kNaN, 1.0f, 2.5f, 12.3456f, 0.0004f, 30.0f, 65.6f, 70.0f};
    const uint8_t labels[8] = {5, 1, 2, 4, 1, 1, 3, 3};
    const int64_t ids[8] = {-1, 7, 8, 9, 7, 7, 2147483647, 10};
    for (int i = 0; i < 8; ++i) {
      maps_.depth_m[i] = depth[i];
      maps_.range_m[i] = depth[i];
      maps_.labels[i] = labels[i];
      maps_.feature_ids[i] = ids[i];
      if (i > 0) maps_.normals_map[3 * i + 2] = 1.0f;  // up; pixel 0 stays 0 (no hit)
    }
    for (const LabelInfo& l : CanonicalLabels()) {
      legend_.names[l.id] = l.name;
      legend_.colours[l.id] = l.rgb;
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  void Write(ArrayFormat format) {
    ContextWriteOptions options;
    options.format = format;
    options.sync_files = false;
    WriteContextFiles(dir_, maps_, legend_, nlohmann::json::object(), options, "test");
  }

  fs::path dir_;
  ContextMaps maps_;
  LabelLegend legend_;
};

TEST_F(ContextFilesTest, LabelsPngIsIndexedWithLabelIdsAndTheLabelColours) {
  Write(ArrayFormat::kNpy);
  DatasetPtr ds = Open(dir_ / "labels.png");
  ASSERT_TRUE(ds);
  ASSERT_EQ(ds->GetRasterCount(), 1);
  GDALRasterBand* band = ds->GetRasterBand(1);
  EXPECT_EQ(band->GetRasterDataType(), GDT_Byte);
  EXPECT_EQ(band->GetColorInterpretation(), GCI_PaletteIndex);
  const GDALColorTable* palette = band->GetColorTable();
  ASSERT_NE(palette, nullptr);
  for (const LabelInfo& l : CanonicalLabels()) {
    const GDALColorEntry* c = palette->GetColorEntry(l.id);
    ASSERT_NE(c, nullptr) << l.name;
    EXPECT_EQ(c->c1, l.rgb[0]) << l.name;
    EXPECT_EQ(c->c2, l.rgb[1]) << l.name;
    EXPECT_EQ(c->c3, l.rgb[2]) << l.name;
  }
  uint8_t values[8] = {};
  ASSERT_EQ(band->RasterIO(GF_Read, 0, 0, 4, 2, values, 4, 2, GDT_Byte, 0, 0, nullptr), CE_None);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(values[i], maps_.labels[i]) << "pixel " << i;
}

TEST_F(ContextFilesTest, DepthMmPngHoldsMillimetresAndZeroWithoutDepth) {
  Write(ArrayFormat::kNpy);
  DatasetPtr ds = Open(dir_ / "depth_mm.png");
  ASSERT_TRUE(ds);
  ASSERT_EQ(ds->GetRasterCount(), 1);
  EXPECT_EQ(ds->GetRasterBand(1)->GetRasterDataType(), GDT_UInt16);
  uint16_t mm[8] = {};
  ASSERT_EQ(
      ds->GetRasterBand(1)->RasterIO(GF_Read, 0, 0, 4, 2, mm, 4, 2, GDT_UInt16, 0, 0, nullptr),
      CE_None);
  // No hit, 1 m, 2.5 m, 12.346 m, 0.4 mm (kept as 1 mm: 0 would say no depth), 30 m, then 65.6 m
  // and 70 m, beyond the 65.535 m that 16 bits of millimetres hold: no depth.
  const uint16_t expected[8] = {0, 1000, 2500, 12346, 1, 30000, 0, 0};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(mm[i], expected[i]) << "pixel " << i;
  std::ifstream in(dir_ / "context.json");
  const nlohmann::json context = nlohmann::json::parse(in);
  EXPECT_EQ(context["depth_mm_png"]["pixels_beyond_max_depth"], 2);
  EXPECT_EQ(context["depth_mm_png"]["metres_per_unit"], 0.001);
}

TEST_F(ContextFilesTest, NormalsTifHasNaNWhereNothingIsHitAndFeatureIdsAreInt32) {
  Write(ArrayFormat::kTiff);
  DatasetPtr normals = Open(dir_ / "normals.tif");
  ASSERT_TRUE(normals);
  ASSERT_EQ(normals->GetRasterCount(), 3);
  for (int b = 1; b <= 3; ++b) {
    int has_nodata = 0;
    EXPECT_TRUE(std::isnan(normals->GetRasterBand(b)->GetNoDataValue(&has_nodata)));
    EXPECT_TRUE(has_nodata);
    float values[8] = {};
    ASSERT_EQ(normals->GetRasterBand(b)->RasterIO(GF_Read, 0, 0, 4, 2, values, 4, 2, GDT_Float32, 0,
                                                  0, nullptr),
              CE_None);
    EXPECT_TRUE(std::isnan(values[0])) << "band " << b << ": no surface, NoData";
    for (int i = 1; i < 8; ++i) EXPECT_EQ(values[i], b == 3 ? 1.0f : 0.0f) << "band " << b;
  }
  DatasetPtr ids = Open(dir_ / "feature_ids.tif");
  ASSERT_TRUE(ids);
  GDALRasterBand* band = ids->GetRasterBand(1);
  EXPECT_EQ(band->GetRasterDataType(), GDT_Int32);
  int has_nodata = 0;
  EXPECT_EQ(band->GetNoDataValue(&has_nodata), -1.0);
  EXPECT_TRUE(has_nodata);
  int32_t values[8] = {};
  ASSERT_EQ(band->RasterIO(GF_Read, 0, 0, 4, 2, values, 4, 2, GDT_Int32, 0, 0, nullptr), CE_None);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(values[i], maps_.feature_ids[i]) << "pixel " << i;
}

TEST_F(ContextFilesTest, FeatureIdsTifStaysInt64WhenAnIdNeedsIt) {
  maps_.feature_ids[3] = int64_t{1} << 40;
  Write(ArrayFormat::kTiff);
  DatasetPtr ids = Open(dir_ / "feature_ids.tif");
  ASSERT_TRUE(ids);
  EXPECT_EQ(ids->GetRasterBand(1)->GetRasterDataType(), GDT_Int64);
  int64_t values[8] = {};
  ASSERT_EQ(
      ids->GetRasterBand(1)->RasterIO(GF_Read, 0, 0, 4, 2, values, 4, 2, GDT_Int64, 0, 0, nullptr),
      CE_None);
  EXPECT_EQ(values[3], int64_t{1} << 40);
}

// Pillow is what most segmentation and depth code opens images with.
TEST_F(ContextFilesTest, PillowReadsLabelIdsDepthMillimetresAndFeatureIds) {
  ASSERT_TRUE(fs::exists("/usr/bin/python3"));
  Write(ArrayFormat::kNpy);
  ContextWriteOptions tiff;
  tiff.format = ArrayFormat::kTiff;
  tiff.sync_files = false;
  WriteContextFiles(dir_ / "tiff", maps_, legend_, nlohmann::json::object(), tiff, "test");
  const std::string script = R"(
import sys
from PIL import Image
d = sys.argv[1]
labels = Image.open(d + '/labels.png')
assert labels.mode == 'P', labels.mode
print('labels', list(labels.getdata()))
print('building_rgb', labels.getpalette()[3:6])
depth = Image.open(d + '/depth_mm.png')
print('depth_mm', depth.mode, list(depth.getdata()))
ids = Image.open(d + '/tiff/feature_ids.tif')
print('feature_ids', ids.mode, list(ids.getdata()))
)";
  RunOptions run;
  run.split_stderr = true;
  const RunResult r = RunProcess({"/usr/bin/python3", "-c", script, dir_.string()}, run);
  ASSERT_EQ(r.exit_code, 0) << r.output << r.error_output
                            << "\n(python3-pil is a test dependency: scripts/install-deps.sh)";
  const std::array<uint8_t, 3> building = CanonicalLabels()[1].rgb;
  EXPECT_NE(r.output.find("labels [5, 1, 2, 4, 1, 1, 3, 3]"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("building_rgb [" + std::to_string(building[0]) + ", " +
                          std::to_string(building[1]) + ", " + std::to_string(building[2]) + "]"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("[0, 1000, 2500, 12346, 1, 30000, 0, 0]"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("feature_ids I [-1, 7, 8, 9, 7, 7, 2147483647, 10]"), std::string::npos)
      << r.output;
}

}  // namespace
}  // namespace geolift::query
