#include "cli/render_options.h"

#include <tbb/info.h>

#include "core/error.h"
#include "segment/seg_context.h"

namespace geolift::cli {

std::unique_ptr<tbb::global_control> CommonRenderOptions::Threads() const {
  if (jobs < 0)
    FailUsage("--jobs must be positive (0: all {} cores)", tbb::info::default_concurrency());
  if (jobs == 0) return nullptr;
  return std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                               static_cast<size_t>(jobs));
}

query::ContextWriteOptions CommonRenderOptions::WriteOptions() const {
  query::ContextWriteOptions w = settings.WriteOptions();
  if (!detections.empty() && !w.outputs.seg_features)
    FailUsage("--detections feeds the seg_features output: add it to --outputs");
  if (w.outputs.seg_features) {
    std::shared_ptr<const segment::DetectionsByImage> dets;
    if (!detections.empty())
      dets = std::make_shared<const segment::DetectionsByImage>(
          segment::ReadDetectionsFile(detections));
    w.seg_features_writer = segment::MakeSegFeaturesWriter(
        std::move(dets), seg_dtype == "float32" ? NpyDtype::kFloat32 : NpyDtype::kFloat16);
  }
  w.Check();
  return w;
}

void AddContextSettingsOptions(CLI::App* c, query::ContextSettings& s) {
  c->add_option("--format", s.format,
                "Arrays as npy (NumPy) or tiff (float GeoTIFF via GDAL, for GIS tools)")
      ->check(CLI::IsMember({"npy", "tiff"}))
      ->capture_default_str();
  c->add_option(
       "--outputs", s.outputs,
       "Comma-separated: depth, range, normals, labels, feature_ids, png (labels.png, depth.png, "
       "depth_mm.png), "
       "contact_sheet, seg_features (seg_features.npy + .json, as geolift seg-context), or all "
       "(all but seg_features)")
      ->capture_default_str();
  c->add_flag("--contact-sheet", s.contact_sheet,
              "Also write contact_sheet.png: depth | normals | labels with a legend");
  c->add_flag("--compress", s.compress,
              "One compressed context.npz per image instead of the .npy files");
  c->add_option("--range", s.range_m,
                "Load only the meshes within this many metres (horizontally) of the cameras; 0 "
                "loads the whole model")
      ->capture_default_str();
  c->add_option("--ray-api", s.api,
                "How rays reach Embree: stream (fastest), packet (16 at a time) or single")
      ->check(CLI::IsMember({"stream", "packet", "single"}))
      ->capture_default_str();
}

void AddCommonOptions(CLI::App* c, CommonRenderOptions& o) {
  AddContextSettingsOptions(c, o.settings);
  c->add_option("--detections", o.detections,
                "DETS.json: detections for the seg_features output's detection channel")
      ->check(CLI::ExistingFile);
  c->add_option("--seg-dtype", o.seg_dtype, "Element type of seg_features.npy")
      ->check(CLI::IsMember({"float16", "float32"}))
      ->capture_default_str();
  c->add_option("--jobs", o.jobs, "Threads (0: one per core)")->capture_default_str();
  c->add_flag("--json", o.json, "Print a JSON summary");
}

}  // namespace geolift::cli
