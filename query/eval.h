// Scoring depth and segmentation maps against ground truth, for `geolift eval`: the depth metrics
// of Eigen et al. (NIPS 2014) and the per-class intersection-over-union of PASCAL VOC, as the paper
// ("Lifting GIS Maps into Strong Geometric Context") reports them.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace geolift::query {

struct DepthEvalOptions {
  // Ground-truth depths outside [min_depth_m, max_depth_m] (bounds included) are left out; the
  // prediction is not clipped. nullopt: no bound.
  std::optional<double> min_depth_m;
  std::optional<double> max_depth_m;

  // UsageError unless the bounds are finite, >= 0 and min < max.
  void Check() const;
};

struct DepthMetrics {
  int64_t pixels = 0;               // all pixels
  int64_t valid_pixels = 0;         // compared: pred and gt finite and > 0, gt within the range
  int64_t no_gt_pixels = 0;         // gt not finite or <= 0
  int64_t out_of_range_pixels = 0;  // gt valid but outside [min_depth_m, max_depth_m]
  int64_t no_pred_pixels = 0;       // gt usable, pred not finite or <= 0
  // Over the valid pixels; nullopt when there are none. delta = max(pred / gt, gt / pred).
  std::optional<double> delta_1_25;    // share of pixels with delta < 1.25
  std::optional<double> delta_1_25_2;  // ... < 1.25^2
  std::optional<double> delta_1_25_3;  // ... < 1.25^3
  std::optional<double> abs_rel;       // mean |pred - gt| / gt
  std::optional<double> rmse_m;        // sqrt(mean (pred - gt)^2), in the maps' unit
  std::optional<double> log_rmse;      // sqrt(mean (ln pred - ln gt)^2)

  double ValidShare() const { return pixels > 0 ? static_cast<double>(valid_pixels) / pixels : 0; }
};

// Pixel i of `pred` is compared with pixel i of `gt`; Error unless they have the same size.
DepthMetrics EvaluateDepth(std::span<const float> pred, std::span<const float> gt,
                           const DepthEvalOptions& options = {});

// {"delta_1_25", "delta_1_25_2", "delta_1_25_3", "abs_rel", "rmse_m", "log_rmse" (null without
//  valid pixels), "valid_pixels", "valid_share", "pixels"}
nlohmann::json DepthMetricsJson(const DepthMetrics& metrics);
// An aligned table for people.
std::string FormatDepthMetrics(const DepthMetrics& metrics);

struct LabelEvalOptions {
  // Pixels whose ground truth is one of these ids are left out entirely (PASCAL's "void"), whatever
  // the prediction says there. Empty: every pixel counts, `unknown` included.
  std::vector<int64_t> ignore_ids;
  // Class names (a legend). Every class it names is reported, present or not; other ids are named
  // by their number.
  std::map<int64_t, std::string> names;
};

struct ClassIou {
  int64_t id = 0;
  std::string name;
  int64_t gt_pixels = 0;      // evaluated pixels with gt == id
  int64_t pred_pixels = 0;    // evaluated pixels with pred == id
  int64_t intersection = 0;   // evaluated pixels with both
  std::optional<double> iou;  // intersection / union; nullopt: in neither map (absent)
};

struct LabelMetrics {
  std::vector<ClassIou> classes;         // by id: the legend's and every id in either map
  std::optional<double> mean_iou;        // over the classes that have an IoU
  std::optional<double> pixel_accuracy;  // share of evaluated pixels with pred == gt
  int64_t pixels = 0;                    // evaluated pixels (gt not ignored)
  int64_t ignored_pixels = 0;
  int64_t PresentClasses() const;
};

// Pixel i of `pred` is compared with pixel i of `gt`; Error unless they have the same size.
LabelMetrics EvaluateLabels(std::span<const int64_t> pred, std::span<const int64_t> gt,
                            const LabelEvalOptions& options = {});

// {"classes": [{"id", "name", "iou" (null: absent), "gt_pixels", "pred_pixels"}...], "mean_iou",
//  "pixel_accuracy", "pixels", "ignored_pixels"}
nlohmann::json LabelMetricsJson(const LabelMetrics& metrics);
std::string FormatLabelMetrics(const LabelMetrics& metrics);

// A legend: {"0": "unknown", "1": "building", ...} (the labels.json `geolift render` writes); a
// value may also be an object with a "name". Errors name `where` and the entry.
std::map<int64_t, std::string> ParseLabelLegend(const nlohmann::json& doc,
                                                const std::string& where);
std::map<int64_t, std::string> ReadLabelLegend(const std::filesystem::path& path);

}  // namespace geolift::query
