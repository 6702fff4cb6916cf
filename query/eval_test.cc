#include "query/eval.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"

namespace geolift::query {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(EvalDepth, UniformTwentyPercentOverestimate) {
  // pred = 1.2 gt, with values where that is exact in float.
  const std::vector<float> gt = {5, 10, 20, 2.5f};
  const std::vector<float> pred = {6, 12, 24, 3};
  const DepthMetrics m = EvaluateDepth(pred, gt);
  EXPECT_EQ(m.pixels, 4);
  EXPECT_EQ(m.valid_pixels, 4);
  EXPECT_EQ(m.ValidShare(), 1.0);
  EXPECT_EQ(*m.delta_1_25, 1.0);
  EXPECT_EQ(*m.delta_1_25_2, 1.0);
  EXPECT_EQ(*m.delta_1_25_3, 1.0);
  EXPECT_DOUBLE_EQ(*m.abs_rel, 0.2);
  EXPECT_DOUBLE_EQ(*m.rmse_m, std::sqrt((1.0 + 4.0 + 16.0 + 0.25) / 4.0));
  EXPECT_DOUBLE_EQ(*m.log_rmse, std::log(1.2));
}

TEST(EvalDepth, ThresholdSharesOfAKnownMix) {
  // (gt, pred): delta 1.1 | 1.4 (under-estimate) | exactly 1.25 (not < 1.25) | 1.8 | 3.0.
  const std::vector<float> gt = {10, 14, 4, 10, 10};
  const std::vector<float> pred = {11, 10, 5, 18, 30};
  const DepthMetrics m = EvaluateDepth(pred, gt);
  EXPECT_EQ(m.valid_pixels, 5);
  EXPECT_DOUBLE_EQ(*m.delta_1_25, 1.0 / 5);
  EXPECT_DOUBLE_EQ(*m.delta_1_25_2, 3.0 / 5);
  EXPECT_DOUBLE_EQ(*m.delta_1_25_3, 4.0 / 5);
  EXPECT_DOUBLE_EQ(*m.abs_rel, (0.1 + 4.0 / 14 + 0.25 + 0.8 + 2.0) / 5);
  EXPECT_DOUBLE_EQ(*m.rmse_m, std::sqrt((1.0 + 16 + 1 + 64 + 400) / 5));
  const double l = std::pow(std::log(1.1), 2) + std::pow(std::log(1.4), 2) +
                   std::pow(std::log(1.25), 2) + std::pow(std::log(1.8), 2) +
                   std::pow(std::log(3.0), 2);
  EXPECT_NEAR(*m.log_rmse, std::sqrt(l / 5), 1e-7);  // float inputs: ln(11/10) is not exact
}

TEST(EvalDepth, NonFiniteAndNonPositivePixelsAreLeftOut) {
  const std::vector<float> gt = {10, kNaN, 0, -1, kInf, 10, 10, 10};
  const std::vector<float> pred = {12, 10, 10, 10, 10, kNaN, 0, 10};
  const DepthMetrics m = EvaluateDepth(pred, gt);
  EXPECT_EQ(m.pixels, 8);
  EXPECT_EQ(m.valid_pixels, 2);
  EXPECT_EQ(m.no_gt_pixels, 4);
  EXPECT_EQ(m.no_pred_pixels, 2);
  EXPECT_DOUBLE_EQ(m.ValidShare(), 0.25);
  EXPECT_DOUBLE_EQ(*m.abs_rel, 0.1);  // (0.2 + 0) / 2
  EXPECT_DOUBLE_EQ(*m.rmse_m, std::sqrt(2.0));
  EXPECT_EQ(*m.delta_1_25, 1.0);
}

TEST(EvalDepth, RangeBoundsTheGroundTruth) {
  const std::vector<float> gt = {0.5f, 1, 10, 80, 81};
  const std::vector<float> pred = {0.5f, 2, 10, 80, 81};
  DepthEvalOptions o;
  o.min_depth_m = 1;
  o.max_depth_m = 80;
  const DepthMetrics m = EvaluateDepth(pred, gt, o);
  EXPECT_EQ(m.valid_pixels, 3) << "bounds are included";
  EXPECT_EQ(m.out_of_range_pixels, 2);
  EXPECT_DOUBLE_EQ(*m.abs_rel, 1.0 / 3);
  EXPECT_DOUBLE_EQ(*m.delta_1_25, 2.0 / 3);
  // A prediction beyond the range still counts (it is not clipped, nor dropped).
  const DepthMetrics far = EvaluateDepth(std::vector<float>{500}, std::vector<float>{50}, o);
  EXPECT_EQ(far.valid_pixels, 1);
  EXPECT_DOUBLE_EQ(*far.abs_rel, 9.0);
}

TEST(EvalDepth, NothingValidAndBadArguments) {
  const DepthMetrics none = EvaluateDepth(std::vector<float>{1, 2}, std::vector<float>{kNaN, 0});
  EXPECT_EQ(none.valid_pixels, 0);
  EXPECT_FALSE(none.delta_1_25 || none.abs_rel || none.rmse_m || none.log_rmse);
  EXPECT_TRUE(DepthMetricsJson(none)["abs_rel"].is_null());
  EXPECT_EQ(DepthMetricsJson(none)["valid_share"], 0.0);

  EXPECT_NE(ErrorOf([] {
              EvaluateDepth(std::vector<float>{1}, std::vector<float>{1, 2});
            }).find("differ in size"),
            std::string::npos);
  DepthEvalOptions o;
  o.min_depth_m = 10;
  o.max_depth_m = 5;
  EXPECT_THROW(o.Check(), UsageError);
  o.min_depth_m = -1;
  o.max_depth_m.reset();
  EXPECT_THROW(o.Check(), UsageError);
  o.min_depth_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(o.Check(), UsageError);
}

TEST(EvalDepth, JsonAndTextCarryEveryMetric) {
  const DepthMetrics m =
      EvaluateDepth(std::vector<float>{6, 12, kNaN}, std::vector<float>{5, 10, 10});
  const nlohmann::json j = DepthMetricsJson(m);
  for (const char* key : {"delta_1_25", "delta_1_25_2", "delta_1_25_3", "abs_rel", "rmse_m",
                          "log_rmse", "valid_pixels", "valid_share", "pixels"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["valid_pixels"], 2);
  EXPECT_EQ(j["pixels"], 3);
  const std::string text = FormatDepthMetrics(m);
  for (const char* word : {"valid pixels", "2 of 3 (66.67%)", "delta < 1.25^3", "abs rel", "0.2000",
                           "rmse", "log rmse", "1 without a prediction"}) {
    EXPECT_NE(text.find(word), std::string::npos) << word << "\n" << text;
  }
}

// gt   0 0 1 1      pred 0 1 1 1
//      1 2 2 2           2 2 2 0
const std::vector<int64_t> kGt = {0, 0, 1, 1, 1, 2, 2, 2};
const std::vector<int64_t> kPred = {0, 1, 1, 1, 2, 2, 2, 0};

const ClassIou& Class(const LabelMetrics& m, int64_t id) {
  for (const ClassIou& c : m.classes) {
    if (c.id == id) return c;
  }
  throw std::runtime_error("no class " + std::to_string(id));
}

TEST(EvalLabels, IouOfAHandMadeMap) {
  const LabelMetrics m = EvaluateLabels(kPred, kGt);
  ASSERT_EQ(m.classes.size(), 3u);
  // class 0: gt {0, 1}, pred {0, 7}: 1 / 3.   class 1: gt {2, 3, 4}, pred {1, 2, 3}: 2 / 4.
  // class 2: gt {5, 6, 7}, pred {4, 5, 6}: 2 / 4.
  EXPECT_DOUBLE_EQ(*Class(m, 0).iou, 1.0 / 3);
  EXPECT_DOUBLE_EQ(*Class(m, 1).iou, 0.5);
  EXPECT_DOUBLE_EQ(*Class(m, 2).iou, 0.5);
  EXPECT_EQ(Class(m, 1).gt_pixels, 3);
  EXPECT_EQ(Class(m, 1).pred_pixels, 3);
  EXPECT_EQ(Class(m, 1).intersection, 2);
  EXPECT_EQ(Class(m, 2).name, "2") << "named by id without a legend";
  EXPECT_DOUBLE_EQ(*m.mean_iou, (1.0 / 3 + 0.5 + 0.5) / 3);
  EXPECT_DOUBLE_EQ(*m.pixel_accuracy, 5.0 / 8);
  EXPECT_EQ(m.pixels, 8);
  EXPECT_EQ(m.ignored_pixels, 0);
}

TEST(EvalLabels, IgnoredGroundTruthIsLeftOutEntirely) {
  LabelEvalOptions o;
  o.ignore_ids = {0};
  const LabelMetrics m = EvaluateLabels(kPred, kGt, o);
  // Pixels 0 and 1 are gone (pixel 1's wrong "1" no longer counts against class 1); pixel 7's
  // predicted 0 still counts against class 2.
  ASSERT_EQ(m.classes.size(), 2u);
  EXPECT_DOUBLE_EQ(*Class(m, 1).iou, 2.0 / 3);
  EXPECT_DOUBLE_EQ(*Class(m, 2).iou, 0.5);
  EXPECT_DOUBLE_EQ(*m.mean_iou, (2.0 / 3 + 0.5) / 2);
  EXPECT_DOUBLE_EQ(*m.pixel_accuracy, 4.0 / 6);
  EXPECT_EQ(m.pixels, 6);
  EXPECT_EQ(m.ignored_pixels, 2);
}

TEST(EvalLabels, AbsentClassesAreNullAndLeftOutOfTheMean) {
  LabelEvalOptions o;
  o.names = {{0, "unknown"},  {1, "building"}, {2, "plants"},
             {3, "pavement"}, {4, "water"},    {5, "sky"}};
  const LabelMetrics m = EvaluateLabels(kPred, kGt, o);
  ASSERT_EQ(m.classes.size(), 6u);
  EXPECT_EQ(Class(m, 1).name, "building");
  for (int64_t id : {3, 4, 5}) {
    EXPECT_FALSE(Class(m, id).iou.has_value()) << id;
    EXPECT_EQ(Class(m, id).gt_pixels, 0);
  }
  EXPECT_EQ(m.PresentClasses(), 3);
  EXPECT_DOUBLE_EQ(*m.mean_iou, (1.0 / 3 + 0.5 + 0.5) / 3);
  const nlohmann::json j = LabelMetricsJson(m);
  EXPECT_TRUE(j["classes"][4]["iou"].is_null());
  EXPECT_EQ(j["classes"][4]["name"], "water");
  EXPECT_EQ(j["pixels"], 8);
  const std::string text = FormatLabelMetrics(m);
  EXPECT_NE(text.find("absent"), std::string::npos) << text;
  EXPECT_NE(text.find("3 of 6 classes present"), std::string::npos) << text;
}

TEST(EvalLabels, PredictedOnlyClassesScoreZeroAndCount) {
  // 9 is predicted where the gt says 1: class 9 has IoU 0 and pulls the mean down; class 7 is only
  // predicted where the gt is ignored: absent.
  const std::vector<int64_t> gt = {1, 1, 255, 255};
  const std::vector<int64_t> pred = {1, 9, 7, 1};
  LabelEvalOptions o;
  o.ignore_ids = {255};
  const LabelMetrics m = EvaluateLabels(pred, gt, o);
  ASSERT_EQ(m.classes.size(), 3u);
  EXPECT_DOUBLE_EQ(*Class(m, 1).iou, 0.5);
  EXPECT_EQ(*Class(m, 9).iou, 0.0);
  EXPECT_FALSE(Class(m, 7).iou.has_value());
  EXPECT_DOUBLE_EQ(*m.mean_iou, 0.25);
  EXPECT_DOUBLE_EQ(*m.pixel_accuracy, 0.5);
}

TEST(EvalLabels, WideIdsGiveTheSameAnswer) {
  // Ids far apart take the hash-map path; shifting them must not change the metrics.
  std::vector<int64_t> gt, pred;
  for (int64_t v : kGt) gt.push_back(v * 1'000'000'000'000 - 5);
  for (int64_t v : kPred) pred.push_back(v * 1'000'000'000'000 - 5);
  const LabelMetrics m = EvaluateLabels(pred, gt);
  ASSERT_EQ(m.classes.size(), 3u);
  EXPECT_EQ(m.classes[0].id, -5);
  EXPECT_DOUBLE_EQ(*m.mean_iou, (1.0 / 3 + 0.5 + 0.5) / 3);
  EXPECT_DOUBLE_EQ(*m.pixel_accuracy, 5.0 / 8);
}

TEST(EvalLabels, EmptyAndMismatched) {
  const LabelMetrics m = EvaluateLabels({}, {});
  EXPECT_TRUE(m.classes.empty());
  EXPECT_FALSE(m.mean_iou || m.pixel_accuracy);
  EXPECT_NE(ErrorOf([] {
              EvaluateLabels(std::vector<int64_t>{1}, std::vector<int64_t>{1, 2});
            }).find("differ in size"),
            std::string::npos);
}

TEST(EvalLabels, Legends) {
  const auto a = ParseLabelLegend(nlohmann::json::parse(R"({"0": "unknown", "1": "building"})"),
                                  "labels.json");
  EXPECT_EQ(a, (std::map<int64_t, std::string>{{0, "unknown"}, {1, "building"}}));
  const auto b = ParseLabelLegend(
      nlohmann::json::parse(R"({"5": {"name": "sky", "rgb": [70, 130, 180]}})"), "labels.json");
  EXPECT_EQ(b.at(5), "sky");
  const auto c = ParseLabelLegend(nlohmann::json::parse(R"([{"id": 2, "name": "plants"}])"), "l");
  EXPECT_EQ(c.at(2), "plants");
  auto error = [](const char* text) {
    return ErrorOf([&] { ParseLabelLegend(nlohmann::json::parse(text), "labels.json"); });
  };
  EXPECT_NE(error(R"({"one": "building"})").find("labels.json: key \"one\" is not a class id"),
            std::string::npos);
  EXPECT_NE(error(R"({"1": 7})").find("non-empty string"), std::string::npos);
  EXPECT_NE(error(R"("building")").find("a legend is a JSON object"), std::string::npos);
  EXPECT_NE(ErrorOf([] { ReadLabelLegend("/nonexistent/labels.json"); }).find("cannot be read"),
            std::string::npos);
}

}  // namespace
}  // namespace geolift::query
