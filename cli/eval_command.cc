// geolift eval depth|labels PRED.npy GT.npy: score a model's depth or segmentation maps against
// ground truth (Eigen et al.'s depth metrics, PASCAL VOC's IoU); geolift eval detections
// DETS.json --truth TRUTH.json: PASCAL VOC's average precision. No database.
#include <fmt/format.h>

#include <iostream>

#include "cli/context.h"
#include "core/error.h"
#include "core/npy.h"
#include "detect/average_precision.h"
#include "query/eval.h"

namespace geolift::cli {
namespace {

struct EvalDepthOptions {
  std::string pred, gt;
  query::DepthEvalOptions eval;
  bool json = false;
};

struct EvalDetectionsOptions {
  std::string detections, truth, labels_out;
  detect::MatchOptions match;
  bool json = false;
};

struct EvalLabelsOptions {
  std::string pred, gt, legend;
  std::vector<int64_t> ignore;
  bool json = false;
};

std::vector<size_t> WithoutUnitAxes(const std::vector<size_t>& shape) {
  std::vector<size_t> out;
  for (size_t n : shape) {
    if (n != 1) out.push_back(n);
  }
  return out;
}

// Reads both maps; Error naming both files unless their shapes agree (axes of size 1 aside, so
// that a (1, H, W) batch of one compares with an (H, W) map).
std::pair<NpyArray, NpyArray> ReadPair(const std::string& pred_path, const std::string& gt_path) {
  NpyArray pred = ReadNpy(pred_path);
  NpyArray gt = ReadNpy(gt_path);
  if (WithoutUnitAxes(pred.shape) != WithoutUnitAxes(gt.shape)) {
    Fail(
        "{} has shape {} but {} has shape {}: the prediction and the ground truth must have the "
        "same shape",
        pred_path, NpyShapeText(pred.shape), gt_path, NpyShapeText(gt.shape));
  }
  return {std::move(pred), std::move(gt)};
}

int RunEvalDepth(const EvalDepthOptions& o) {
  o.eval.Check();
  const auto [pred, gt] = ReadPair(o.pred, o.gt);
  const query::DepthMetrics m = query::EvaluateDepth(pred.AsFloat(), gt.AsFloat(), o.eval);
  if (m.valid_pixels == 0) {
    Fail(
        "no pixel has a valid depth in both {} and {} ({} pixels: {} without ground truth, {} "
        "outside the depth range, {} without a prediction; valid means finite and > 0)",
        o.pred, o.gt, m.pixels, m.no_gt_pixels, m.out_of_range_pixels, m.no_pred_pixels);
  }
  if (o.json) {
    PrintJson(query::DepthMetricsJson(m));
  } else {
    std::cout << fmt::format("depth: {} against ground truth {}\n", o.pred, o.gt)
              << query::FormatDepthMetrics(m);
  }
  return 0;
}

int RunEvalLabels(const EvalLabelsOptions& o) {
  query::LabelEvalOptions options;
  options.ignore_ids = o.ignore;
  if (!o.legend.empty()) options.names = query::ReadLabelLegend(o.legend);
  const auto [pred, gt] = ReadPair(o.pred, o.gt);
  const query::LabelMetrics m = query::EvaluateLabels(pred.AsInt64(), gt.AsInt64(), options);
  if (m.pixels == 0) {
    Fail("no pixel of {} is left to score: all {} are --ignore'd", o.gt, m.ignored_pixels);
  }
  if (o.json) {
    PrintJson(query::LabelMetricsJson(m));
  } else {
    std::cout << fmt::format("labels: {} against ground truth {}\n", o.pred, o.gt)
              << query::FormatLabelMetrics(m);
  }
  return 0;
}

int RunEvalDetections(const EvalDetectionsOptions& o) {
  o.match.Check();
  const detect::DetectionSet dets = detect::ReadDetections(o.detections);
  const detect::TruthSet truth = detect::ReadTruth(o.truth);
  const detect::MatchResult m = detect::MatchDetections(dets, truth, o.match);
  if (m.truth_boxes == 0) Fail("{} holds no box: the average precision is undefined", o.truth);
  const detect::PrecisionRecall pr =
      detect::AveragePrecision(dets.Scores(), m.is_true, m.truth_boxes);
  if (!o.labels_out.empty()) WriteNpy(o.labels_out, m.is_true, {m.is_true.size()});
  const double recall = pr.recall.empty() ? 0.0 : pr.recall.back();
  if (o.json) {
    PrintJson({{"average_precision", pr.average_precision},
               {"detections", m.is_true.size()},
               {"true_positives", m.true_positives},
               {"false_positives", m.is_true.size() - m.true_positives},
               {"truth_boxes", m.truth_boxes},
               {"recall", recall},
               {"min_iou", o.match.min_iou}});
  } else {
    std::cout << fmt::format(
        "detections: {} against ground truth {}\n  average precision {:.4f} (PASCAL VOC, IoU >= "
        "{})\n  {} detections: {} true, {} false; {} truth boxes, recall {:.4f}\n",
        o.detections, o.truth, pr.average_precision, o.match.min_iou, m.is_true.size(),
        m.true_positives, m.is_true.size() - m.true_positives, m.truth_boxes, recall);
  }
  return 0;
}

}  // namespace

void RegisterEvalCommands(CLI::App& app, Context& ctx) {
  CLI::App* eval = app.add_subcommand(
      "eval",
      "Score depth maps, label maps or detections against ground truth (no database needed)");
  eval->require_subcommand(1);
  eval->footer(
      "\nCompare your own model's output with geolift's context maps, or with any ground truth,\n"
      "using the metrics of the paper: Eigen et al. for depth, PASCAL VOC IoU for labels, PASCAL "
      "VOC\naverage precision for detections.\n\n"
      "  geolift eval depth mine/img_0001.npy context/img_0001_depth.npy\n"
      "  geolift eval labels mine/img_0001_seg.npy context/img_0001_labels.npy "
      "--legend context/labels.json\n"
      "  geolift eval detections dets.json --truth truth.json\n\n"
      "Run 'geolift eval depth|labels|detections --help' for what each metric means.");

  auto d = std::make_shared<EvalDepthOptions>();
  CLI::App* depth = eval->add_subcommand(
      "depth", "Depth metrics of a predicted depth map against a ground-truth one");
  depth->add_option("PRED", d->pred, "Predicted depth map (.npy, any numeric dtype)")->required();
  depth->add_option("GT", d->gt, "Ground-truth depth map (.npy, the same shape)")->required();
  depth
      ->add_option("--min-depth", d->eval.min_depth_m,
                   "Leave out pixels whose ground truth is below M (same unit as the maps)")
      ->type_name("M");
  depth
      ->add_option("--max-depth", d->eval.max_depth_m,
                   "Leave out pixels whose ground truth is beyond M (e.g. 80 for KITTI-like "
                   "capping)")
      ->type_name("M");
  depth->add_flag("--json", d->json,
                  "Print {delta_1_25, delta_1_25_2, delta_1_25_3, abs_rel, rmse_m, log_rmse, "
                  "valid_pixels, valid_share, pixels}");
  depth->footer(
      "\nPixel by pixel, over the pixels valid in both maps: PRED and GT finite and > 0 (NaN, 0 "
      "or\n"
      "negative mark \"no depth\"), and GT within [--min-depth, --max-depth] when given (PRED is\n"
      "neither clipped nor used to drop pixels). With delta = max(pred/gt, gt/pred):\n"
      "  delta < 1.25     share of pixels with delta below 1.25 (within 25% either way); 1 is "
      "perfect\n"
      "  delta < 1.25^2   ... below 1.5625\n"
      "  delta < 1.25^3   ... below 1.953125\n"
      "  abs rel          mean |pred - gt| / gt: the average relative error (0.1 = 10%); 0 is "
      "perfect\n"
      "  rmse             sqrt(mean (pred - gt)^2), in the maps' unit (metres for geolift's "
      "maps)\n"
      "  log rmse         sqrt(mean (ln pred - ln gt)^2): scale-free, weighs near and far alike\n"
      "  valid pixels     how many pixels were compared, of how many, and their share\n"
      "The maps are .npy arrays (numpy.save) of the same shape, H x W, any numeric dtype; axes of "
      "size\n"
      "1 are ignored when comparing shapes. No valid pixel at all is an error (exit code 1).\n\n"
      "Example:\n"
      "  geolift eval depth mymodel/img_0001.npy context/img_0001_depth.npy --max-depth 80 "
      "--json");
  depth->callback([&ctx, d] { ctx.action = [d] { return RunEvalDepth(*d); }; });

  auto l = std::make_shared<EvalLabelsOptions>();
  CLI::App* labels = eval->add_subcommand(
      "labels", "Per-class IoU, mean IoU and pixel accuracy of a label map against ground truth");
  labels->add_option("PRED", l->pred, "Predicted label map (.npy of integer class ids)")
      ->required();
  labels->add_option("GT", l->gt, "Ground-truth label map (.npy, the same shape)")->required();
  labels
      ->add_option("--legend", l->legend,
                   "JSON naming the classes, {\"0\": \"unknown\", \"1\": \"building\", ...} "
                   "(the labels.json of geolift render)")
      ->type_name("FILE");
  labels
      ->add_option("--ignore", l->ignore,
                   "Leave out the pixels whose ground truth is ID (e.g. 255 for PASCAL's void; "
                   "several ids, or repeat the flag)")
      ->type_name("ID");
  labels->add_flag("--json", l->json,
                   "Print {classes: [{id, name, iou, gt_pixels, pred_pixels}...], mean_iou, "
                   "pixel_accuracy, pixels, ignored_pixels}");
  labels->footer(
      "\nPASCAL VOC's metrics over the pixels whose ground truth is not --ignore'd (an ignored GT "
      "pixel\n"
      "is left out entirely, whatever PRED says there). Nothing is ignored by default: `unknown` "
      "(0)\n"
      "is a class like the others unless you say --ignore 0.\n"
      "  IoU              per class c: |pred = c and gt = c| / |pred = c or gt = c|, from 0 to 1\n"
      "                   (intersection over union); a class in neither map is \"absent\" (null "
      "in\n"
      "                   JSON) and left out of the mean\n"
      "  mean IoU         the mean of the present classes' IoU\n"
      "  pixel accuracy   the share of pixels where pred = gt\n"
      "Classes are every id that occurs in either map plus every id the legend names; without a\n"
      "legend they are named by id. The maps are .npy arrays of the same shape holding integer "
      "ids\n"
      "(any integer dtype; float arrays must hold whole numbers).\n\n"
      "Example:\n"
      "  geolift eval labels seg/img_0001.npy context/img_0001_labels.npy --legend "
      "context/labels.json --ignore 0 --json");
  labels->callback([&ctx, l] { ctx.action = [l] { return RunEvalLabels(*l); }; });

  auto t = std::make_shared<EvalDetectionsOptions>();
  CLI::App* detections = eval->add_subcommand(
      "detections", "PASCAL VOC average precision of detection boxes against ground truth");
  detections
      ->add_option("DETS", t->detections,
                   "DETS.json (or the CSV form): {\"images\": [{\"image\", \"detections\": "
                   "[{\"box\": [x0, y0, x1, y1], \"score\"}]}]}")
      ->required()
      ->check(CLI::ExistingFile);
  detections
      ->add_option("--truth", t->truth,
                   "TRUTH.json: {\"images\": [{\"image\", \"boxes\": [[x0, y0, x1, y1], ...]}]}")
      ->required()
      ->check(CLI::ExistingFile);
  detections->add_option("--iou", t->match.min_iou, "Overlap a true detection needs")
      ->capture_default_str();
  detections->add_option("--labels-out", t->labels_out,
                         "Write 1 (true) / 0 (false) per detection, in file order, as uint8 .npy "
                         "(for geolift rescore train --labels)");
  detections->add_flag("--json", t->json,
                       "Print {average_precision, detections, true_positives, false_positives, "
                       "truth_boxes, recall, min_iou}");
  detections->footer(
      "\nPASCAL VOC's protocol: all detections of all images by decreasing score (ties in file "
      "order);\n"
      "each is true when the truth box of its image it overlaps most has IoU >= --iou and no "
      "higher\n"
      "scoring detection took it, else false (duplicates are false). AP is the area under the\n"
      "precision-recall curve with VOC 2010+'s all-point interpolation (precision at recall r = "
      "the\n"
      "best precision at any recall >= r), recall counting every truth box. IoU uses continuous\n"
      "pixel coordinates: area = (x1 - x0) (y1 - y0). Every image with detections needs an "
      "entry in\n"
      "the truth (\"boxes\": [] when nobody is there); truth images without detections count "
      "their\n"
      "boxes as missed.\n\n"
      "  geolift eval detections dets.json --truth truth.json --labels-out labels.npy\n");
  detections->callback([&ctx, t] { ctx.action = [t] { return RunEvalDetections(*t); }; });
}

}  // namespace geolift::cli
