// The linear SVM on toy sets whose answer is known: separable by one column (whichever its sign),
// the model's JSON, cross-validation, ablation by columns, and the label files.
#include "detect/rescore.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "core/error.h"
#include "core/npy.h"

namespace geolift::detect {
namespace {

// A deterministic value in [-1, 1) for row i, column k.
double Noise(size_t i, size_t k) {
  const double x =
      std::sin(12.9898 * static_cast<double>(i) + 78.233 * static_cast<double>(k)) * 43758.5453;
  return 2 * (x - std::floor(x)) - 1;
}

// 60 rows, 20 true: column 1 is the class (true in [1, 2], false in [-2, -1]) times `sign`;
// column 0 (the "detector score") is noise, as is column 2.
struct Toy {
  FeatureMatrix x;
  std::vector<uint8_t> labels;
};
Toy MakeToy(double sign) {
  Toy t;
  t.x.rows = 60;
  t.x.cols = 3;
  for (size_t i = 0; i < t.x.rows; ++i) {
    const bool positive = i % 3 == 0;
    t.labels.push_back(positive ? 1 : 0);
    const double margin = 1.5 + 0.5 * Noise(i, 1);
    t.x.values.push_back(static_cast<float>(Noise(i, 0)));
    t.x.values.push_back(static_cast<float>(sign * (positive ? margin : -margin)));
    t.x.values.push_back(static_cast<float>(3 * Noise(i, 2)));
  }
  return t;
}

TEST(LinearSvm, SeparatesASeparableSetWhicheverTheSignOfItsColumn) {
  for (double sign : {1.0, -1.0}) {
    const Toy t = MakeToy(sign);
    const LinearModel m = TrainLinearSvm(t.x, t.labels, {});
    const std::vector<double> s = m.ScoreAll(t.x);
    for (size_t i = 0; i < t.x.rows; ++i)
      EXPECT_EQ(s[i] > 0, t.labels[i] == 1) << "sign " << sign << " row " << i << " " << s[i];
    // The separating column carries the weight, with the sign of the data.
    EXPECT_GT(sign * m.weights[1], 0);
    EXPECT_GT(std::abs(m.weights[1]), 3 * std::abs(m.weights[0]));
    EXPECT_GT(std::abs(m.weights[1]), 3 * std::abs(m.weights[2]));
    const CrossValidation cv = CrossValidate(t.x, t.labels, {});
    EXPECT_DOUBLE_EQ(cv.average_precision, 1.0);
    EXPECT_LT(cv.baseline_average_precision, 0.9);
    EXPECT_EQ(cv.fold_of[0], 0);
    EXPECT_EQ(cv.fold_of[3], 1);
  }
}

TEST(LinearSvm, AblationByColumnsLosesTheSeparatingColumn) {
  const Toy t = MakeToy(1);
  SvmOptions without;
  without.columns = {0, 2};
  const CrossValidation cv = CrossValidate(t.x, t.labels, without);
  EXPECT_LT(cv.average_precision, 0.9);
  const LinearModel m = TrainLinearSvm(t.x, t.labels, without);
  EXPECT_EQ(m.columns, (std::vector<size_t>{0, 2}));
  SvmOptions beyond;
  beyond.columns = {5};
  EXPECT_THROW(TrainLinearSvm(t.x, t.labels, beyond), Error);
}

TEST(LinearSvm, ModelJsonRoundTripsAndScoresTheSame) {
  const Toy t = MakeToy(1);
  const LinearModel m = TrainLinearSvm(t.x, t.labels, {});
  const LinearModel back = LinearModel::FromJson(nlohmann::json::parse(m.ToJson().dump()), "M");
  EXPECT_EQ(back.ScoreAll(t.x), m.ScoreAll(t.x));
  EXPECT_DOUBLE_EQ(back.mean[1], m.mean[1]);
  EXPECT_THROW(LinearModel::FromJson(nlohmann::json::parse(R"({"kind": "other"})"), "M"), Error);
  FeatureMatrix narrow{2, 2, {0, 0, 0, 0}};
  EXPECT_THROW(m.ScoreAll(narrow), Error);
}

TEST(LinearSvm, RefusesOneClassAndMismatchedLabels) {
  Toy t = MakeToy(1);
  EXPECT_THROW(TrainLinearSvm(t.x, std::vector<uint8_t>(60, 0), {}), Error);
  EXPECT_THROW(TrainLinearSvm(t.x, std::vector<uint8_t>(59, 1), {}), Error);
  SvmOptions o;
  o.folds = 1;
  EXPECT_THROW(CrossValidate(t.x, t.labels, o), Error);
}

TEST(Labels, FromNpyAndCsv) {
  const auto dir = std::filesystem::temp_directory_path();
  const auto npy = dir / "geolift_rescore_labels.npy";
  const auto csv = dir / "geolift_rescore_labels.csv";
  WriteNpy(npy, std::vector<uint8_t>{1, 0, 1}, {3});
  EXPECT_EQ(ReadLabels(npy), (std::vector<uint8_t>{1, 0, 1}));
  std::ofstream(csv) << "image,index,label\na.jpg,0,1\na.jpg,1,0\n";
  EXPECT_EQ(ReadLabels(csv), (std::vector<uint8_t>{1, 0}));
  std::ofstream(csv) << "1\n0\n2\n";
  try {
    ReadLabels(csv);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("line 3: a label is 0 or 1, not '2'"), std::string::npos)
        << e.what();
  }
  std::filesystem::remove(npy);
  std::filesystem::remove(csv);
}

}  // namespace
}  // namespace geolift::detect
