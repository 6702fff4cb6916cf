// The per-pixel segmentation context of the paper's section 5, from the model's maps rendered into
// a posed image (query::ContextMaps): one H x W x C stack of float channels, named by a legend.
//
// Channels, in this order (SegContextLegend names them):
//   label_<name>_r<deg>    16  the share of the pixels within <deg> degrees of view (0, 1, 3, 5)
//                              whose model label is <name>: building, plants, pavement, sky (the 4
//                              labels of the paper's GIS maps). Other labels (water, unknown)
//                              count in the disc's pixel total only, so the 4 may sum below 1.
//   normal_<class>_r<deg>  12  the same for the normal's class: up (ground: the normal within
//                              tilt_deg of straight up), down (ceiling, overhang: within tilt_deg
//                              of straight down), vertical (walls: within tilt_deg of the
//                              horizontal plane), the paper's 3 bins; other normals (a 45-degree
//                              roof) and pixels that hit nothing count in the total only.
//   hog_depth_b<k>          9  HOG of the depth map: orientation k (unsigned, bins centred at
//                              k * 20 degrees) of the cell of hog_cell_px x hog_cell_px pixels the
//                              pixel lies in (segment/depth_hog.h).
//   detection_max_score     1  (with detections) the highest score of the boxes covering the pixel,
//                              0 where none does (the paper's max_i s_i [x in b_i]).
//
// Disc radius: a pixel disc of radius f * tan(deg) with f = sqrt(fx * fy), the disc of that many
// degrees around the principal point. Off the axis the same pixel disc spans a little less: at
// angle theta from the axis, about deg * cos^2(theta) along the radial direction and deg *
// cos(theta) across it (25% and 13% less at the left and right edges of a 60-degree wide view);
// lens distortion is not taken into account. The disc holds the pixels (u + dx, v + dy) with dx^2 +
// dy^2 <= R^2 that lie in the image.
#pragma once

#include <array>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/npy.h"
#include "query/context_maps.h"
#include "segment/detections_file.h"

namespace geolift::segment {

struct SegContextOptions {
  std::vector<double> radii_deg = {0, 1, 3, 5};
  // Label ids counted in the label discs, and their names in the legend (core/labels.h ids).
  std::vector<int> label_ids = {1, 2, 3, 5};
  std::vector<std::string> label_names = {"building", "plants", "pavement", "sky"};
  double tilt_deg = 30;  // the normal classes' tolerance
  int hog_cell_px = 8;
  double hog_max_depth_m = 1000;  // depth where nothing is hit, and the cap of every depth
  double hog_epsilon = 1;         // added to a cell's normalising norm (gradient units, m)
  unsigned threads = 0;           // 0: one per core

  void Check() const;
};

// A vector allocator that leaves elements default-initialised (floats uninitialised): a 1080p stack
// is 300 MB that the computation writes in full, so zero-filling it first would only cost a pass
// over memory, on one thread.
template <typename T>
struct NoInitAllocator : std::allocator<T> {
  template <typename U>
  struct rebind {
    using other = NoInitAllocator<U>;
  };
  NoInitAllocator() = default;
  template <typename U>
  NoInitAllocator(const NoInitAllocator<U>&) {}
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    if constexpr (sizeof...(Args) == 0)
      ::new (static_cast<void*>(p)) U;
    else
      ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
using FloatBuffer = std::vector<float, NoInitAllocator<float>>;

// H x W x channels floats, channel c of pixel (u, v) at data[(v * width + u) * channels + c].
struct SegStack {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<std::string> names;
  FloatBuffer data;
  double seconds = 0;  // compute time
};

// The radius in pixels of a disc of `degrees` of view for this camera: f * tan(degrees).
double DiscRadiusPx(const Camera& camera, double degrees);

// The channel names, in stack order, for these options (with or without the detection channel).
std::vector<std::string> SegContextLegend(const SegContextOptions& options, bool detections);

// Needs maps.labels, maps.normals_map and maps.depth_m. `detections` may be null (no detection
// channel) or empty (a channel of zeros).
SegStack ComputeSegContext(const query::ContextMaps& maps, const Camera& camera,
                           const std::vector<Detection>* detections,
                           const SegContextOptions& options = {});
// The same into `stack`, whose buffer is reused when it has the size already (a batch's frames).
void ComputeSegContextInto(const query::ContextMaps& maps, const Camera& camera,
                           const std::vector<Detection>* detections,
                           const SegContextOptions& options, SegStack& stack);

// The detection channel alone: max(0, the scores of the boxes covering the pixel's centre (u +
// 0.5, v + 0.5), x0 <= x < x1 and y0 <= y < y1), into out[pixel * stride + offset].
void DetectionMaxScore(const std::vector<Detection>& detections, int width, int height, float* out,
                       size_t stride, size_t offset);

// The class of every pixel's normal (0 up, 1 down, 2 vertical, kUntracked otherwise or no hit).
std::vector<uint8_t> NormalClasses(const std::vector<float>& normals_map, double tilt_deg,
                                   unsigned threads = 0);

// Writes dir/seg_features.npy (H x W x C, float16 or float32) and dir/seg_features.json (the
// legend: every channel's name and meaning, the radii in degrees and pixels, the dtype, the HOG
// layout); returns the two file names. `extra` is merged into the JSON.
std::vector<std::string> WriteSegStack(const std::filesystem::path& dir, const SegStack& stack,
                                       NpyDtype dtype, const nlohmann::json& legend_extra,
                                       bool sync = true);

// The names seg-context writes, for callers that list the files of a context folder.
inline constexpr const char* kSegFeaturesNpy = "seg_features.npy";
inline constexpr const char* kSegFeaturesJson = "seg_features.json";

// The seg_features output of geolift render / geolift context (query::ContextWriteOptions's
// seg_features_writer): computes the stack of each image and writes it as WriteSegStack does, with
// the detections listed for the image's name (`detections` may be null: no detection channel; an
// image the file does not list gets a channel of zeros and "detections_listed": false).
std::function<std::vector<std::string>(const std::filesystem::path&, const query::ContextMaps&,
                                       const Camera&, const std::string&, bool)>
MakeSegFeaturesWriter(std::shared_ptr<const DetectionsByImage> detections, NpyDtype dtype,
                      SegContextOptions options = {});

// The legend's description of one image's stack: the image, the radii in degrees and pixels, the
// detections used.
nlohmann::json SegStackInfo(const std::string& image, const Camera& camera,
                            const SegContextOptions& options, const std::vector<Detection>* dets,
                            bool detections_listed);

// A stack read back (either dtype), with its legend's channel names.
SegStack ReadSegStack(const std::filesystem::path& dir);

}  // namespace geolift::segment
