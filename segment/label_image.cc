#include "segment/label_image.h"

#include <gdal_priv.h>

#include "core/error.h"
#include "core/input_file.h"
#include "core/npy.h"
#include "ingest/gdal_util.h"
#include "query/context_files.h"

namespace geolift::segment {
namespace {

LabelImage ReadNpyLabels(const std::filesystem::path& path) {
  const NpyArray a = ReadNpy(path);
  std::vector<size_t> shape;
  for (size_t n : a.shape)
    if (n != 1) shape.push_back(n);
  if (shape.size() != 2) Fail("{}: shape {} is not H x W", path.string(), NpyShapeText(a.shape));
  LabelImage out{static_cast<int>(shape[1]), static_cast<int>(shape[0]), {}};
  const std::vector<int64_t> ids = a.AsInt64();
  out.ids.resize(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0 || ids[i] > 255)
      Fail("{}: element {} is {}, not a label id in 0..255", path.string(), i, ids[i]);
    out.ids[i] = static_cast<uint8_t>(ids[i]);
  }
  return out;
}

LabelImage ReadRasterLabels(const std::filesystem::path& path) {
  ingest::InitGdal();
  ingest::GdalErrorCapture errors;
  const char* const drivers[] = {"PNG", "GTiff", "BMP", nullptr};
  ingest::DatasetPtr ds(GDALDataset::FromHandle(
      GDALOpenEx(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY, drivers, nullptr, nullptr)));
  if (!ds)
    Fail("{}: not a label image (PNG or TIFF){}", path.string(),
         errors.Failures().empty() ? "" : ": " + errors.Failures());
  if (ds->GetRasterCount() != 1 || ds->GetRasterBand(1)->GetRasterDataType() != GDT_Byte)
    Fail("{}: a label image has one 8-bit band of ids (grey or indexed), not {} band(s)",
         path.string(), ds->GetRasterCount());
  LabelImage out{ds->GetRasterXSize(), ds->GetRasterYSize(), {}};
  out.ids.resize(static_cast<size_t>(out.width) * static_cast<size_t>(out.height));
  if (ds->GetRasterBand(1)->RasterIO(GF_Read, 0, 0, out.width, out.height, out.ids.data(),
                                     out.width, out.height, GDT_Byte, 0, 0, nullptr) != CE_None)
    Fail("{}: cannot read its pixels: {}", path.string(), errors.Failures());
  return out;
}

}  // namespace

LabelImage ReadLabelImage(const std::filesystem::path& path) {
  RequireRegularFile(path);
  return path.extension() == ".npy" ? ReadNpyLabels(path) : ReadRasterLabels(path);
}

void WriteLabelImage(const std::filesystem::path& path, const LabelImage& labels) {
  const std::string ext = path.extension().string();
  if (ext == ".npy") {
    WriteNpy(path, labels.ids,
             {static_cast<size_t>(labels.height), static_cast<size_t>(labels.width)});
  } else if (ext == ".png") {
    query::ContextMaps maps;
    maps.width = labels.width;
    maps.height = labels.height;
    maps.labels = labels.ids;
    query::WriteLabelPng(path, maps, query::BuildLegend());
  } else {
    FailUsage("{}: write labels as .npy or .png", path.string());
  }
}

}  // namespace geolift::segment
