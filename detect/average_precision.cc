#include "detect/average_precision.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include "core/error.h"

namespace geolift::detect {

void MatchOptions::Check() const {
  if (!(min_iou > 0 && min_iou <= 1)) Fail("the IoU threshold must be in (0, 1], not {}", min_iou);
}

std::vector<size_t> RankByScore(const std::vector<double>& scores) {
  std::vector<size_t> order(scores.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return scores[a] > scores[b]; });
  return order;
}

MatchResult MatchDetections(const DetectionSet& detections, const TruthSet& truth,
                            const MatchOptions& options) {
  options.Check();
  std::map<std::string, const ImageTruth*> truth_of;
  MatchResult result;
  for (const auto& t : truth.images) {
    truth_of[t.image] = &t;
    result.truth_boxes += t.boxes.size();
  }
  // Flatten: the image's truth and the box of every detection, in file order.
  std::vector<const ImageTruth*> image_truth;
  std::vector<const Box*> boxes;
  std::vector<double> scores;
  for (const auto& img : detections.images) {
    const auto it = truth_of.find(img.image);
    if (it == truth_of.end() && !img.detections.empty())
      Fail(
          "image {} has detections but no entry in the truth file (give it \"boxes\": [] if it "
          "holds no object)",
          img.image);
    for (const auto& d : img.detections) {
      image_truth.push_back(it == truth_of.end() ? nullptr : it->second);
      boxes.push_back(&d.box);
      scores.push_back(d.score);
    }
  }
  result.is_true.assign(scores.size(), 0);
  std::map<const ImageTruth*, std::vector<bool>> matched;
  for (const auto& t : truth.images) matched[&t].assign(t.boxes.size(), false);
  for (size_t i : RankByScore(scores)) {
    const ImageTruth* t = image_truth[i];
    double best_iou = 0;
    size_t best = 0;
    for (size_t k = 0; k < t->boxes.size(); ++k) {
      const double iou = IntersectionOverUnion(*boxes[i], t->boxes[k]);
      if (iou > best_iou) best_iou = iou, best = k;
    }
    if (best_iou >= options.min_iou && !matched[t][best]) {
      matched[t][best] = true;
      result.is_true[i] = 1;
      ++result.true_positives;
    }
  }
  return result;
}

PrecisionRecall AveragePrecision(const std::vector<double>& scores,
                                 const std::vector<uint8_t>& is_true, size_t positives) {
  if (scores.size() != is_true.size())
    Fail("{} scores but {} true/false flags", scores.size(), is_true.size());
  PrecisionRecall pr;
  if (positives == 0) return pr;
  size_t tp = 0, seen = 0;
  for (size_t i : RankByScore(scores)) {
    ++seen;
    tp += is_true[i] ? 1 : 0;
    pr.precision.push_back(static_cast<double>(tp) / static_cast<double>(seen));
    pr.recall.push_back(static_cast<double>(tp) / static_cast<double>(positives));
  }
  if (tp > positives) Fail("{} true detections but only {} positives", tp, positives);
  // All-point interpolation: the precision at recall r is the best precision at any recall >= r.
  double best_precision = 0, ap = 0;
  for (size_t i = pr.precision.size(); i-- > 0;) {
    best_precision = std::max(best_precision, pr.precision[i]);
    const double previous_recall = i == 0 ? 0.0 : pr.recall[i - 1];
    ap += (pr.recall[i] - previous_recall) * best_precision;
  }
  pr.average_precision = ap;
  return pr;
}

}  // namespace geolift::detect
