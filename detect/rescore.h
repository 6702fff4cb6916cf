// Rescoring detections with their context: a linear SVM (OpenCV ml, C-SVC with a linear kernel;
// the paper's C = 4 and a positive-class weight of 4) on standardised features, k-fold
// cross-validation, and the model as JSON: column means and spreads, weights and bias, so that
// applying it needs no library.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace geolift::detect {

// Row-major N x D features.
struct FeatureMatrix {
  size_t rows = 0, cols = 0;
  std::vector<float> values;

  const float* Row(size_t i) const { return values.data() + i * cols; }
};

struct SvmOptions {
  double c = 4;                // the soft margin's penalty
  double positive_weight = 4;  // misclassified positives cost this many times more
  int folds = 5;
  std::vector<size_t> columns;  // the feature columns used (empty: all); for ablations
  int max_iterations = 100'000;

  void Check() const;
};

// score = bias + sum_k weights[k] * (x[columns[k]] - mean[k]) / sd[k]; higher is more likely true.
struct LinearModel {
  std::vector<size_t> columns;
  std::vector<double> mean, sd, weights;
  double bias = 0;
  size_t input_dimensions = 0;            // the D the model was trained on
  std::vector<std::string> column_names;  // from the features' legend, when known

  double Score(const float* row) const;
  std::vector<double> ScoreAll(const FeatureMatrix& x) const;
  nlohmann::json ToJson() const;
  // Errors name `where` and the field.
  static LinearModel FromJson(const nlohmann::json& json, const std::string& where);
};

// Fits the SVM to rows with labels 1 (true) and 0 (false); both classes must be present.
LinearModel TrainLinearSvm(const FeatureMatrix& x, const std::vector<uint8_t>& labels,
                           const SvmOptions& options);

struct CrossValidation {
  std::vector<double> scores;             // each row scored by the model trained without its fold
  std::vector<int> fold_of;               // each row's fold
  double average_precision = 0;           // of the out-of-fold scores, over the labelled positives
  double baseline_average_precision = 0;  // of column 0 (the detector's score) the same way
};

// Folds stratified by class in row order: the i-th positive goes to fold i mod k, as does the
// i-th negative. Each fold must leave both classes to train on.
CrossValidation CrossValidate(const FeatureMatrix& x, const std::vector<uint8_t>& labels,
                              const SvmOptions& options);

// The ranking AP of scores against 0/1 labels, over the labelled positives (not the VOC AP, which
// also counts the objects no detection found: eval detections gives that).
double RankingAveragePrecision(const std::vector<double>& scores,
                               const std::vector<uint8_t>& labels);

// Reads an N x D float .npy (any numeric dtype); Error naming the file unless 2-D.
FeatureMatrix ReadFeatures(const std::filesystem::path& path);
// Labels from .npy (integers 0/1, N or N x 1) or text/CSV (one 0/1 a line, or a header naming a
// "label" column).
std::vector<uint8_t> ReadLabels(const std::filesystem::path& path);

}  // namespace geolift::detect
