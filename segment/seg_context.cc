#include "segment/seg_context.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <numbers>

#include "core/error.h"
#include "core/input_file.h"
#include "core/parallel.h"
#include "segment/depth_hog.h"
#include "segment/disc_histograms.h"

namespace fs = std::filesystem;

namespace geolift::segment {
namespace {

constexpr const char* kNormalClassNames[] = {"up", "down", "vertical"};
constexpr int kNormalClasses = 3;

std::string DegreesText(double deg) {
  return deg == std::floor(deg) ? fmt::format("{}", static_cast<int>(deg)) : fmt::format("{}", deg);
}

// Calls fn(begin, end) over chunks of [0, n) on `threads` threads: for per-pixel maps.
template <typename Fn>
void ForPixelChunks(size_t n, unsigned threads, Fn&& fn) {
  constexpr size_t kChunk = 1 << 16;
  ParallelFor((n + kChunk - 1) / kChunk,
              [&](size_t c) { fn(c * kChunk, std::min(n, (c + 1) * kChunk)); }, threads, 1);
}

ClassMap LabelClassMap(const query::ContextMaps& maps, const SegContextOptions& o) {
  uint8_t slot_of_label[256];
  std::fill(std::begin(slot_of_label), std::end(slot_of_label), kUntracked);
  for (size_t k = 0; k < o.label_ids.size(); ++k)
    slot_of_label[o.label_ids[k]] = static_cast<uint8_t>(k);
  ClassMap m{maps.width, maps.height, static_cast<int>(o.label_ids.size()), {}};
  m.ids.resize(maps.labels.size());
  ForPixelChunks(m.ids.size(), o.threads, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) m.ids[i] = slot_of_label[maps.labels[i]];
  });
  return m;
}

}  // namespace

void SegContextOptions::Check() const {
  if (radii_deg.empty() || radii_deg.size() > 16) FailUsage("give 1 to 16 disc radii");
  for (double r : radii_deg)
    if (!std::isfinite(r) || r < 0 || r >= 45)
      FailUsage("a disc radius of {} degrees is not in [0, 45)", r);
  if (label_ids.empty() || label_ids.size() != label_names.size() || label_ids.size() > 32)
    FailUsage("give 1 to 32 labels, each with a name");
  for (int id : label_ids)
    if (id < 0 || id > 255) FailUsage("label id {} is not in [0, 255]", id);
  if (!(tilt_deg > 0 && tilt_deg < 45)) FailUsage("the normals' tilt must be in (0, 45) degrees");
  if (hog_cell_px < 1 || hog_cell_px > 256) FailUsage("the HOG cell must be 1 to 256 pixels");
  if (!(hog_max_depth_m > 0) || !(hog_epsilon > 0))
    FailUsage("the HOG's maximum depth and epsilon must be positive");
}

double DiscRadiusPx(const Camera& camera, double degrees) {
  const double f = std::sqrt(camera.FocalX() * camera.FocalY());
  return f * std::tan(degrees * std::numbers::pi / 180.0);
}

std::vector<std::string> SegContextLegend(const SegContextOptions& o, bool detections) {
  std::vector<std::string> names;
  for (double r : o.radii_deg)
    for (const std::string& label : o.label_names)
      names.push_back(fmt::format("label_{}_r{}", label, DegreesText(r)));
  for (double r : o.radii_deg)
    for (const char* cls : kNormalClassNames)
      names.push_back(fmt::format("normal_{}_r{}", cls, DegreesText(r)));
  for (int k = 0; k < kHogBins; ++k) names.push_back(fmt::format("hog_depth_b{}", k));
  if (detections) names.push_back("detection_max_score");
  return names;
}

std::vector<uint8_t> NormalClasses(const std::vector<float>& normals_map, double tilt_deg,
                                   unsigned threads) {
  const float up = static_cast<float>(std::cos(tilt_deg * std::numbers::pi / 180.0));
  const float flat = static_cast<float>(std::sin(tilt_deg * std::numbers::pi / 180.0));
  std::vector<uint8_t> out(normals_map.size() / 3, kUntracked);
  ForPixelChunks(out.size(), threads, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      const float nx = normals_map[3 * i], ny = normals_map[3 * i + 1], nz = normals_map[3 * i + 2];
      if (nx == 0.0f && ny == 0.0f && nz == 0.0f) continue;  // nothing hit
      if (nz >= up)
        out[i] = 0;
      else if (nz <= -up)
        out[i] = 1;
      else if (std::abs(nz) <= flat)
        out[i] = 2;
    }
  });
  return out;
}

namespace {

// Row v of the detection channel: pixel u is covered when x0 <= u + 0.5 < x1 (and likewise in v),
// i.e. u from ceil(x0 - 0.5) to ceil(x1 - 0.5) - 1, cut by the image.
void DetectionRow(const std::vector<Detection>& detections, int width, int height, int v,
                  float* out_row, size_t stride, size_t offset) {
  auto first = [](double a, int n) {
    return static_cast<int>(std::clamp(std::ceil(a - 0.5), 0.0, static_cast<double>(n)));
  };
  for (int u = 0; u < width; ++u) out_row[static_cast<size_t>(u) * stride + offset] = 0.0f;
  for (const Detection& d : detections) {
    if (v < first(d.box[1], height) || v >= first(d.box[3], height)) continue;
    const int u1 = first(d.box[2], width);
    const float score = static_cast<float>(d.score);
    for (int u = first(d.box[0], width); u < u1; ++u) {
      float& o = out_row[static_cast<size_t>(u) * stride + offset];
      o = std::max(o, score);
    }
  }
}

}  // namespace

void DetectionMaxScore(const std::vector<Detection>& detections, int width, int height, float* out,
                       size_t stride, size_t offset) {
  for (int v = 0; v < height; ++v)
    DetectionRow(detections, width, height, v, out + static_cast<size_t>(v) * width * stride,
                 stride, offset);
}

SegStack ComputeSegContext(const query::ContextMaps& maps, const Camera& camera,
                           const std::vector<Detection>* detections,
                           const SegContextOptions& options) {
  SegStack s;
  ComputeSegContextInto(maps, camera, detections, options, s);
  return s;
}

void ComputeSegContextInto(const query::ContextMaps& maps, const Camera& camera,
                           const std::vector<Detection>* detections, const SegContextOptions& o,
                           SegStack& s) {
  o.Check();
  const auto start = std::chrono::steady_clock::now();
  const size_t pixels = maps.Pixels();
  if (pixels == 0 || maps.labels.size() != pixels || maps.normals_map.size() != 3 * pixels ||
      maps.depth_m.size() != pixels)
    Fail("seg-context needs the labels, normals and depth maps of the image");
  if (camera.width != maps.width || camera.height != maps.height)
    Fail("the camera is {} x {} but the maps are {} x {}", camera.width, camera.height, maps.width,
         maps.height);
  s.width = maps.width;
  s.height = maps.height;
  s.names = SegContextLegend(o, detections != nullptr);
  s.channels = static_cast<int>(s.names.size());
  const size_t C = static_cast<size_t>(s.channels);
  s.data.resize(pixels * C);
  const size_t labels = o.label_ids.size(), radii = o.radii_deg.size();

  std::vector<double> radii_px;
  for (double r : o.radii_deg) radii_px.push_back(DiscRadiusPx(camera, r));
  const ClassMap label_map = LabelClassMap(maps, o);
  const ClassMap normal_map{maps.width, maps.height, kNormalClasses,
                            NormalClasses(maps.normals_map, o.tilt_deg, o.threads)};
  const DiscCounter label_discs(label_map, radii_px, o.threads),
      normal_discs(normal_map, radii_px, o.threads);
  DepthHogOptions hog;
  hog.cell_px = o.hog_cell_px;
  hog.max_depth_m = o.hog_max_depth_m;
  hog.epsilon = o.hog_epsilon;
  hog.threads = o.threads;
  int cells_x = 0, cells_y = 0;
  const std::vector<float> cells =
      DepthHogCells(maps.depth_m, maps.width, maps.height, hog, &cells_x, &cells_y);
  const size_t hog_offset = radii * (labels + kNormalClasses);

  // One pass over the stack, row by row: every channel of a row is written while the row is in
  // the cache (the stack of a 1080p frame is 300 MB of floats).
  const size_t rows_per_chunk = 8;
  const size_t chunks = (static_cast<size_t>(maps.height) + rows_per_chunk - 1) / rows_per_chunk;
  ParallelFor(
      chunks,
      [&](size_t chunk) {
        std::vector<int32_t> scratch(
            std::max(label_discs.ScratchSize(), normal_discs.ScratchSize()));
        const int v1 = std::min<int>(maps.height, static_cast<int>((chunk + 1) * rows_per_chunk));
        for (int v = static_cast<int>(chunk * rows_per_chunk); v < v1; ++v) {
          float* row = s.data.data() + static_cast<size_t>(v) * maps.width * C;
          for (size_t r = 0; r < radii; ++r) {
            label_discs.Row(v, r, scratch, row, C, r * labels);
            normal_discs.Row(v, r, scratch, row, C, radii * labels + r * kNormalClasses);
          }
          const float* cell_row =
              cells.data() + static_cast<size_t>(v / o.hog_cell_px) * cells_x * kHogBins;
          for (int u = 0; u < maps.width; ++u)
            std::copy_n(cell_row + static_cast<size_t>(u / o.hog_cell_px) * kHogBins, kHogBins,
                        row + static_cast<size_t>(u) * C + hog_offset);
          if (detections)
            DetectionRow(*detections, maps.width, maps.height, v, row, C, hog_offset + kHogBins);
        }
      },
      o.threads, 1);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

std::vector<std::string> WriteSegStack(const fs::path& dir, const SegStack& stack, NpyDtype dtype,
                                       const nlohmann::json& legend_extra, bool sync) {
  if (dtype != NpyDtype::kFloat32 && dtype != NpyDtype::kFloat16)
    FailUsage("seg-context writes float16 or float32, not {}", NpyDtypeName(dtype));
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir))
    Fail("cannot create the output folder {}: {}", dir.string(), ec.message());
  const std::vector<size_t> shape = {static_cast<size_t>(stack.height),
                                     static_cast<size_t>(stack.width),
                                     static_cast<size_t>(stack.channels)};
  if (dtype == NpyDtype::kFloat32) {
    WriteNpy(dir / kSegFeaturesNpy, NpyArrayView(std::span<const float>(stack.data), shape), sync);
  } else {
    std::vector<Float16, NoInitAllocator<Float16>> half(stack.data.size());
    ParallelFor((half.size() + 65535) / 65536,
                [&](size_t chunk) {
                  const size_t end = std::min(half.size(), (chunk + 1) * 65536);
                  FloatsToHalves(stack.data.data() + chunk * 65536, half.data() + chunk * 65536,
                                 end - chunk * 65536);
                },
                0, 1);
    WriteNpy(dir / kSegFeaturesNpy, NpyArrayView(std::span<const Float16>(half), shape), sync);
  }
  nlohmann::json legend = legend_extra;
  legend["file"] = kSegFeaturesNpy;
  legend["shape"] = shape;
  legend["dtype"] = std::string(NpyDtypeName(dtype));
  legend["layout"] = "H x W x C, C order: channel c of pixel (u, v) at [v, u, c]";
  legend["channels"] = stack.names;
  legend["compute_seconds"] = stack.seconds;
  legend["meaning"] = {
      {"label_<name>_r<deg>",
       "share of the pixels within <deg> degrees of view (pixel disc of radius f * tan(deg), f = "
       "sqrt(fx * fy), cut by the image border) whose model label is <name>"},
      {"normal_<class>_r<deg>",
       "the same for the model normal's class: up (ground), down (ceiling), vertical (wall)"},
      {"hog_depth_b<k>",
       "HOG of the depth map: orientation bin k (unsigned, centred at k * 20 degrees) of the "
       "pixel's cell, normalised over its 3 x 3 cell neighbourhood"},
      {"detection_max_score", "max(0, scores of the detection boxes covering the pixel centre)"}};
  const fs::path json_path = dir / kSegFeaturesJson;
  {
    std::ofstream out(json_path.string() + ".tmp", std::ios::binary | std::ios::trunc);
    out << legend.dump(2) << "\n";
    out.flush();
    if (!out) Fail("cannot write {}", json_path.string());
  }
  fs::rename(json_path.string() + ".tmp", json_path, ec);
  if (ec) Fail("cannot write {}: {}", json_path.string(), ec.message());
  return {kSegFeaturesNpy, kSegFeaturesJson};
}

nlohmann::json SegStackInfo(const std::string& image, const Camera& camera,
                            const SegContextOptions& options, const std::vector<Detection>* dets,
                            bool detections_listed) {
  nlohmann::json radii_px = nlohmann::json::array();
  for (double r : options.radii_deg) radii_px.push_back(DiscRadiusPx(camera, r));
  nlohmann::json info = {{"image", image},
                         {"radii_deg", options.radii_deg},
                         {"radii_px", radii_px},
                         {"label_ids", options.label_ids},
                         {"normal_tilt_deg", options.tilt_deg},
                         {"hog_cell_px", options.hog_cell_px}};
  if (dets) {
    info["detections"] = dets->size();
    info["detections_listed"] = detections_listed;
  }
  return info;
}

std::function<std::vector<std::string>(const fs::path&, const query::ContextMaps&, const Camera&,
                                       const std::string&, bool)>
MakeSegFeaturesWriter(std::shared_ptr<const DetectionsByImage> detections, NpyDtype dtype,
                      SegContextOptions options) {
  options.Check();
  return [detections = std::move(detections), dtype, options](
             const fs::path& dir, const query::ContextMaps& maps, const Camera& camera,
             const std::string& image, bool sync) {
    static const std::vector<Detection> kNone;
    const std::vector<Detection>* dets = nullptr;
    bool listed = false;
    if (detections) {
      const auto it = detections->find(image);
      listed = it != detections->end();
      dets = listed ? &it->second : &kNone;
    }
    const SegStack stack = ComputeSegContext(maps, camera, dets, options);
    return WriteSegStack(dir, stack, dtype, SegStackInfo(image, camera, options, dets, listed),
                         sync);
  };
}

SegStack ReadSegStack(const fs::path& dir) {
  const fs::path json_path = dir / kSegFeaturesJson;
  const nlohmann::json legend =
      nlohmann::json::parse(ReadTextFile(json_path), nullptr, /*allow_exceptions=*/false);
  if (!legend.is_object() || !legend.contains("channels") || !legend["channels"].is_array())
    Fail("{}: not a seg-context legend (no \"channels\" list)", json_path.string());
  const NpyArray a = ReadNpy(dir / kSegFeaturesNpy);
  if (a.shape.size() != 3 || a.shape[2] != legend["channels"].size())
    Fail("{}: shape {} is not H x W x {} (the legend's channels)", a.source, NpyShapeText(a.shape),
         legend["channels"].size());
  if (!NpyIsFloat(a.dtype)) Fail("{}: {} is not a float stack", a.source, NpyDtypeName(a.dtype));
  SegStack s;
  s.height = static_cast<int>(a.shape[0]);
  s.width = static_cast<int>(a.shape[1]);
  s.channels = static_cast<int>(a.shape[2]);
  for (const auto& n : legend["channels"]) {
    if (!n.is_string()) Fail("{}: a channel name is not a string", json_path.string());
    s.names.push_back(n.get<std::string>());
  }
  const std::vector<float> values = a.AsFloat();
  s.data.assign(values.begin(), values.end());
  return s;
}

}  // namespace geolift::segment
