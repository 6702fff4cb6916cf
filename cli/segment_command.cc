// geolift seg-context --image NAME --out DIR: the segmentation context of the paper's section 5
// for one posed image; geolift segment train|apply: the baseline segmenter that uses it.
#include <fmt/format.h>
#include <tbb/global_control.h>

#include <chrono>
#include <iostream>
#include <memory>

#include "cli/context.h"
#include "core/error.h"
#include "query/scene_db.h"
#include "segment/segmenter.h"
#include "sql/posed_images.h"
#include "sql/project.h"

namespace geolift::cli {
namespace {

struct SegContextCommandOptions {
  std::string image, out, detections, dtype = "float16";
  double range_m = 0;
  int jobs = 0;
  bool json = false;
};

struct TrainCommandOptions {
  std::vector<std::string> images, truths, contexts;
  bool no_context = false;
  std::string out;
  segment::SegmenterTrainOptions train;
  bool json = false;
};

struct ApplyCommandOptions {
  std::string model, image, context, out, unsmoothed;
  bool no_context = false;
  segment::SegmenterApplyOptions apply;
  bool json = false;
};

const char* kSegContextHelp =
    "\nseg_features.npy: float16 (or --dtype float32) H x W x C; seg_features.json names the C\n"
    "channels in order and gives the radii in pixels:\n"
    "  label_<l>_r<d>       16  share of the pixels within d = 0, 1, 3, 5 degrees whose model "
    "label\n"
    "                           is l = building, plants, pavement, sky (water, unknown: in the "
    "total)\n"
    "  normal_<c>_r<d>      12  the same for the normal's class c = up (ground), down (ceiling),\n"
    "                           vertical (wall), each within 30 degrees; others in the total\n"
    "  hog_depth_b<k>        9  HOG of the depth map, 8 x 8 pixel cells, bin k centred at k * 20\n"
    "                           degrees (unsigned), each cell normalised over its 3 x 3 cells\n"
    "  detection_max_score   1  with --detections: the highest score of the boxes covering the "
    "pixel\n"
    "A disc of d degrees is the pixel disc of radius f * tan(d), f = sqrt(fx * fy): exact at the\n"
    "principal point, a little smaller in angle off the axis (about cos^2 of the angle radially).\n"
    "DETS.json: {\"images\": [{\"image\": NAME, \"detections\": [{\"box\": [x0, y0, x1, y1], "
    "\"score\": S}]}]}\n"
    "\nExample:\n"
    "  geolift seg-context --image img_0001.jpg --out seg/img_0001 --detections dets.json\n"
    "  geolift context --all --out ctx --outputs labels,seg_features   (a batch)\n";

int RunSegContext(const Context& ctx, const SegContextCommandOptions& o) {
  if (o.jobs < 0) FailUsage("--jobs must be positive (0: one per core)");
  std::unique_ptr<tbb::global_control> threads;
  if (o.jobs > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<size_t>(o.jobs));
  std::shared_ptr<const segment::DetectionsByImage> detections;
  if (!o.detections.empty())
    detections = std::make_shared<const segment::DetectionsByImage>(
        segment::ReadDetectionsFile(o.detections));
  segment::SegContextOptions options;
  options.threads = static_cast<unsigned>(o.jobs);
  const NpyDtype dtype = o.dtype == "float32" ? NpyDtype::kFloat32 : NpyDtype::kFloat16;

  sql::Connection conn = ctx.Connect();
  if (!sql::LoadProject(conn))
    Fail("the project has no CRS yet: ingest a map and run geolift lift first");
  const sql::PosedImageRecord record = sql::FindPosedImage(conn, o.image);
  const PosedCamera& camera = record.camera;
  query::SceneLoadOptions load;
  load.range_m = o.range_m;
  load.camera_centres_map = {camera.cam_from_map.Origin()};
  const query::LoadedScene scene = query::LoadScene(conn, load);
  const query::LabelLegend legend = query::LoadLabelLegend(conn);
  const query::RayScene bvh(scene.triangles);
  const query::PixelRays rays(camera.camera);
  query::ContextMaps maps;
  query::RenderOptions render;
  render.range = render.feature_ids = false;
  render.sky_label = static_cast<uint8_t>(legend.sky_id);
  render.unknown_label = static_cast<uint8_t>(legend.unknown_id);
  const query::RenderStats stats =
      bvh.Render(rays, query::CamFromLocal(camera.cam_from_map, scene.origin_map), maps, render);

  const std::vector<segment::Detection>* dets = nullptr;
  bool listed = false;
  static const std::vector<segment::Detection> kNone;
  if (detections) {
    const auto it = detections->find(camera.name);
    listed = it != detections->end();
    dets = listed ? &it->second : &kNone;
    if (!listed && !ctx.global.quiet)
      std::cerr << fmt::format(
          "geolift: warning: {} lists no detections for {}: its detection channel is 0\n",
          o.detections, camera.name);
  }
  const segment::SegStack stack = segment::ComputeSegContext(maps, camera.camera, dets, options);
  nlohmann::json info = segment::SegStackInfo(camera.name, camera.camera, options, dets, listed);
  info["source"] = record.source;
  info["render_seconds"] = stats.seconds;
  const auto write_start = std::chrono::steady_clock::now();
  const auto files = segment::WriteSegStack(o.out, stack, dtype, info);
  const double write_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - write_start).count();
  if (o.json) {
    PrintJson({{"out", o.out},
               {"image", camera.name},
               {"width", stack.width},
               {"height", stack.height},
               {"channels", stack.channels},
               {"names", stack.names},
               {"dtype", o.dtype},
               {"files", files},
               {"render_ms", 1e3 * stats.seconds},
               {"compute_ms", 1e3 * stack.seconds},
               {"write_ms", 1e3 * write_s}});
    return 0;
  }
  std::cout << fmt::format(
      "seg-context for {} ({} x {}, {} channels) in {}: rays {:.0f} ms, "
      "features {:.0f} ms\n",
      camera.name, stack.width, stack.height, stack.channels, o.out, 1e3 * stats.seconds,
      1e3 * stack.seconds);
  return 0;
}

std::vector<segment::SegmenterInput> Inputs(const std::vector<std::string>& images,
                                            const std::vector<std::string>& contexts,
                                            bool no_context) {
  if (!no_context && !contexts.empty() && contexts.size() != images.size())
    FailUsage("give one --context folder per image ({} images, {} folders), or --no-context",
              images.size(), contexts.size());
  std::vector<segment::SegmenterInput> out;
  for (size_t i = 0; i < images.size(); ++i) {
    segment::SegmenterInput in{images[i], std::nullopt};
    if (!no_context && !contexts.empty()) in.context_dir = contexts[i];
    out.push_back(std::move(in));
  }
  return out;
}

int RunTrain(const TrainCommandOptions& o) {
  const auto inputs = Inputs(o.images, o.contexts, o.no_context);
  const std::vector<std::filesystem::path> truths(o.truths.begin(), o.truths.end());
  const segment::TrainReport r = segment::TrainSegmenter(inputs, truths, o.out, o.train);
  if (o.json) {
    PrintJson({{"model", o.out},
               {"samples", r.samples},
               {"classes", r.class_ids},
               {"features", r.features},
               {"context", inputs[0].context_dir.has_value()},
               {"seconds", r.seconds}});
    return 0;
  }
  std::cout << fmt::format(
      "trained {} on {} pixels of {} image(s): {} classes, {} features ({}), "
      "{:.1f} s\n",
      o.out, r.samples, inputs.size(), r.class_ids.size(), r.features,
      inputs[0].context_dir ? "colour + context" : "colour alone", r.seconds);
  return 0;
}

int RunApply(const ApplyCommandOptions& o) {
  segment::SegmenterInput in{o.image, std::nullopt};
  if (!o.context.empty() && !o.no_context) in.context_dir = o.context;
  const segment::ApplyReport r = segment::ApplySegmenter(o.model, in, o.apply);
  segment::WriteLabelImage(o.out, r.labels);
  if (!o.unsmoothed.empty()) segment::WriteLabelImage(o.unsmoothed, r.unsmoothed);
  if (o.json) {
    PrintJson({{"out", o.out},
               {"width", r.labels.width},
               {"height", r.labels.height},
               {"icm_passes", r.icm_passes},
               {"seconds", r.seconds}});
    return 0;
  }
  std::cout << fmt::format("segmented {} ({} x {}) into {}: {} ICM pass(es), {:.1f} s\n", o.image,
                           r.labels.width, r.labels.height, o.out, r.icm_passes, r.seconds);
  return 0;
}

void RegisterSegContext(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<SegContextCommandOptions>();
  CLI::App* c = app.add_subcommand(
      "seg-context",
      "Segmentation context of a posed image: label and normal discs, depth HOG, detections");
  c->add_option("--image", o->image, "The posed image (NAME or SOURCE/NAME)")->required();
  c->add_option("--out", o->out, "Output folder (seg_features.npy, seg_features.json)")->required();
  c->add_option("--detections", o->detections, "DETS.json: a detector's boxes per image")
      ->check(CLI::ExistingFile);
  c->add_option("--dtype", o->dtype, "Element type of the stack")
      ->check(CLI::IsMember({"float16", "float32"}))
      ->capture_default_str();
  c->add_option("--range", o->range_m,
                "Load only the meshes within this many metres of the camera; 0 loads all")
      ->capture_default_str();
  c->add_option("--jobs", o->jobs, "Threads (0: one per core)")->capture_default_str();
  c->add_flag("--json", o->json, "Print a JSON summary (with compute_ms)");
  c->footer(kSegContextHelp);
  c->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunSegContext(ctx, *o); }; });
}

void RegisterSegment(CLI::App& app, Context& ctx) {
  CLI::App* seg = app.add_subcommand(
      "segment",
      "Baseline segmenter: random forest on colour (+ seg-context) with Potts smoothing");
  seg->require_subcommand(1);
  seg->footer(
      "\nNo database needed. Colour features: Lab, its 5 x 5 mean, the 5 x 5 standard deviation "
      "of L;\n"
      "context: every channel of seg_features.npy (geolift seg-context). Labels are uint8 ids of\n"
      "geolift's labels (0 unknown: left out of training); geolift eval labels scores the .npy.\n\n"
      "  geolift segment train --images a.jpg b.jpg --truth a.npy b.npy --context seg/a seg/b "
      "--out m.yml\n"
      "  geolift segment apply --model m.yml --image c.jpg --context seg/c --out c_labels.npy\n"
      "  geolift eval labels c_labels.npy c_truth.npy\n");

  auto t = std::make_shared<TrainCommandOptions>();
  CLI::App* train = seg->add_subcommand("train", "Train the per-pixel random forest");
  train->add_option("--images", t->images, "Training photos")->required();
  train->add_option("--truth", t->truths, "Ground-truth label maps, one per photo (.npy or .png)")
      ->required();
  train->add_option("--context", t->contexts, "seg-context folders, one per photo");
  train->add_flag("--no-context", t->no_context, "Colour alone (ignores --context)");
  train->add_option("--out", t->out, "The model file to write (OpenCV YAML)")->required();
  train->add_option("--max-samples", t->train.max_samples, "Pixels drawn over all photos")
      ->capture_default_str();
  train->add_option("--trees", t->train.trees, "Trees in the forest")->capture_default_str();
  train->add_option("--max-depth", t->train.max_depth, "Depth of each tree")->capture_default_str();
  train->add_option("--seed", t->train.seed, "Random seed (sampling and forest)")
      ->capture_default_str();
  train->add_flag("--json", t->json, "Print a JSON summary");
  train->callback([&ctx, t] { ctx.action = [t] { return RunTrain(*t); }; });

  auto a = std::make_shared<ApplyCommandOptions>();
  CLI::App* apply = seg->add_subcommand("apply", "Label a photo with a trained model");
  apply->add_option("--model", a->model, "A model of geolift segment train")->required();
  apply->add_option("--image", a->image, "The photo")->required();
  apply->add_option("--context", a->context, "Its seg-context folder (when the model uses one)");
  apply->add_flag("--no-context", a->no_context, "Ignore --context");
  apply->add_option("--out", a->out, "Labels to write: .npy (uint8 H x W) or .png (indexed)")
      ->required();
  apply->add_option("--unsmoothed", a->unsmoothed,
                    "Also write the forest's labels before smoothing");
  apply
      ->add_option("--potts", a->apply.potts,
                   "Weight of a label change between 4-neighbours, in units of -log p (0: none)")
      ->capture_default_str();
  apply->add_option("--icm-iterations", a->apply.icm_iterations, "Passes of the smoothing")
      ->capture_default_str();
  apply->add_flag("--json", a->json, "Print a JSON summary");
  apply->callback([&ctx, a] { ctx.action = [a] { return RunApply(*a); }; });
}

}  // namespace

void RegisterSegmentCommands(CLI::App& app, Context& ctx) {
  RegisterSegContext(app, ctx);
  RegisterSegment(app, ctx);
}

}  // namespace geolift::cli
