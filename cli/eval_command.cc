// geolift eval depth|labels PRED.npy GT.npy: score a model's depth or segmentation maps against
// ground truth (Eigen et al.'s depth metrics, PASCAL VOC's IoU). No database.
#include <fmt/format.h>

#include <iostream>

#include "cli/context.h"
#include "core/error.h"
#include "core/npy.h"
#include "query/eval.h"

namespace geolift::cli {
namespace {

struct EvalDepthOptions {
  std::string pred, gt;
  query::DepthEvalOptions eval;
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

}  // namespace

void RegisterEvalCommands(CLI::App& app, Context& ctx) {
  CLI::App* eval = app.add_subcommand(
      "eval", "Score depth or label maps against ground truth (no database needed)");
  eval->require_subcommand(1);
  eval->footer(
      "\nCompare your own model's output with geolift's context maps, or with any ground truth,\n"
      "using the metrics of the paper: Eigen et al. for depth, PASCAL VOC IoU for labels.\n\n"
      "  geolift eval depth mine/img_0001.npy context/img_0001_depth.npy\n"
      "  geolift eval labels mine/img_0001_seg.npy context/img_0001_labels.npy "
      "--legend context/labels.json\n\n"
      "Run 'geolift eval depth --help' or 'geolift eval labels --help' for what each metric "
      "means.");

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
}

}  // namespace geolift::cli
