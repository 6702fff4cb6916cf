#include "segment/segmenter.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ml.hpp>
#include <random>
#include <set>

#include "core/error.h"
#include "core/input_file.h"
#include "core/labels.h"
#include "core/parallel.h"

namespace fs = std::filesystem;

namespace geolift::segment {
namespace {

constexpr int kModelVersion = 1;
constexpr size_t kChunkPixels = 16384;  // pixels classified at a time (bounds the sample matrix)

// One image's per-pixel features: colour (kColourFeatures) then the context stack's channels.
struct PixelFeatures {
  int width = 0, height = 0;
  std::vector<float> colour;  // pixels x kColourFeatures
  SegStack context;           // channels = 0 without context
  int Features() const { return kColourFeatures + context.channels; }
  void Row(size_t pixel, float* out) const {
    std::copy_n(colour.data() + pixel * kColourFeatures, kColourFeatures, out);
    const size_t c = static_cast<size_t>(context.channels);
    std::copy_n(context.data.data() + pixel * c, c, out + kColourFeatures);
  }
};

std::vector<float> ColourFeatures(const fs::path& path, int* width, int* height) {
  RequireRegularFile(path);
  const cv::Mat bgr = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (bgr.empty()) Fail("{}: not an image OpenCV reads (JPEG, PNG, TIFF)", path.string());
  cv::Mat f, lab, mean, sq, mean_sq;
  bgr.convertTo(f, CV_32FC3, 1.0 / 255.0);
  cv::cvtColor(f, lab, cv::COLOR_BGR2Lab);
  cv::blur(lab, mean, cv::Size(5, 5), cv::Point(-1, -1), cv::BORDER_REFLECT);
  cv::Mat l;
  cv::extractChannel(lab, l, 0);
  cv::blur(l.mul(l), mean_sq, cv::Size(5, 5), cv::Point(-1, -1), cv::BORDER_REFLECT);
  *width = bgr.cols;
  *height = bgr.rows;
  std::vector<float> out(static_cast<size_t>(bgr.cols) * bgr.rows * kColourFeatures);
  for (int v = 0; v < bgr.rows; ++v) {
    const cv::Vec3f* p = lab.ptr<cv::Vec3f>(v);
    const cv::Vec3f* m = mean.ptr<cv::Vec3f>(v);
    const float* ms = mean_sq.ptr<float>(v);
    for (int u = 0; u < bgr.cols; ++u) {
      float* o = out.data() + (static_cast<size_t>(v) * bgr.cols + u) * kColourFeatures;
      for (int k = 0; k < 3; ++k) o[k] = p[u][k], o[3 + k] = m[u][k];
      o[6] = std::sqrt(std::max(0.0f, ms[u] - m[u][0] * m[u][0]));
    }
  }
  return out;
}

PixelFeatures LoadFeatures(const SegmenterInput& input) {
  PixelFeatures f;
  f.colour = ColourFeatures(input.image, &f.width, &f.height);
  if (input.context_dir) {
    f.context = ReadSegStack(*input.context_dir);
    if (f.context.width != f.width || f.context.height != f.height)
      Fail("{} is {} x {} but its context {} is {} x {}", input.image.string(), f.width, f.height,
           input.context_dir->string(), f.context.width, f.context.height);
  }
  return f;
}

}  // namespace

void SegmenterTrainOptions::Check() const {
  if (max_samples < 100 || max_samples > 20000000)
    FailUsage("--max-samples must be in [100, 20000000]");
  if (trees < 1 || trees > 1000) FailUsage("--trees must be in [1, 1000]");
  if (max_depth < 1 || max_depth > 64) FailUsage("--max-depth must be in [1, 64]");
  if (min_sample_count < 1) FailUsage("--min-sample-count must be positive");
}

void SegmenterApplyOptions::Check() const {
  if (!std::isfinite(potts) || potts < 0 || potts > 100) FailUsage("--potts must be in [0, 100]");
  if (icm_iterations < 0 || icm_iterations > 100) FailUsage("--icm-iterations must be in [0, 100]");
}

std::vector<int> PottsIcm(const std::vector<float>& unary, int width, int height, int classes,
                          double potts, int iterations, int* passes) {
  const size_t pixels = static_cast<size_t>(width) * static_cast<size_t>(height);
  if (unary.size() != pixels * classes) Fail("internal: unary costs do not match the image");
  std::vector<int> x(pixels);
  for (size_t i = 0; i < pixels; ++i) {
    const float* c = unary.data() + i * classes;
    x[i] = static_cast<int>(std::min_element(c, c + classes) - c);
  }
  int done = 0;
  const float w = static_cast<float>(potts);
  std::vector<float> cost(static_cast<size_t>(classes));
  for (; done < iterations && potts > 0; ++done) {
    size_t changed = 0;
    for (int v = 0; v < height; ++v) {
      for (int u = 0; u < width; ++u) {
        const size_t i = static_cast<size_t>(v) * width + u;
        std::copy_n(unary.data() + i * classes, classes, cost.begin());
        // Each neighbour whose class differs from k costs w: add w to every class but its own.
        auto neighbour = [&](size_t j) {
          for (int k = 0; k < classes; ++k) cost[k] += w;
          cost[x[j]] -= w;
        };
        if (u > 0) neighbour(i - 1);
        if (u + 1 < width) neighbour(i + 1);
        if (v > 0) neighbour(i - width);
        if (v + 1 < height) neighbour(i + width);
        const int best =
            static_cast<int>(std::min_element(cost.begin(), cost.end()) - cost.begin());
        if (cost[best] < cost[x[i]]) x[i] = best, ++changed;
      }
    }
    if (changed == 0) {
      ++done;
      break;
    }
  }
  if (passes) *passes = done;
  return x;
}

namespace {

struct ModelMeta {
  std::vector<int> class_ids;
  std::vector<std::string> context_channels;  // empty: colour alone
};

void CheckSameChannels(const std::vector<std::string>& want, const std::vector<std::string>& got,
                       const std::string& where) {
  if (want != got)
    Fail("{} has {} context channels that differ from the {} of the first input", where, got.size(),
         want.size());
}

void SaveModel(const fs::path& path, const ModelMeta& meta, const cv::ml::RTrees& forest) {
  const std::string tmp = path.string() + ".tmp.yml";
  try {
    cv::FileStorage fsw(tmp, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fsw.isOpened()) Fail("cannot write the model {}", path.string());
    fsw << "geolift_segmenter"
        << "{"
        << "version" << kModelVersion << "colour_features" << kColourFeatures << "class_ids"
        << meta.class_ids << "context_channels" << meta.context_channels << "}";
    fsw << "rtrees"
        << "{";
    forest.write(fsw);
    fsw << "}";
    fsw.release();
  } catch (const cv::Exception& e) {
    Fail("cannot write the model {}: {}", path.string(), e.what());
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) Fail("cannot write the model {}: {}", path.string(), ec.message());
}

cv::Ptr<cv::ml::RTrees> LoadModel(const fs::path& path, ModelMeta& meta) {
  RequireRegularFile(path);
  try {
    cv::FileStorage fsr(path.string(), cv::FileStorage::READ | cv::FileStorage::FORMAT_YAML);
    const cv::FileNode node = fsr["geolift_segmenter"];
    if (!fsr.isOpened() || node.empty() || static_cast<int>(node["version"]) != kModelVersion ||
        static_cast<int>(node["colour_features"]) != kColourFeatures)
      Fail("{}: not a geolift segmenter model (geolift segment train writes them)", path.string());
    node["class_ids"] >> meta.class_ids;
    node["context_channels"] >> meta.context_channels;
    cv::Ptr<cv::ml::RTrees> forest = cv::ml::RTrees::create();
    forest->read(fsr["rtrees"]);
    if (!forest->isTrained() || meta.class_ids.empty())
      Fail("{}: the model holds no trained forest", path.string());
    return forest;
  } catch (const cv::Exception& e) {
    Fail("{}: not a readable segmenter model: {}", path.string(), e.what());
  }
}

}  // namespace

TrainReport TrainSegmenter(const std::vector<SegmenterInput>& inputs,
                           const std::vector<fs::path>& truths, const fs::path& model_path,
                           const SegmenterTrainOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  if (inputs.empty()) FailUsage("give at least one training image");
  if (truths.size() != inputs.size())
    FailUsage("give one ground-truth label map per image ({} images, {} label maps)", inputs.size(),
              truths.size());
  const bool context = inputs[0].context_dir.has_value();
  for (const auto& in : inputs)
    if (in.context_dir.has_value() != context)
      FailUsage("give a context folder for every image or for none");
  std::mt19937_64 rng(options.seed);
  const int64_t per_image =
      std::max<int64_t>(1, options.max_samples / static_cast<int64_t>(inputs.size()));
  ModelMeta meta;
  std::vector<float> rows;
  std::vector<int> responses;
  int features = 0;
  for (size_t i = 0; i < inputs.size(); ++i) {
    const PixelFeatures f = LoadFeatures(inputs[i]);
    if (i == 0) meta.context_channels = f.context.names, features = f.Features();
    CheckSameChannels(meta.context_channels, f.context.names,
                      inputs[i].context_dir ? inputs[i].context_dir->string() : "");
    const LabelImage truth = ReadLabelImage(truths[i]);
    if (truth.width != f.width || truth.height != f.height)
      Fail("{} is {} x {} but its ground truth {} is {} x {}", inputs[i].image.string(), f.width,
           f.height, truths[i].string(), truth.width, truth.height);
    std::vector<size_t> known;
    for (size_t p = 0; p < truth.ids.size(); ++p)
      if (truth.ids[p] != kUnknownLabelId) known.push_back(p);
    std::vector<size_t> chosen;
    std::sample(known.begin(), known.end(), std::back_inserter(chosen),
                static_cast<size_t>(per_image), rng);
    const size_t base = rows.size();
    rows.resize(base + chosen.size() * features);
    for (size_t k = 0; k < chosen.size(); ++k) {
      f.Row(chosen[k], rows.data() + base + k * features);
      responses.push_back(truth.ids[chosen[k]]);
    }
  }
  if (responses.empty()) Fail("the ground truth labels no pixel (every one is 0, unknown)");
  const std::set<int> classes(responses.begin(), responses.end());
  meta.class_ids.assign(classes.begin(), classes.end());
  if (meta.class_ids.size() < 2)
    Fail("the ground truth holds only class {}: a segmenter needs two or more", meta.class_ids[0]);

  const cv::Mat samples(static_cast<int>(responses.size()), features, CV_32F, rows.data());
  const cv::Mat labels(static_cast<int>(responses.size()), 1, CV_32S, responses.data());
  cv::theRNG().state = options.seed;
  cv::Ptr<cv::ml::RTrees> forest = cv::ml::RTrees::create();
  forest->setMaxDepth(options.max_depth);
  forest->setMinSampleCount(options.min_sample_count);
  forest->setMaxCategories(16);
  forest->setCalculateVarImportance(false);
  forest->setTermCriteria(cv::TermCriteria(cv::TermCriteria::MAX_ITER, options.trees, 0));
  try {
    forest->train(cv::ml::TrainData::create(samples, cv::ml::ROW_SAMPLE, labels));
  } catch (const cv::Exception& e) {
    Fail("training the random forest failed: {}", e.what());
  }
  SaveModel(model_path, meta, *forest);
  TrainReport report;
  report.samples = static_cast<int64_t>(responses.size());
  report.class_ids = meta.class_ids;
  report.features = features;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

ApplyReport ApplySegmenter(const fs::path& model_path, const SegmenterInput& input,
                           const SegmenterApplyOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  ModelMeta meta;
  const cv::Ptr<cv::ml::RTrees> forest = LoadModel(model_path, meta);
  if (meta.context_channels.empty() && input.context_dir)
    FailUsage("{} was trained on colour alone: give no --context", model_path.string());
  if (!meta.context_channels.empty() && !input.context_dir)
    FailUsage("{} was trained with context: give --context DIR (geolift seg-context)",
              model_path.string());
  const PixelFeatures f = LoadFeatures(input);
  CheckSameChannels(meta.context_channels, f.context.names,
                    input.context_dir ? input.context_dir->string() : "");
  const size_t pixels = static_cast<size_t>(f.width) * f.height;
  const int classes = static_cast<int>(meta.class_ids.size());
  const int features = f.Features();
  std::vector<float> unary(pixels * classes);
  const size_t chunks = (pixels + kChunkPixels - 1) / kChunkPixels;
  ParallelFor(
      chunks,
      [&](size_t chunk) {
        const size_t p0 = chunk * kChunkPixels, p1 = std::min(pixels, p0 + kChunkPixels);
        cv::Mat samples(static_cast<int>(p1 - p0), features, CV_32F);
        for (size_t p = p0; p < p1; ++p) f.Row(p, samples.ptr<float>(static_cast<int>(p - p0)));
        cv::Mat votes;
        forest->getVotes(samples, votes, 0);
        // Row 0 names the class of each column.
        std::vector<int> column_class(static_cast<size_t>(votes.cols), -1);
        for (int c = 0; c < votes.cols; ++c) {
          const auto it =
              std::find(meta.class_ids.begin(), meta.class_ids.end(), votes.at<int>(0, c));
          if (it != meta.class_ids.end())
            column_class[c] = static_cast<int>(it - meta.class_ids.begin());
        }
        for (size_t p = p0; p < p1; ++p) {
          std::vector<int> count(static_cast<size_t>(classes), 0);
          const int* row = votes.ptr<int>(static_cast<int>(p - p0) + 1);
          int trees = 0;  // every tree votes once
          for (int c = 0; c < votes.cols; ++c) {
            trees += row[c];
            if (column_class[c] >= 0) count[column_class[c]] += row[c];
          }
          for (int k = 0; k < classes; ++k)
            unary[p * classes + k] =
                -std::log((count[k] + 1.0f) / static_cast<float>(trees + classes));
        }
      },
      0, 1);
  ApplyReport report;
  report.unsmoothed = {f.width, f.height, std::vector<uint8_t>(pixels)};
  const std::vector<int> plain = PottsIcm(unary, f.width, f.height, classes, 0, 0);
  const std::vector<int> smooth = PottsIcm(unary, f.width, f.height, classes, options.potts,
                                           options.icm_iterations, &report.icm_passes);
  report.labels = {f.width, f.height, std::vector<uint8_t>(pixels)};
  for (size_t p = 0; p < pixels; ++p) {
    report.unsmoothed.ids[p] = static_cast<uint8_t>(meta.class_ids[plain[p]]);
    report.labels.ids[p] = static_cast<uint8_t>(meta.class_ids[smooth[p]]);
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace geolift::segment
