#include "segment/segmenter.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "core/error.h"
#include "core/npy.h"
#include "segment/test_images.h"

namespace fs = std::filesystem;

namespace geolift::segment {
namespace {

TEST(Segmenter, PottsIcmFlipsAWeakPixelAmongStrongNeighbours) {
  // 5 x 1, two classes: pixel 2 prefers class 1 weakly (0.2 against 0.5), its neighbours class 0
  // strongly. With potts 1, class 1 costs 0.2 + 2 (two disagreeing neighbours) > 0.5: it flips;
  // with potts 0.1 it costs 0.4 < 0.5 and stays.
  const std::vector<float> unary = {0, 5, 0, 5, 0.5f, 0.2f, 0, 5, 0, 5};
  int passes = 0;
  EXPECT_EQ(PottsIcm(unary, 5, 1, 2, 1.0, 5, &passes), (std::vector<int>{0, 0, 0, 0, 0}));
  EXPECT_EQ(passes, 2);  // one that changes, one that finds nothing to change
  EXPECT_EQ(PottsIcm(unary, 5, 1, 2, 0.1, 5), (std::vector<int>{0, 0, 1, 0, 0}));
  EXPECT_EQ(PottsIcm(unary, 5, 1, 2, 0.0, 5), (std::vector<int>{0, 0, 1, 0, 0}));
}

double Accuracy(const LabelImage& got, const fs::path& truth_path) {
  const LabelImage truth = ReadLabelImage(truth_path);
  size_t right = 0;
  for (size_t i = 0; i < truth.ids.size(); ++i) right += got.ids[i] == truth.ids[i];
  return static_cast<double>(right) / static_cast<double>(truth.ids.size());
}

using testing::MakeImage;
using testing::SyntheticImage;

TEST(Segmenter, ContextTellsApartWhatColourCannot) {
  const fs::path dir = fs::temp_directory_path() / "geolift_segmenter_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::mt19937 rng(11);
  std::vector<SyntheticImage> images;
  for (int i = 0; i < 5; ++i) images.push_back(MakeImage(dir, i, rng));
  std::vector<SegmenterInput> colour, context;
  std::vector<fs::path> truths;
  for (int i = 0; i < 4; ++i) {
    colour.push_back({images[i].image, std::nullopt});
    context.push_back({images[i].image, images[i].context});
    truths.push_back(images[i].truth);
  }
  SegmenterTrainOptions train;
  train.max_samples = 4000;
  train.trees = 20;
  const TrainReport with = TrainSegmenter(context, truths, dir / "ctx.model", train);
  EXPECT_EQ(with.class_ids, (std::vector<int>{1, 3}));
  EXPECT_EQ(with.features, kColourFeatures + 37);
  EXPECT_EQ(with.samples, 4000);
  TrainSegmenter(colour, truths, dir / "colour.model", train);

  const SyntheticImage& test = images[4];
  const double acc_context =
      Accuracy(ApplySegmenter(dir / "ctx.model", {test.image, test.context}).labels, test.truth);
  const double acc_colour = Accuracy(
      ApplySegmenter(dir / "colour.model", {test.image, std::nullopt}).unsmoothed, test.truth);
  EXPECT_GT(acc_context, 0.97);
  EXPECT_LT(acc_colour, 0.8);  // two classes of one grey: near a coin toss
  EXPECT_GT(acc_context, acc_colour + 0.15);

  // A model trained with context needs it, and one without refuses it.
  EXPECT_THROW(ApplySegmenter(dir / "ctx.model", {test.image, std::nullopt}), UsageError);
  EXPECT_THROW(ApplySegmenter(dir / "colour.model", {test.image, test.context}), UsageError);
  // Not a model.
  EXPECT_THROW(ApplySegmenter(test.truth, {test.image, std::nullopt}), Error);
  fs::remove_all(dir);
}

TEST(Segmenter, LabelImagesRoundTripAsNpyAndPng) {
  const fs::path dir = fs::temp_directory_path() / "geolift_label_image_test";
  fs::create_directories(dir);
  const LabelImage labels{3, 2, {0, 1, 2, 3, 4, 5}};
  for (const char* name : {"l.npy", "l.png"}) {
    WriteLabelImage(dir / name, labels);
    const LabelImage back = ReadLabelImage(dir / name);
    EXPECT_EQ(back.width, 3);
    EXPECT_EQ(back.height, 2);
    EXPECT_EQ(back.ids, labels.ids) << name;
  }
  EXPECT_EQ(ReadNpy(dir / "l.npy").dtype, NpyDtype::kUInt8);
  WriteNpy(dir / "bad.npy", std::vector<int32_t>{0, 300}, {1, 2});
  EXPECT_THROW(ReadLabelImage(dir / "bad.npy"), Error);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace geolift::segment
