// geolift detect (the HOG baseline), geolift detect-context (context features of detection boxes
// from the lifted model) and geolift rescore train|apply (a linear SVM on them): the paper's
// section 4. docs/detection_context.md documents the features field by field.
#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <map>
#include <set>

#include "cli/context.h"
#include "cli/photo_files.h"
#include "core/colmap_text.h"
#include "core/error.h"
#include "core/input_file.h"
#include "core/json_file.h"
#include "core/npy.h"
#include "core/progress.h"
#include "detect/context_report.h"
#include "detect/hog_detector.h"
#include "detect/rescore.h"
#include "query/scene_db.h"
#include "sql/posed_images.h"

namespace geolift::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// ---------------------------------------------------------------------------------------------
// detect-context

fs::path LegendPath(const std::string& npy) { return fs::path(npy).replace_extension(".json"); }

struct DetectContextOptions {
  std::string image;
  bool all_images = false;
  std::string detections;
  std::string out;
  bool json = false;
  double range_m = 0;
  detect::ContextOptions context;

  void Check() const {
    if (image.empty() == !all_images) FailUsage("give --image NAME or --all-images");
    if (out.empty() && !json) FailUsage("give --out FEATURES.npy, --json, or both");
    if (!out.empty() && fs::path(out).extension() != ".npy")
      FailUsage("--out names an .npy file (the legend goes beside it as .json): {}", out);
    if (!out.empty() && fs::weakly_canonical(LegendPath(out)) == fs::weakly_canonical(detections))
      FailUsage("--out {} would put its legend {} over the detections file", out,
                LegendPath(out).string());
    if (range_m < 0) FailUsage("--range must be >= 0");
    try {
      context.Check();
    } catch (const Error& e) {
      FailUsage("{}", e.what());
    }
  }
};

// The posed images of the detection file's entries: the one --image names (which must have an
// entry), or every entry whose image is posed (the others are returned as skipped).
struct ImagesToDo {
  std::vector<std::pair<const detect::ImageDetections*, sql::PosedImageRecord>> images;
  std::vector<std::string> skipped;
};

ImagesToDo SelectImages(sql::Connection& conn, const detect::DetectionSet& set,
                        const DetectContextOptions& o) {
  ImagesToDo todo;
  if (!o.all_images) {
    const sql::PosedImageRecord record = sql::FindPosedImage(conn, o.image);
    for (const auto& entry : set.images) {
      if (entry.image == o.image || entry.image == record.camera.name) {
        todo.images.emplace_back(&entry, record);
        return todo;
      }
    }
    Fail("{}: no entry for image {} (its \"image\" must be the posed image's name)", o.detections,
         o.image);
  }
  std::map<std::string, std::vector<sql::PosedImageRecord>> by_name;
  for (const auto& r : sql::ListPosedImages(conn)) {
    by_name[r.camera.name].push_back(r);
    by_name[r.QualifiedName()].push_back(r);
  }
  for (const auto& entry : set.images) {
    const auto it = by_name.find(entry.image);
    if (it == by_name.end()) {
      todo.skipped.push_back(entry.image);
    } else if (it->second.size() > 1) {
      Fail("{}: image {} names {} posed images; name it SOURCE/NAME ({}, ...)", o.detections,
           entry.image, it->second.size(), it->second[0].QualifiedName());
    } else {
      todo.images.emplace_back(&entry, it->second[0]);
    }
  }
  if (todo.images.empty())
    Fail("{}: none of its {} images is posed (geolift images lists the posed ones)", o.detections,
         set.images.size());
  return todo;
}

int RunDetectContext(const Context& ctx, const DetectContextOptions& o) {
  o.Check();
  const detect::DetectionSet set = detect::ReadDetections(o.detections);
  sql::Connection conn = ctx.Connect();
  const ImagesToDo todo = SelectImages(conn, set, o);
  for (const auto& s : todo.skipped)
    std::cerr << fmt::format(
        "geolift: warning: {}: image {} is not posed; its detections are left "
        "out\n",
        o.detections, s);
  query::SceneLoadOptions load;
  load.range_m = o.range_m;
  for (const auto& [entry, record] : todo.images)
    load.camera_centres_map.push_back(record.camera.cam_from_map.Origin());
  const query::LoadedScene scene = query::LoadScene(conn, load);
  const query::LabelLegend legend = query::LoadLabelLegend(conn);
  const query::RayScene bvh(scene.triangles);

  std::vector<float> features;
  std::vector<detect::LegendImage> rows;
  json per_image = json::array();
  Progress progress("detect-context", todo.images.size(), "images");
  for (const auto& [entry, record] : todo.images) {
    const std::vector<detect::DetectionContext> contexts = detect::ComputeImageContexts(
        bvh, scene.origin_map, record.camera, *entry, o.context, o.detections);
    rows.push_back({entry->image, features.size() / o.context.Dimensions(), contexts.size()});
    json boxes = json::array();
    for (const auto& c : contexts) {
      const std::vector<float> f = detect::AssembleFeatures(c, o.context);
      features.insert(features.end(), f.begin(), f.end());
      if (o.json)
        boxes.push_back(detect::ContextToJson(c, o.context, scene.origin_map, legend.names));
    }
    if (o.json) per_image.push_back({{"image", entry->image}, {"detections", boxes}});
    progress.Add(1);
  }
  progress.Finish();
  const size_t n = features.size() / o.context.Dimensions();
  const json legend_json = detect::FeatureLegend(o.context, o.detections, rows, todo.skipped);
  if (!o.out.empty()) {
    WriteNpy(o.out, features, {n, static_cast<size_t>(o.context.Dimensions())});
    WriteTextFileAtomically(LegendPath(o.out), legend_json.dump(1) + "\n");
  }
  if (o.json) {
    PrintJson({{"rows", n},
               {"dimensions", o.context.Dimensions()},
               {"names", detect::FeatureNames(o.context)},
               {"options", detect::ContextOptionsToJson(o.context)},
               {"skipped_images", todo.skipped},
               {"images", per_image}});
  } else {
    std::cout << fmt::format("{} detection(s) of {} image(s): {} x {} features in {} (legend {})\n",
                             n, rows.size(), n, o.context.Dimensions(), o.out,
                             LegendPath(o.out).string());
  }
  return 0;
}

// ---------------------------------------------------------------------------------------------
// detect (HOG)

struct DetectOptions {
  std::vector<std::string> images;
  std::string out;
  detect::HogOptions hog;
  bool no_tighten = false;
  bool json = false;
};

int RunDetect(const DetectOptions& o) {
  detect::HogOptions hog = o.hog;
  hog.tighten = !o.no_tighten;
  try {
    hog.Check();
  } catch (const Error& e) {
    FailUsage("{}", e.what());
  }
  const std::vector<fs::path> files = ExpandPhotos(o.images);
  detect::DetectionSet set;
  Progress progress("detect", files.size(), "images");
  for (const fs::path& f : files) {
    set.images.push_back({f.filename().string(), detect::DetectPeopleInFile(f, hog)});
    progress.Add(1);
  }
  progress.Finish();
  detect::WriteDetections(o.out, set);
  if (o.json) {
    PrintJson({{"out", o.out}, {"images", set.images.size()}, {"detections", set.Count()}});
  } else {
    std::cout << fmt::format("{} detection(s) in {} image(s) written to {}\n", set.Count(),
                             set.images.size(), o.out);
  }
  return 0;
}

// ---------------------------------------------------------------------------------------------
// rescore train | apply

struct RescoreTrainOptions {
  std::string features, labels, out;
  std::vector<std::string> without;
  std::string detections, cv_out;
  detect::SvmOptions svm;
  bool json = false;
};

std::vector<std::string> ColumnNames(const std::string& features_path, size_t cols) {
  const fs::path legend = LegendPath(features_path);
  std::error_code ec;
  if (!fs::is_regular_file(legend, ec)) return {};
  std::vector<std::string> names;
  try {
    const json doc = json::parse(ReadTextFile(legend));
    for (const auto& c : doc.at("columns")) names.push_back(c.at("name").get<std::string>());
  } catch (const json::exception& e) {
    Fail("{}: not a features legend: {}", legend.string(), e.what());
  }
  if (names.size() != cols)
    Fail("{} names {} columns but {} has {}", legend.string(), names.size(), features_path, cols);
  return names;
}

// Scores written into a copy of the detection file, in its order; Error unless the counts agree.
void WriteScores(const std::string& detections_path, const std::vector<double>& scores,
                 const std::string& out, const std::string& what) {
  detect::DetectionSet set = detect::ReadDetections(detections_path);
  if (set.Count() != scores.size())
    Fail(
        "{} holds {} detections but {} has {} rows: the features must be those of these "
        "detections, in file order",
        detections_path, set.Count(), what, scores.size());
  size_t i = 0;
  for (auto& img : set.images)
    for (auto& d : img.detections) d.score = scores[i++];
  detect::WriteDetections(out, set);
}

int RunRescoreTrain(const RescoreTrainOptions& o) {
  if (o.cv_out.empty() != o.detections.empty())
    FailUsage(
        "--cv-out and --detections go together (the out-of-fold scores are written into a "
        "copy of the detections)");
  const detect::FeatureMatrix x = detect::ReadFeatures(o.features);
  const std::vector<uint8_t> labels = detect::ReadLabels(o.labels);
  if (labels.size() != x.rows)
    Fail("{} has {} labels but {} has {} rows: one label per detection, in file order", o.labels,
         labels.size(), o.features, x.rows);
  detect::SvmOptions svm = o.svm;
  if (!o.without.empty()) {
    std::set<size_t> dropped;
    for (const auto& g : o.without)
      for (size_t k : detect::GroupColumns(g, x.cols)) dropped.insert(k);
    for (size_t k = 0; k < x.cols; ++k)
      if (!dropped.count(k)) svm.columns.push_back(k);
    if (svm.columns.empty()) FailUsage("--without leaves no feature column");
  }
  const detect::CrossValidation cv = detect::CrossValidate(x, labels, svm);
  detect::LinearModel model = detect::TrainLinearSvm(x, labels, svm);
  model.column_names = ColumnNames(o.features, x.cols);
  size_t positives = 0;
  for (uint8_t y : labels) positives += y;
  json report = {{"rows", x.rows},
                 {"true", positives},
                 {"columns_used", model.columns.size()},
                 {"without", o.without},
                 {"folds", svm.folds},
                 {"c", svm.c},
                 {"positive_weight", svm.positive_weight},
                 {"cv_average_precision", cv.average_precision},
                 {"score_average_precision", cv.baseline_average_precision}};
  json doc = model.ToJson();
  doc["training"] = report;
  WriteTextFileAtomically(o.out, doc.dump(1) + "\n");
  if (!o.cv_out.empty()) WriteScores(o.detections, cv.scores, o.cv_out, o.features);
  if (o.json) {
    report["out"] = o.out;
    PrintJson(report);
  } else {
    std::cout << fmt::format(
        "{} rows ({} true), {} of {} columns: {}-fold cross-validated AP {:.4f} (the detector's "
        "score alone {:.4f}; AP over the labelled detections)\nmodel written to {}\n",
        x.rows, positives, model.columns.size(), x.cols, svm.folds, cv.average_precision,
        cv.baseline_average_precision, o.out);
  }
  return 0;
}

struct RescoreApplyOptions {
  std::string model, features, detections, out;
};

int RunRescoreApply(const RescoreApplyOptions& o) {
  const detect::LinearModel model = detect::LinearModel::FromJson(ReadJsonFile(o.model), o.model);
  const detect::FeatureMatrix x = detect::ReadFeatures(o.features);
  if (x.cols != model.input_dimensions)
    Fail("{} has {} columns but the model {} was trained on {}", o.features, x.cols, o.model,
         model.input_dimensions);
  const std::vector<double> scores = model.ScoreAll(x);
  WriteScores(o.detections, scores, o.out, o.features);
  std::cout << fmt::format("{} detection(s) rescored into {}\n", scores.size(), o.out);
  return 0;
}

// ---------------------------------------------------------------------------------------------

const char* kFeatureHelp =
    "\nF = [s, F_i, F_o, F_b], float32, one row per detection in file order (90 values with the "
    "three\n"
    "components; docs/detection_context.md says everything):\n"
    "  0      score                      s, the detector's score\n"
    "  1-4    foot.*                     F_i = [v_i (h_i - h_mu)^2, w_i, n_i, 1 - v_i]: the ray "
    "through the\n"
    "                                    bottom centre of the full-body box against the model; of "
    "its\n"
    "                                    intersections the one whose h = z * h_im / f_y is nearest "
    "h_mu;\n"
    "                                    w: pavement or plants there, n: a horizontal surface, v: "
    "a hit\n"
    "  5-8    prior.*                    F_o, the same for z_o = h_mu * f_y / h_im: the head on "
    "the ray\n"
    "                                    through the top centre at depth z_o, h_o its height over "
    "the\n"
    "                                    surface below; invalid when the model is nearer on that "
    "ray\n"
    "                                    than an object h_mu - 2 sd tall would stand\n"
    "  9-89   cM.REGION.label|normal.*   F_b: in component M's block of 27 (others 0): for the "
    "top,\n"
    "                                    centre and bottom thirds of the full-body box, the shares "
    "of its\n"
    "                                    pixels labelled building, plants, pavement, water, sky, "
    "then of\n"
    "                                    normals up, wall facing left, facing the camera, facing "
    "right\n"
    "h_im = the box height times the component's factor (1, 2, 3: full body, upper half, head).\n"
    "(h - h_mu)^2 is capped at --max-height-error-m squared. The legend FEATURES.json names the\n"
    "columns and maps rows to images.\n";

void RegisterDetectContext(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<DetectContextOptions>();
  CLI::App* c = app.add_subcommand(
      "detect-context",
      "Context features of detection boxes from the lifted model (foot ray, height, labels)");
  c->add_option("--image", o->image, "The posed image (NAME or SOURCE/NAME) whose boxes to use");
  c->add_flag("--all-images", o->all_images,
              "Every image of the detection file that is posed (the others are skipped with a "
              "warning), rows in file order");
  c->add_option("--detections", o->detections,
                "DETS.json ({\"images\": [{\"image\", \"detections\": [{\"box\": [x0, y0, x1, y1], "
                "\"score\", \"component\"}]}]}) or a CSV (image,x0,y0,x1,y1,score[,component])")
      ->required()
      ->check(CLI::ExistingFile);
  c->add_option("--out", o->out, "FEATURES.npy (float32 N x D); FEATURES.json beside it: legend");
  c->add_flag("--json", o->json, "Print every box's context with named fields");
  c->add_option("--prior-height-m", o->context.prior_height_m, "h_mu, the prior object height")
      ->capture_default_str();
  c->add_option("--prior-height-sd-m", o->context.prior_height_sd_m, "Its spread (1 sd)")
      ->capture_default_str();
  c->add_option("--component-height-factors", o->context.component_height_factors,
                "Full-body height over box height per component; their number sets D = 9 + 27 K")
      ->delimiter(',')
      ->capture_default_str();
  c->add_option("--max-height-error-m", o->context.max_height_error_m,
                "Cap of |h - h_mu| in the squared errors (0: none)")
      ->capture_default_str();
  c->add_option("--range", o->range_m,
                "Load only the meshes within this many metres of the cameras (0: all)")
      ->capture_default_str();
  c->footer(std::string(kFeatureHelp) +
            "\nBoxes are in pixels (x right, y down; the top-left pixel's centre is (0.5, 0.5)) "
            "and must lie\ninside the image. Examples:\n"
            "  geolift detect-context --image test_0001.jpg --detections dets.json --json\n"
            "  geolift detect-context --all-images --detections dets.json --out features.npy\n");
  c->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunDetectContext(ctx, *o); }; });
}

void RegisterDetect(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<DetectOptions>();
  CLI::App* c = app.add_subcommand(
      "detect", "Baseline pedestrian detector (OpenCV's HOG people detector) writing DETS.json");
  c->add_option("--images", o->images, "Photos, or folders of them (.jpg, .png, .tif)")->required();
  c->add_option("--out", o->out, "DETS.json to write")->required();
  c->add_option("--hit-threshold", o->hog.hit_threshold,
                "SVM margin a window needs (lower: more boxes)")
      ->capture_default_str();
  c->add_option("--scale", o->hog.scale, "Pyramid step")->capture_default_str();
  c->add_option("--win-stride", o->hog.win_stride_px, "Window stride (pixels)")
      ->capture_default_str();
  c->add_option("--group-threshold", o->hog.group_threshold,
                "Overlapping windows merged into one box (0: keep every window)")
      ->capture_default_str();
  c->add_flag("--no-tighten", o->no_tighten,
              "Keep the detector's 64 x 128 windows (default: shrunk by an eighth a side to frame "
              "the person)");
  c->add_flag("--json", o->json, "Print a JSON summary");
  c->footer(
      "\nDalal and Triggs' HOG with OpenCV's default people SVM (64 x 128 windows, people about "
      "96 px\n"
      "tall and more, upright, whole). Every box is component 0 (full body) and its score is the "
      "SVM's\n"
      "margin. The image entries are named by file name, as posed images are.\n"
      "  geolift detect --images photos/ --out dets.json\n");
  c->callback([&ctx, o] { ctx.action = [o] { return RunDetect(*o); }; });
}

void RegisterRescore(CLI::App& app, Context& ctx) {
  CLI::App* r = app.add_subcommand(
      "rescore", "Rescore detections with their context: a linear SVM (train, apply)");
  r->require_subcommand(1);
  auto t = std::make_shared<RescoreTrainOptions>();
  CLI::App* train = r->add_subcommand(
      "train", "Fit the SVM to features and true/false labels, with k-fold cross-validation");
  train->add_option("--features", t->features, "FEATURES.npy (geolift detect-context --out)")
      ->required()
      ->check(CLI::ExistingFile);
  train
      ->add_option("--labels", t->labels,
                   "L.npy or L.csv: 1 (true) or 0 per detection, in file order (geolift eval "
                   "detections --labels-out)")
      ->required()
      ->check(CLI::ExistingFile);
  train->add_option("--out", t->out, "MODEL.json to write")->required();
  train->add_option("--folds", t->svm.folds, "Cross-validation folds")->capture_default_str();
  train->add_option("--c", t->svm.c, "The SVM's C")->capture_default_str();
  train
      ->add_option("--positive-weight", t->svm.positive_weight,
                   "How much more a misclassified true detection costs")
      ->capture_default_str();
  train
      ->add_option("--without", t->without,
                   "Leave out feature groups (ablation): score, foot, prior, boxes, labels, "
                   "normals")
      ->delimiter(',');
  train
      ->add_option("--detections", t->detections,
                   "With --cv-out: the detections the features are of")
      ->check(CLI::ExistingFile);
  train->add_option("--cv-out", t->cv_out,
                    "Write the detections with their out-of-fold scores (for geolift eval "
                    "detections)");
  train->add_flag("--json", t->json, "Print the report as JSON");
  train->footer(
      "\nThe paper's GC-SVM: C-SVC with a linear kernel (OpenCV ml), C = 4 and positives weighted "
      "4 x.\n"
      "Features are standardised (the model stores each column's mean and sd). Folds are "
      "stratified\n"
      "in file order (the i-th true detection in fold i mod k, likewise the false ones); the "
      "reported\n"
      "AP ranks the out-of-fold scores over the labelled detections. For PASCAL's AP (which also "
      "counts\n"
      "the objects no box found) write --cv-out and run geolift eval detections on it.\n"
      "  geolift rescore train --features f.npy --labels l.npy --out model.json \\\n"
      "      --detections dets.json --cv-out dets_cv.json\n");
  train->callback([&ctx, t] { ctx.action = [t] { return RunRescoreTrain(*t); }; });

  auto a = std::make_shared<RescoreApplyOptions>();
  CLI::App* apply = r->add_subcommand("apply", "Write the detections with the model's scores");
  apply->add_option("--model", a->model, "MODEL.json (geolift rescore train)")
      ->required()
      ->check(CLI::ExistingFile);
  apply->add_option("--features", a->features, "FEATURES.npy of these detections")
      ->required()
      ->check(CLI::ExistingFile);
  apply->add_option("--detections", a->detections, "DETS.json (or CSV) the features are of")
      ->required()
      ->check(CLI::ExistingFile);
  apply->add_option("--out", a->out, "NEW.json: the detections with the new scores")->required();
  apply->callback([&ctx, a] { ctx.action = [a] { return RunRescoreApply(*a); }; });
}

}  // namespace

void RegisterDetectCommands(CLI::App& app, Context& ctx) {
  RegisterDetect(app, ctx);
  RegisterDetectContext(app, ctx);
  RegisterRescore(app, ctx);
}

}  // namespace geolift::cli
