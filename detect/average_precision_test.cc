// VOC matching and average precision on hand-made detections whose AP is worked out by hand.
#include "detect/average_precision.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace geolift::detect {
namespace {

TEST(IntersectionOverUnion, OfBoxesByHand) {
  EXPECT_DOUBLE_EQ(IntersectionOverUnion({0, 0, 10, 10}, {0, 0, 10, 10}), 1.0);
  // Overlap 5 x 10 = 50; union 100 + 100 - 50 = 150.
  EXPECT_DOUBLE_EQ(IntersectionOverUnion({0, 0, 10, 10}, {5, 0, 15, 10}), 50.0 / 150);
  EXPECT_DOUBLE_EQ(IntersectionOverUnion({0, 0, 10, 10}, {10, 0, 20, 10}), 0.0);
}

TEST(AveragePrecision, PerfectRankingIsOne) {
  const auto pr = AveragePrecision({0.9, 0.8, 0.1}, {1, 1, 0}, 2);
  EXPECT_DOUBLE_EQ(pr.average_precision, 1.0);
}

TEST(AveragePrecision, HalfTheObjectsFoundPerfectlyIsOneHalf) {
  // Two of four objects found, ranked first: recall reaches 0.5 at precision 1.
  const auto pr = AveragePrecision({0.9, 0.8}, {1, 1}, 4);
  EXPECT_DOUBLE_EQ(pr.average_precision, 0.5);
}

TEST(AveragePrecision, TextbookExampleWithInterpolation) {
  // 5 objects; ranked: T F T T F F T (scores 7 .. 1). Precision after each: 1, 1/2, 2/3, 3/4,
  // 3/5, 1/2, 4/7; recall steps of 1/5 at ranks 1, 3, 4, 7. The interpolated precision at each
  // step (the best at that recall or beyond): 1, 3/4, 3/4, 4/7. AP = (1 + 3/4 + 3/4 + 4/7) / 5.
  const auto pr = AveragePrecision({7, 6, 5, 4, 3, 2, 1}, {1, 0, 1, 1, 0, 0, 1}, 5);
  EXPECT_NEAR(pr.average_precision, (1 + 0.75 + 0.75 + 4.0 / 7) / 5, 1e-12);
  ASSERT_EQ(pr.precision.size(), 7u);
  EXPECT_DOUBLE_EQ(pr.precision[2], 2.0 / 3);
  EXPECT_DOUBLE_EQ(pr.recall[6], 0.8);
  // The same detections in another file order: the ranking is by score.
  const auto shuffled = AveragePrecision({1, 3, 5, 7, 2, 4, 6}, {1, 0, 1, 1, 0, 1, 0}, 5);
  EXPECT_NEAR(shuffled.average_precision, pr.average_precision, 1e-12);
  // One true detection ranked second: recall 1 at precision 1/2.
  EXPECT_DOUBLE_EQ(AveragePrecision({2, 1}, {0, 1}, 1).average_precision, 0.5);
  EXPECT_DOUBLE_EQ(AveragePrecision({}, {}, 0).average_precision, 0.0);
  EXPECT_THROW(AveragePrecision({1}, {1, 0}, 1), Error);
}

TEST(MatchDetections, GreedyByScoreEachTruthOnceAndDuplicatesAreFalse) {
  TruthSet truth{{{"a.jpg", {{0, 0, 10, 20}, {100, 0, 110, 20}}}, {"b.jpg", {{0, 0, 10, 20}}}}};
  DetectionSet dets;
  dets.images = {{"a.jpg",
                  {{{0, 0, 10, 20}, 0.5, 0},  // matches truth 0, but after the 0.9 duplicate below
                   {{1, 0, 11, 20}, 0.9, 0},  // IoU 180 / 220 = 0.82 with truth 0: true
                   {{100, 0, 110, 10}, 0.7, 0},   // IoU 100 / 200 = 0.5 with truth 1: true (>= 0.5)
                   {{50, 50, 60, 70}, 0.8, 0}}},  // nothing there: false
                 {"b.jpg", {{{0, 10, 10, 30}, 0.6, 0}}}};  // IoU 100 / 300: false
  const MatchResult m = MatchDetections(dets, truth);
  EXPECT_EQ(m.is_true, (std::vector<uint8_t>{0, 1, 1, 0, 0}));
  EXPECT_EQ(m.truth_boxes, 3u);
  EXPECT_EQ(m.true_positives, 2u);
  // Ranked 0.9 T, 0.8 F, 0.7 T, 0.6 F, 0.5 F of 3 objects: AP = (1 + 2/3) / 3.
  const auto pr = AveragePrecision(dets.Scores(), m.is_true, m.truth_boxes);
  EXPECT_NEAR(pr.average_precision, (1 + 2.0 / 3) / 3, 1e-12);
  MatchOptions strict;
  strict.min_iou = 0.6;
  EXPECT_EQ(MatchDetections(dets, truth, strict).is_true, (std::vector<uint8_t>{0, 1, 0, 0, 0}));
}

TEST(MatchDetections, AnImageWithoutTruthIsAnError) {
  TruthSet truth{{{"a.jpg", {}}}};
  DetectionSet dets;
  dets.images = {{"c.jpg", {{{0, 0, 1, 1}, 1, 0}}}};
  try {
    MatchDetections(dets, truth);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("image c.jpg has detections but no entry"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace geolift::detect
