// The baseline segmenter of the paper's section 5, without its CRF library: a per-pixel random
// forest (OpenCV ml RTrees) on colour, optionally with the seg-context channels, and a Potts
// smoothing of its output.
//
// Colour features (kColourFeatures): CIE Lab of the pixel (L in 0..100, a and b about -128..127),
// the mean Lab over its 5 x 5 neighbourhood, and the standard deviation of L there (texture).
// Context features: every channel of the image's seg_features.npy (seg-context), in its order.
//
// Smoothing: iterated conditional modes on E(x) = sum_i -log p_i(x_i) + potts * sum_{i~j} [x_i !=
// x_j] over 4-neighbours, where p_i is the forest's vote share (with one vote of Laplace
// smoothing); starting from the forest's choice, each pass gives every pixel (in raster order) the
// class of lowest energy given its neighbours; it stops after `icm_iterations` passes or a pass
// that changes nothing. potts = 0 keeps the forest's choice.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "segment/label_image.h"
#include "segment/seg_context.h"

namespace geolift::segment {

inline constexpr int kColourFeatures = 7;

struct SegmenterTrainOptions {
  int64_t max_samples = 200000;  // pixels over all images, shared evenly, drawn at random
  int trees = 50;
  int max_depth = 16;
  int min_sample_count = 5;
  uint64_t seed = 1;

  void Check() const;
};

struct SegmenterApplyOptions {
  double potts = 1.0;
  int icm_iterations = 5;

  void Check() const;
};

// One training or test image: the photo, and its seg-context stack (none for colour alone).
struct SegmenterInput {
  std::filesystem::path image;
  std::optional<std::filesystem::path> context_dir;
};

struct TrainReport {
  int64_t samples = 0;
  std::vector<int> class_ids;
  int features = 0;
  double seconds = 0;
};

// Trains on images with their ground-truth label maps (0 = unknown, left out) and writes the model
// (one OpenCV FileStorage file: the feature layout, the class ids and the forest). Either every
// input has a context folder or none does.
TrainReport TrainSegmenter(const std::vector<SegmenterInput>& inputs,
                           const std::vector<std::filesystem::path>& truths,
                           const std::filesystem::path& model_path,
                           const SegmenterTrainOptions& options = {});

struct ApplyReport {
  LabelImage labels;
  LabelImage unsmoothed;  // the forest's own choice
  int icm_passes = 0;
  double seconds = 0;
};

ApplyReport ApplySegmenter(const std::filesystem::path& model_path, const SegmenterInput& input,
                           const SegmenterApplyOptions& options = {});

// The smoothing alone: unary costs (pixels x classes, row-major) -> class indices.
std::vector<int> PottsIcm(const std::vector<float>& unary, int width, int height, int classes,
                          double potts, int iterations, int* passes = nullptr);

}  // namespace geolift::segment
