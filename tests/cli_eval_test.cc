// geolift eval depth|labels end to end: npy files written with core/npy, the binary's JSON and text
// output, and its errors.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "core/npy.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::TempDir;
using testing::TestDatabase;

#define EXPECT_CONTAINS(text, part) \
  EXPECT_NE(std::string(text).find(part), std::string::npos) << "'" << (text) << "'"

TEST(CliEval, DepthMetricsAsJson) {
  TestDatabase db;  // eval needs none; the fixture brings one anyway
  TempDir dir;
  // 2 x 3: four pixels 20% too far, one exactly right, one without ground truth.
  WriteNpy(dir / "gt.npy", std::vector<float>{5, 10, 20, 2.5f, 8, std::nanf("")}, {2, 3});
  WriteNpy(dir / "pred.npy", std::vector<double>{6, 12, 24, 3, 8, 7}, {2, 3});
  const CliResult r = RunGeolift(
      db, {"eval", "depth", (dir / "pred.npy").string(), (dir / "gt.npy").string(), "--json"});
  const nlohmann::json j = Json(r);
  EXPECT_EQ(j["pixels"], 6);
  EXPECT_EQ(j["valid_pixels"], 5);
  EXPECT_DOUBLE_EQ(j["valid_share"].get<double>(), 5.0 / 6);
  EXPECT_EQ(j["delta_1_25"], 1.0);
  EXPECT_EQ(j["delta_1_25_2"], 1.0);
  EXPECT_EQ(j["delta_1_25_3"], 1.0);
  EXPECT_NEAR(j["abs_rel"].get<double>(), 0.2 * 4 / 5, 1e-12);
  EXPECT_NEAR(j["rmse_m"].get<double>(), std::sqrt((1 + 4 + 16 + 0.25) / 5), 1e-12);
  EXPECT_NEAR(j["log_rmse"].get<double>(), std::sqrt(4 * std::pow(std::log(1.2), 2) / 5), 1e-7);

  // --max-depth leaves out the 20 m ground-truth pixel.
  const nlohmann::json capped =
      Json(RunGeolift(db, {"eval", "depth", (dir / "pred.npy").string(), (dir / "gt.npy").string(),
                           "--max-depth", "15", "--json"}));
  EXPECT_EQ(capped["valid_pixels"], 4);

  const CliResult text =
      RunGeolift(db, {"eval", "depth", (dir / "pred.npy").string(), (dir / "gt.npy").string()});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  for (const char* word :
       {"valid pixels", "5 of 6", "delta < 1.25", "abs rel", "0.1600", "rmse", "log rmse"}) {
    EXPECT_CONTAINS(text.out, word);
  }
}

TEST(CliEval, LabelMetricsAsJson) {
  TestDatabase db;
  TempDir dir;
  // gt 0 0 1 1 / 1 2 2 2, pred 0 1 1 1 / 2 2 2 0 (the hand-made map of query/eval_test.cc).
  WriteNpy(dir / "gt.npy", std::vector<uint8_t>{0, 0, 1, 1, 1, 2, 2, 2}, {2, 4});
  WriteNpy(dir / "pred.npy", std::vector<int64_t>{0, 1, 1, 1, 2, 2, 2, 0}, {2, 4});
  {
    std::ofstream legend(dir / "labels.json");
    legend << R"({"0": "unknown", "1": "building", "2": "plants", "3": "pavement"})";
  }
  const nlohmann::json j =
      Json(RunGeolift(db, {"eval", "labels", (dir / "pred.npy").string(), (dir / "gt.npy").string(),
                           "--legend", (dir / "labels.json").string(), "--json"}));
  ASSERT_EQ(j["classes"].size(), 4u);
  EXPECT_EQ(j["classes"][0]["name"], "unknown");
  EXPECT_DOUBLE_EQ(j["classes"][0]["iou"].get<double>(), 1.0 / 3);
  EXPECT_EQ(j["classes"][1]["name"], "building");
  EXPECT_DOUBLE_EQ(j["classes"][1]["iou"].get<double>(), 0.5);
  EXPECT_EQ(j["classes"][1]["gt_pixels"], 3);
  EXPECT_EQ(j["classes"][1]["pred_pixels"], 3);
  EXPECT_DOUBLE_EQ(j["classes"][2]["iou"].get<double>(), 0.5);
  EXPECT_EQ(j["classes"][3]["name"], "pavement");
  EXPECT_TRUE(j["classes"][3]["iou"].is_null()) << "absent";
  EXPECT_DOUBLE_EQ(j["mean_iou"].get<double>(), (1.0 / 3 + 0.5 + 0.5) / 3);
  EXPECT_DOUBLE_EQ(j["pixel_accuracy"].get<double>(), 5.0 / 8);
  EXPECT_EQ(j["pixels"], 8);

  // --ignore 0 leaves out the gt-0 pixels; several ids after one flag work too.
  for (const std::vector<std::string>& ignore :
       {std::vector<std::string>{"--ignore", "0"}, std::vector<std::string>{"--ignore", "0", "255"},
        std::vector<std::string>{"--ignore", "0", "--ignore", "255"}}) {
    std::vector<std::string> args = {"eval", "labels", (dir / "pred.npy").string(),
                                     (dir / "gt.npy").string(), "--json"};
    args.insert(args.end(), ignore.begin(), ignore.end());
    const nlohmann::json k = Json(RunGeolift(db, args));
    EXPECT_EQ(k["pixels"], 6);
    EXPECT_EQ(k["classes"].size(), 2u) << k.dump();
    EXPECT_DOUBLE_EQ(k["mean_iou"].get<double>(), (2.0 / 3 + 0.5) / 2);
    EXPECT_EQ(k["classes"][0]["name"], "1") << "named by id without a legend";
  }

  const CliResult text =
      RunGeolift(db, {"eval", "labels", (dir / "pred.npy").string(), (dir / "gt.npy").string(),
                      "--legend", (dir / "labels.json").string()});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  for (const char* word :
       {"building", "0.5000", "absent", "mean IoU", "0.4444", "pixel accuracy", "0.6250"}) {
    EXPECT_CONTAINS(text.out, word);
  }
}

TEST(CliEval, ShapeMismatchAndMissingFilesExitOne) {
  TestDatabase db;
  TempDir dir;
  WriteNpy(dir / "a.npy", std::vector<float>(6, 1.0f), {2, 3});
  WriteNpy(dir / "b.npy", std::vector<float>(6, 1.0f), {3, 2});
  const std::string a = (dir / "a.npy").string(), b = (dir / "b.npy").string();
  for (const char* kind : {"depth", "labels"}) {
    const CliResult mismatch = RunGeolift(db, {"eval", kind, a, b});
    EXPECT_EQ(mismatch.exit_code, 1) << kind;
    EXPECT_CONTAINS(mismatch.err, a + " has shape (2, 3) but " + b + " has shape (3, 2)");
    const CliResult missing = RunGeolift(db, {"eval", kind, a, (dir / "missing.npy").string()});
    EXPECT_EQ(missing.exit_code, 1) << kind;
    EXPECT_CONTAINS(missing.err, (dir / "missing.npy").string());
  }
  // A (1, 2, 3) batch of one compares with a (2, 3) map.
  WriteNpy(dir / "c.npy", std::vector<float>(6, 1.0f), {1, 2, 3});
  EXPECT_EQ(Json(RunGeolift(
                db, {"eval", "depth", (dir / "c.npy").string(), a, "--json"}))["valid_pixels"],
            6);
  // Not an npy file; a float label map that is not whole numbers; nothing valid.
  { std::ofstream(dir / "text.npy") << "1,2,3\n"; }
  const CliResult text = RunGeolift(db, {"eval", "depth", (dir / "text.npy").string(), a});
  EXPECT_EQ(text.exit_code, 1);
  EXPECT_CONTAINS(text.err, "text.npy: not an npy file");
  WriteNpy(dir / "half.npy", std::vector<float>{0.5f, 1, 1, 1, 1, 1}, {2, 3});
  const CliResult half = RunGeolift(db, {"eval", "labels", (dir / "half.npy").string(), a});
  EXPECT_EQ(half.exit_code, 1);
  EXPECT_CONTAINS(half.err, "half.npy: element 0 is 0.5, not a whole number");
  WriteNpy(dir / "zero.npy", std::vector<float>(6, 0.0f), {2, 3});
  const CliResult none = RunGeolift(db, {"eval", "depth", a, (dir / "zero.npy").string()});
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_CONTAINS(none.err, "no pixel has a valid depth");
  // Flags that cannot be acted on are usage errors.
  EXPECT_EQ(
      RunGeolift(db, {"eval", "depth", a, b, "--min-depth", "5", "--max-depth", "1"}).exit_code, 2);
  EXPECT_EQ(RunGeolift(db, {"eval"}).exit_code, 2);
}

TEST(CliEval, HelpTeachesTheMetrics) {
  TestDatabase db;
  const CliResult top = RunGeolift(db, {"--help"});
  EXPECT_CONTAINS(top.out, "eval");
  const CliResult depth = RunGeolift(db, {"eval", "depth", "--help"});
  EXPECT_EQ(depth.exit_code, 0);
  for (const char* word : {"delta < 1.25", "abs rel", "rmse", "log rmse", "--min-depth",
                           "--max-depth", "--json", "Example", "geolift eval depth"}) {
    EXPECT_CONTAINS(depth.out, word);
  }
  const CliResult labels = RunGeolift(db, {"eval", "labels", "--help"});
  EXPECT_EQ(labels.exit_code, 0);
  for (const char* word : {"IoU", "mean IoU", "pixel accuracy", "absent", "--legend", "--ignore",
                           "Example", "geolift eval labels"}) {
    EXPECT_CONTAINS(labels.out, word);
  }
}

}  // namespace
}  // namespace geolift
