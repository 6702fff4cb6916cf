// PASCAL VOC's detection average precision: detections matched to ground-truth boxes greedily by
// score (IoU >= 0.5 by default, each truth box matched at most once), and the area under the
// precision-recall curve with VOC 2010+'s all-point interpolation.
#pragma once

#include <cstdint>
#include <vector>

#include "detect/detections.h"

namespace geolift::detect {

struct MatchOptions {
  double min_iou = 0.5;

  void Check() const;
};

struct MatchResult {
  std::vector<uint8_t> is_true;  // per detection, in file order: 1 true positive, 0 false
  size_t truth_boxes = 0;        // every box of the truth file, matched or not
  size_t true_positives = 0;
};

// Every detection against the truth of its image, in decreasing score (ties in file order): a
// detection is true when its best-overlapping truth box (largest IoU) reaches min_iou and has not
// been matched by a higher-scoring detection; else (a duplicate, a poor box) false. Fails when a
// detected image has no entry in the truth (give it "boxes": [] when it holds nobody).
MatchResult MatchDetections(const DetectionSet& detections, const TruthSet& truth,
                            const MatchOptions& options = {});

struct PrecisionRecall {
  std::vector<double> precision, recall;  // after each detection, in decreasing score
  double average_precision = 0;
};

// The precision-recall curve of detections ranked by `scores` (ties in the given order) with
// `is_true` flags, out of `positives` ground-truth objects, and its all-point interpolated AP: the
// sum over recall steps of the step times the largest precision at that recall or beyond.
// 0 when positives is 0.
PrecisionRecall AveragePrecision(const std::vector<double>& scores,
                                 const std::vector<uint8_t>& is_true, size_t positives);

// The order that ranks detections by decreasing score, ties in the given order.
std::vector<size_t> RankByScore(const std::vector<double>& scores);

}  // namespace geolift::detect
