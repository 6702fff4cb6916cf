#include "detect/rescore.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/ml.hpp>
#include <sstream>

#include "core/error.h"
#include "core/input_file.h"
#include "core/npy.h"
#include "detect/average_precision.h"

namespace geolift::detect {
namespace {

std::vector<size_t> ColumnsUsed(const SvmOptions& o, size_t cols) {
  if (o.columns.empty()) {
    std::vector<size_t> all(cols);
    for (size_t k = 0; k < cols; ++k) all[k] = k;
    return all;
  }
  for (size_t k : o.columns)
    if (k >= cols) Fail("feature column {} does not exist (the features have {})", k, cols);
  return o.columns;
}

void CheckLabels(const FeatureMatrix& x, const std::vector<uint8_t>& labels) {
  if (labels.size() != x.rows)
    Fail("{} labels for {} feature rows: give one label per detection, in file order",
         labels.size(), x.rows);
  size_t pos = 0;
  for (uint8_t y : labels) {
    if (y > 1) Fail("labels must be 0 or 1, not {}", y);
    pos += y;
  }
  if (pos == 0 || pos == labels.size())
    Fail("the labels must hold both classes to train on ({} true of {})", pos, labels.size());
}

// The model's standardised view of the chosen columns, as OpenCV's CV_32F samples.
cv::Mat Standardised(const FeatureMatrix& x, const std::vector<size_t>& rows,
                     const LinearModel& m) {
  cv::Mat out(static_cast<int>(rows.size()), static_cast<int>(m.columns.size()), CV_32F);
  for (size_t r = 0; r < rows.size(); ++r) {
    const float* row = x.Row(rows[r]);
    for (size_t k = 0; k < m.columns.size(); ++k)
      out.at<float>(static_cast<int>(r), static_cast<int>(k)) =
          static_cast<float>((row[m.columns[k]] - m.mean[k]) / m.sd[k]);
  }
  return out;
}

LinearModel TrainOnRows(const FeatureMatrix& x, const std::vector<uint8_t>& labels,
                        const std::vector<size_t>& rows, const SvmOptions& o) {
  LinearModel m;
  m.input_dimensions = x.cols;
  m.columns = ColumnsUsed(o, x.cols);
  for (size_t col : m.columns) {
    double sum = 0, sum2 = 0;
    for (size_t r : rows) sum += x.Row(r)[col];
    const double mean = sum / static_cast<double>(rows.size());
    for (size_t r : rows) sum2 += (x.Row(r)[col] - mean) * (x.Row(r)[col] - mean);
    const double sd = std::sqrt(sum2 / static_cast<double>(rows.size()));
    m.mean.push_back(mean);
    // A constant column carries nothing; 1 keeps it at zero rather than dividing by zero.
    m.sd.push_back(sd > 1e-12 ? sd : 1.0);
  }
  const cv::Mat samples = Standardised(x, rows, m);
  cv::Mat responses(static_cast<int>(rows.size()), 1, CV_32S);
  for (size_t r = 0; r < rows.size(); ++r) responses.at<int>(static_cast<int>(r)) = labels[rows[r]];
  cv::Ptr<cv::ml::SVM> svm = cv::ml::SVM::create();
  svm->setType(cv::ml::SVM::C_SVC);
  svm->setKernel(cv::ml::SVM::LINEAR);
  svm->setC(o.c);
  // Class weights in the order of the sorted class labels: 0, then 1.
  svm->setClassWeights((cv::Mat_<double>(2, 1) << 1.0, o.positive_weight));
  svm->setTermCriteria(
      cv::TermCriteria(cv::TermCriteria::MAX_ITER + cv::TermCriteria::EPS, o.max_iterations, 1e-6));
  if (!svm->train(cv::ml::TrainData::create(samples, cv::ml::ROW_SAMPLE, responses)))
    Fail("the SVM did not train ({} rows, {} columns)", rows.size(), m.columns.size());
  // A linear SVM keeps one compressed support vector: decision = alpha * sv . x - rho.
  const cv::Mat sv = svm->getSupportVectors();
  cv::Mat alpha, sv_index;
  const double rho = svm->getDecisionFunction(0, alpha, sv_index);
  alpha.convertTo(alpha, CV_64F);
  m.weights.assign(m.columns.size(), 0.0);
  for (int s = 0; s < sv.rows; ++s)
    for (size_t k = 0; k < m.columns.size(); ++k)
      m.weights[k] += alpha.at<double>(s) * sv.at<float>(s, static_cast<int>(k));
  m.bias = -rho;
  // OpenCV's sign convention for which class is positive is its own: fix it by its prediction of
  // the sample the decision is surest about, so that a higher score means "true".
  size_t surest = 0;
  double surest_abs = -1;
  for (size_t r = 0; r < rows.size(); ++r) {
    const double s = std::abs(m.Score(x.Row(rows[r])));
    if (s > surest_abs) surest_abs = s, surest = r;
  }
  const float predicted = svm->predict(samples.row(static_cast<int>(surest)));
  if ((predicted > 0.5f) != (m.Score(x.Row(rows[surest])) > 0)) {
    for (double& w : m.weights) w = -w;
    m.bias = -m.bias;
  }
  return m;
}

}  // namespace

void SvmOptions::Check() const {
  if (!(c > 0 && std::isfinite(c))) Fail("C must be positive, not {}", c);
  if (!(positive_weight > 0 && std::isfinite(positive_weight)))
    Fail("the positive class weight must be positive, not {}", positive_weight);
  if (folds < 2 || folds > 100) Fail("--folds must be in [2, 100], not {}", folds);
  if (max_iterations < 1) Fail("max_iterations must be positive");
}

double LinearModel::Score(const float* row) const {
  double s = bias;
  for (size_t k = 0; k < columns.size(); ++k) s += weights[k] * (row[columns[k]] - mean[k]) / sd[k];
  return s;
}

std::vector<double> LinearModel::ScoreAll(const FeatureMatrix& x) const {
  if (x.cols != input_dimensions)
    Fail("the features have {} columns but the model was trained on {}", x.cols, input_dimensions);
  std::vector<double> out(x.rows);
  for (size_t r = 0; r < x.rows; ++r) out[r] = Score(x.Row(r));
  return out;
}

nlohmann::json LinearModel::ToJson() const {
  nlohmann::json j = {{"kind", "geolift linear svm"},
                      {"input_dimensions", input_dimensions},
                      {"columns", columns},
                      {"mean", mean},
                      {"sd", sd},
                      {"weights", weights},
                      {"bias", bias}};
  if (!column_names.empty()) j["column_names"] = column_names;
  return j;
}

LinearModel LinearModel::FromJson(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object() || j.value("kind", "") != "geolift linear svm")
    Fail("{}: not a model geolift rescore train wrote (\"kind\": \"geolift linear svm\")", where);
  LinearModel m;
  try {
    m.input_dimensions = j.at("input_dimensions").get<size_t>();
    m.columns = j.at("columns").get<std::vector<size_t>>();
    m.mean = j.at("mean").get<std::vector<double>>();
    m.sd = j.at("sd").get<std::vector<double>>();
    m.weights = j.at("weights").get<std::vector<double>>();
    m.bias = j.at("bias").get<double>();
    if (j.contains("column_names"))
      m.column_names = j["column_names"].get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: a model field is missing or of the wrong type: {}", where, e.what());
  }
  const size_t k = m.columns.size();
  if (m.mean.size() != k || m.sd.size() != k || m.weights.size() != k)
    Fail("{}: columns, mean, sd and weights must have the same length", where);
  for (size_t c : m.columns)
    if (c >= m.input_dimensions) Fail("{}: column {} beyond input_dimensions", where, c);
  for (double s : m.sd)
    if (!(s > 0)) Fail("{}: every sd must be positive", where);
  return m;
}

LinearModel TrainLinearSvm(const FeatureMatrix& x, const std::vector<uint8_t>& labels,
                           const SvmOptions& options) {
  options.Check();
  CheckLabels(x, labels);
  std::vector<size_t> rows(x.rows);
  for (size_t r = 0; r < x.rows; ++r) rows[r] = r;
  return TrainOnRows(x, labels, rows, options);
}

CrossValidation CrossValidate(const FeatureMatrix& x, const std::vector<uint8_t>& labels,
                              const SvmOptions& options) {
  options.Check();
  CheckLabels(x, labels);
  const int k = options.folds;
  CrossValidation cv;
  cv.fold_of.resize(x.rows);
  size_t seen[2] = {0, 0};
  for (size_t r = 0; r < x.rows; ++r) cv.fold_of[r] = static_cast<int>(seen[labels[r]]++ % k);
  if (seen[1] < static_cast<size_t>(k) || seen[0] < static_cast<size_t>(k))
    Fail("{}-fold cross-validation needs at least {} true and {} false detections ({} and {})", k,
         k, k, seen[1], seen[0]);
  cv.scores.assign(x.rows, 0.0);
  for (int f = 0; f < k; ++f) {
    std::vector<size_t> train;
    for (size_t r = 0; r < x.rows; ++r)
      if (cv.fold_of[r] != f) train.push_back(r);
    const LinearModel m = TrainOnRows(x, labels, train, options);
    for (size_t r = 0; r < x.rows; ++r)
      if (cv.fold_of[r] == f) cv.scores[r] = m.Score(x.Row(r));
  }
  cv.average_precision = RankingAveragePrecision(cv.scores, labels);
  std::vector<double> raw(x.rows);
  for (size_t r = 0; r < x.rows; ++r) raw[r] = x.Row(r)[0];
  cv.baseline_average_precision = RankingAveragePrecision(raw, labels);
  return cv;
}

double RankingAveragePrecision(const std::vector<double>& scores,
                               const std::vector<uint8_t>& labels) {
  size_t positives = 0;
  for (uint8_t y : labels) positives += y ? 1 : 0;
  return AveragePrecision(scores, labels, positives).average_precision;
}

FeatureMatrix ReadFeatures(const std::filesystem::path& path) {
  const NpyArray a = ReadNpy(path);
  if (a.shape.size() != 2 || a.shape[1] == 0)
    Fail("{}: features must be a 2-D N x D array, not shape {}", path.string(),
         NpyShapeText(a.shape));
  FeatureMatrix x;
  x.rows = a.shape[0];
  x.cols = a.shape[1];
  x.values = a.AsFloat();
  for (size_t i = 0; i < x.values.size(); ++i)
    if (!std::isfinite(x.values[i]))
      Fail("{}: row {}, column {} is not finite", path.string(), i / x.cols, i % x.cols);
  return x;
}

std::vector<uint8_t> ReadLabels(const std::filesystem::path& path) {
  std::vector<uint8_t> out;
  auto add = [&](int64_t v, const std::string& where) {
    if (v != 0 && v != 1) Fail("{}: a label is 0 or 1, not {}", where, v);
    out.push_back(static_cast<uint8_t>(v));
  };
  if (path.extension() == ".npy") {
    const NpyArray a = ReadNpy(path);
    if (!(a.shape.size() == 1 || (a.shape.size() == 2 && a.shape[1] == 1)))
      Fail("{}: labels must be N or N x 1, not shape {}", path.string(), NpyShapeText(a.shape));
    const std::vector<int64_t> v = a.AsInt64();
    for (size_t i = 0; i < v.size(); ++i)
      add(v[i], fmt::format("{}: element {}", path.string(), i));
    return out;
  }
  std::istringstream in(ReadTextFile(path));
  std::string line;
  size_t line_no = 0, column = 0;
  bool header_seen = false;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    std::vector<std::string> fields;
    std::stringstream ls(line);
    for (std::string f; std::getline(ls, f, ',');) {
      const auto b = f.find_first_not_of(" \t"), e = f.find_last_not_of(" \t");
      fields.push_back(b == std::string::npos ? "" : f.substr(b, e - b + 1));
    }
    if (!header_seen && !out.size() && (fields[0].empty() || !std::isdigit(fields[0][0]))) {
      const auto it = std::find(fields.begin(), fields.end(), "label");
      if (it == fields.end())
        Fail("{}: line {}: a header must name a \"label\" column", path.string(), line_no);
      column = static_cast<size_t>(it - fields.begin());
      header_seen = true;
      continue;
    }
    const std::string where = fmt::format("{}: line {}", path.string(), line_no);
    if (column >= fields.size()) Fail("{}: no label column", where);
    if (fields[column] != "0" && fields[column] != "1")
      Fail("{}: a label is 0 or 1, not '{}'", where, fields[column]);
    add(fields[column] == "1" ? 1 : 0, where);
  }
  return out;
}

}  // namespace geolift::detect
