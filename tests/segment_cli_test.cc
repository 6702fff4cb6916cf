// geolift segment train|apply and geolift eval labels end to end: synthetic photos whose two
// classes share one grey (segment/test_images.h) with their seg-context stacks; the labels segment
// apply writes are what eval labels reads, and the context raises the mean IoU.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "segment/test_images.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using geolift::testing::Json;
using geolift::testing::RunGeolift;
using geolift::testing::RunOk;
using geolift::testing::TempDir;
using geolift::testing::TestDatabase;

TEST(SegmentCli, ContextRaisesTheMeanIouThatEvalLabelsReports) {
  TestDatabase db;  // segment needs none; the fixture brings one anyway
  TempDir dir;
  std::mt19937 rng(5);
  std::vector<segment::testing::SyntheticImage> images;
  for (int i = 0; i < 5; ++i) images.push_back(segment::testing::MakeImage(dir.path(), i, rng));
  std::vector<std::string> train = {"segment", "train", "--images"};
  for (int i = 0; i < 4; ++i) train.push_back(images[i].image.string());
  train.push_back("--truth");
  for (int i = 0; i < 4; ++i) train.push_back(images[i].truth.string());
  train.push_back("--context");
  for (int i = 0; i < 4; ++i) train.push_back(images[i].context.string());
  for (const char* a : {"--trees", "20", "--max-samples", "4000", "--json", "--out"})
    train.push_back(a);
  const nlohmann::json with = Json(RunGeolift(db, [&] {
    auto a = train;
    a.push_back((dir / "ctx.yml").string());
    return a;
  }()));
  EXPECT_EQ(with["context"], true);
  EXPECT_EQ(with["classes"], nlohmann::json({1, 3}));
  const nlohmann::json without = Json(RunGeolift(db, [&] {
    auto a = train;
    a.push_back((dir / "colour.yml").string());
    a.push_back("--no-context");
    return a;
  }()));
  EXPECT_EQ(without["context"], false);

  const auto& test = images[4];
  auto apply_and_score = [&](const std::string& model, bool context, const std::string& out) {
    std::vector<std::string> a = {
        "segment",           "apply", "--model",           (dir / model).string(), "--image",
        test.image.string(), "--out", (dir / out).string()};
    if (context) a.insert(a.end(), {"--context", test.context.string()});
    RunOk(db, a);
    return Json(RunGeolift(db, {"eval", "labels", (dir / out).string(), test.truth.string(),
                                "--ignore", "0", "--json"}));
  };
  const nlohmann::json m_context = apply_and_score("ctx.yml", true, "ctx_labels.npy");
  const nlohmann::json m_colour = apply_and_score("colour.yml", false, "colour_labels.npy");
  const double iou_context = m_context["mean_iou"].get<double>();
  const double iou_colour = m_colour["mean_iou"].get<double>();
  EXPECT_GT(iou_context, 0.9) << m_context.dump();
  EXPECT_GT(iou_context, iou_colour + 0.15) << m_colour.dump();
  // The PNG form reads back as the same ids.
  RunOk(db,
        {"segment", "apply", "--model", (dir / "ctx.yml").string(), "--image", test.image.string(),
         "--context", test.context.string(), "--out", (dir / "ctx_labels.png").string()});
  EXPECT_EQ(segment::ReadLabelImage(dir / "ctx_labels.png").ids,
            segment::ReadLabelImage(dir / "ctx_labels.npy").ids);
  // Errors: a context model without --context, mismatched counts, a missing photo.
  const auto no_ctx =
      RunGeolift(db, {"segment", "apply", "--model", (dir / "ctx.yml").string(), "--image",
                      test.image.string(), "--out", (dir / "x.npy").string()});
  EXPECT_EQ(no_ctx.exit_code, 2);
  EXPECT_NE(no_ctx.err.find("trained with context: give --context"), std::string::npos)
      << no_ctx.err;
  const auto counts = RunGeolift(
      db, {"segment", "train", "--images", test.image.string(), "--truth", test.truth.string(),
           images[0].truth.string(), "--out", (dir / "y.yml").string()});
  EXPECT_EQ(counts.exit_code, 2);
  EXPECT_NE(counts.err.find("one ground-truth label map per image"), std::string::npos)
      << counts.err;
  const auto missing =
      RunGeolift(db, {"segment", "apply", "--model", (dir / "colour.yml").string(), "--image",
                      (dir / "nope.png").string(), "--out", (dir / "x.npy").string()});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("nope.png"), std::string::npos) << missing.err;
}

}  // namespace
}  // namespace geolift
