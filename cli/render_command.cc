// geolift render CAMERA.json|--image NAME --out DIR, and geolift context --out DIR [--images ... |
// --all]: ray-cast the lifted model into posed images (depth, range, normals, labels, feature ids).
#include <fmt/format.h>
#include <tbb/global_control.h>
#include <tbb/info.h>

#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>

#include "cli/context.h"
#include "cli/render_options.h"
#include "core/camera_file.h"
#include "core/error.h"
#include "core/progress.h"
#include "query/context_batch.h"
#include "query/context_output.h"
#include "query/scene_db.h"
#include "query/visibility.h"
#include "segment/seg_context.h"
#include "sql/posed_images.h"
#include "sql/project.h"

namespace fs = std::filesystem;

namespace geolift::cli {
namespace {

const char* kConventions =
    "\nWhat each file holds (H x W = the camera's height x width):\n"
    "  depth.npy        float32 H x W  z-depth along the optical axis (m), NaN where no hit\n"
    "  range.npy        float32 H x W  distance along the ray (m), NaN where no hit\n"
    "  normals.npy      float32 H x W x 3  unit normals in the map frame (east, north, up),\n"
    "                   facing the camera; 0 where no hit\n"
    "  labels.npy       uint8 H x W  label ids; labels.json maps them to names ({\"0\": "
    "\"unknown\", ...});\n"
    "                   a ray that hits nothing is sky above the horizon and unknown below it\n"
    "  feature_ids.npy  int64 H x W  the geolift.features id hit, -1 where none\n"
    "  labels.png       indexed (palette) PNG: pixel value = label id, palette = label colours\n"
    "  depth_mm.png     uint16 depth in millimetres, 0 = no depth (or beyond 65.535 m)\n"
    "  depth.png, contact_sheet.png  pictures; context.json: camera, scene, timings\n"
    "  seg_features.npy (--outputs seg_features) float16 H x W x C segmentation context, named\n"
    "                   by seg_features.json (geolift seg-context --help)\n"
    "Pixel (u, v) is the ray through the image point (u + 0.5, v + 0.5) (COLMAP's convention); "
    "lens\n"
    "distortion (SIMPLE_RADIAL, RADIAL, OPENCV) is undone exactly. With --format tiff the arrays "
    "are\n"
    ".tif files (DEFLATE, NaN / -1 nodata; feature_ids.tif Int32 where the ids fit); with "
    "--compress one context.npz holds them.\n";

struct RenderCommandOptions {
  CommonRenderOptions common;
  std::string camera_file;
  std::string image;
};

struct ContextCommandOptions {
  CommonRenderOptions common;
  std::vector<std::string> images;
  bool all = false;
  bool force = false;
};

nlohmann::json ReportJson(const query::ContextBatchReport& r, const query::LoadedScene& scene,
                          double build_s) {
  nlohmann::json failed = nlohmann::json::array();
  for (const auto& f : r.failed) failed.push_back({{"name", f.name}, {"reason", f.reason}});
  return {{"images", r.images},
          {"rendered", r.rendered},
          {"skipped", r.skipped},
          {"failed", failed},
          {"seconds", r.seconds},
          {"images_per_second", r.seconds > 0 ? r.rendered / r.seconds : 0.0},
          {"render_seconds", r.render_seconds},
          {"write_seconds", r.write_seconds},
          {"rays", r.rays},
          {"hits", r.hits},
          {"scene",
           {{"meshes", scene.meshes},
            {"meshes_in_model", scene.meshes_in_model},
            {"triangles", scene.triangles.Triangles()}}},
          {"scene_load_seconds", scene.load_seconds},
          {"bvh_build_seconds", build_s}};
}

int RunRender(const Context& ctx, const RenderCommandOptions& o) {
  if (o.camera_file.empty() == o.image.empty())
    FailUsage("give either a camera file or --image NAME");
  if (o.common.out.empty()) FailUsage("give an output folder: --out DIR");
  const auto threads = o.common.Threads();
  const query::ContextWriteOptions write = o.common.WriteOptions();
  sql::Connection conn = ctx.Connect();
  const auto project = sql::LoadProject(conn);
  if (!project) Fail("the project has no CRS yet: ingest a map and run geolift lift first");
  PosedCamera camera;
  std::string source = "file";
  if (!o.camera_file.empty()) {
    camera = ReadCameraFile(o.camera_file);
    if (!camera.crs.empty() && camera.crs != project->crs)
      Fail("{}: the camera is posed in {}, the project is in {}", o.camera_file, camera.crs,
           project->crs);
  } else {
    const sql::PosedImageRecord record = sql::FindPosedImage(conn, o.image);
    camera = record.camera;
    source = record.source;
  }
  query::SceneLoadOptions load;
  load.range_m = o.common.settings.range_m;
  load.camera_centres_map = {camera.cam_from_map.Origin()};
  const query::LoadedScene scene = query::LoadScene(conn, load);
  const query::LabelLegend legend = query::LoadLabelLegend(conn);
  const query::RayScene bvh(scene.triangles);
  const query::PixelRays rays(camera.camera);
  query::ContextMaps maps;
  const query::RenderStats stats =
      bvh.Render(rays, query::CamFromLocal(camera.cam_from_map, scene.origin_map), maps,
                 o.common.settings.RenderOptionsFor(write, legend));
  nlohmann::json context = {
      {"name", camera.name},
      {"source", source},
      {"camera", CameraToJson(camera)},
      {"scene", {{"meshes", scene.meshes}, {"triangles", scene.triangles.Triangles()}}},
      {"rays", stats.rays},
      {"hits", stats.hits},
      {"timings_s",
       {{"scene_load", scene.load_seconds},
        {"bvh_build", bvh.BuildSeconds()},
        {"render", stats.seconds}}}};
  const double write_s = query::WriteContextFiles(o.common.out, maps, legend, context, write,
                                                  camera.name, &camera.camera);
  if (o.common.json) {
    PrintJson({{"out", o.common.out},
               {"name", camera.name},
               {"width", maps.width},
               {"height", maps.height},
               {"hits", stats.hits},
               {"rays", stats.rays},
               {"triangles", scene.triangles.Triangles()},
               {"render_ms", 1e3 * stats.seconds},
               {"write_ms", 1e3 * write_s}});
    return 0;
  }
  std::cout << fmt::format(
      "rendered {} ({} x {}) into {}: {:.1f}% of the pixels hit the model ({} triangles)\n",
      camera.name, maps.width, maps.height, o.common.out,
      stats.rays ? 100.0 * stats.hits / stats.rays : 0.0, scene.triangles.Triangles());
  std::cout << fmt::format("  scene {:.0f} ms, BVH {:.0f} ms, rays {:.1f} ms, files {:.0f} ms\n",
                           1e3 * scene.load_seconds, 1e3 * bvh.BuildSeconds(), 1e3 * stats.seconds,
                           1e3 * write_s);
  return 0;
}

int RunContext(const Context& ctx, const ContextCommandOptions& o) {
  if (o.common.out.empty()) FailUsage("give an output folder: --out DIR");
  if (o.all == !o.images.empty()) FailUsage("give --all or --images NAME...");
  const auto threads = o.common.Threads();
  const query::ContextWriteOptions write = o.common.WriteOptions();
  sql::Connection conn = ctx.Connect();
  const std::vector<sql::PosedImageRecord> records = sql::SelectPosedImages(conn, o.all, o.images);
  const std::vector<query::ContextJob> jobs = query::ContextJobsOf(records);
  query::SceneLoadOptions load;
  load.range_m = o.common.settings.range_m;
  for (const auto& j : jobs) load.camera_centres_map.push_back(j.camera.cam_from_map.Origin());
  const query::LoadedScene scene = query::LoadScene(conn, load);
  const query::LabelLegend legend = query::LoadLabelLegend(conn);
  const query::RayScene bvh(scene.triangles);
  if (!ctx.global.quiet && !o.common.json) {
    std::cerr << fmt::format(
        "scene: {} of {} meshes, {} triangles (loaded in {:.2f} s, BVH built in {:.2f} s)\n",
        scene.meshes, scene.meshes_in_model, scene.triangles.Triangles(), scene.load_seconds,
        bvh.BuildSeconds());
  }
  query::ContextBatchOptions batch;
  batch.out_dir = o.common.out;
  batch.force = o.force;
  batch.write = write;
  batch.render = o.common.settings.RenderOptionsFor(write, legend);
  // What each image sees comes out of the same rays: stored with the run (image_visibility).
  batch.render.depth = batch.render.feature_ids = true;
  std::mutex seen_mutex;
  std::map<int64_t, query::ImageVisibility> seen;
  batch.on_maps = [&](const query::ContextJob& job, const query::ContextMaps& maps) {
    query::ImageVisibility v = query::VisibilityOf(maps);
    std::lock_guard<std::mutex> lock(seen_mutex);
    seen[job.extra.at("posed_image_id").get<int64_t>()] = std::move(v);
  };
  Progress progress("context", jobs.size(), "images");
  const query::ContextBatchReport report =
      query::RenderContextBatch(bvh, scene.origin_map, legend, jobs, batch,
                                [&](const query::ContextJob&, bool) { progress.Add(1); });
  progress.Finish();
  {
    sql::Transaction tx(conn);
    for (const auto& [image_id, v] : seen) query::StoreVisibility(conn, image_id, v);
    tx.Commit();
  }
  for (const auto& f : report.failed)
    std::cerr << fmt::format("geolift: error: image {}: {}\n", f.name, f.reason);
  const int exit_code = report.failed.empty() ? 0 : 1;
  if (o.common.json) {
    PrintJson(ReportJson(report, scene, bvh.BuildSeconds()));
    return exit_code;
  }
  std::cout << fmt::format(
      "context for {} image(s) in {}: {} rendered, {} already done (--force redoes them){}\n",
      report.images, o.common.out, report.rendered, report.skipped,
      report.failed.empty() ? "" : fmt::format(", {} failed", report.failed.size()));
  if (report.rendered > 0) {
    std::cout << fmt::format(
        "  {:.2f} s, {:.1f} images/s; per image {:.1f} ms rays, {:.1f} ms files; {:.1f}% of the "
        "rays hit\n",
        report.seconds, report.rendered / report.seconds,
        1e3 * report.render_seconds / report.rendered, 1e3 * report.write_seconds / report.rendered,
        report.rays ? 100.0 * report.hits / report.rays : 0.0);
  }
  return exit_code;
}

}  // namespace

void RegisterRenderCommands(CLI::App& app, Context& ctx) {
  auto r = std::make_shared<RenderCommandOptions>();
  CLI::App* render = app.add_subcommand(
      "render", "Ray-cast the lifted model into one posed camera: depth, normals, labels");
  render->add_option("CAMERA", r->camera_file, "Camera file (JSON, as geolift image export writes)")
      ->check(CLI::ExistingFile);
  render->add_option("--image", r->image,
                     "A posed image in the database instead (NAME or SOURCE/NAME)");
  render->add_option("--out", r->common.out, "Output folder (created; files in it are replaced)")
      ->required();
  AddCommonOptions(render, r->common);
  render->footer(std::string(kConventions) +
                 "\nExamples:\n"
                 "  geolift image export img_0001.jpg > cam.json && geolift render cam.json --out "
                 "ctx/img_0001\n"
                 "  geolift render --image img_0001.jpg --out ctx/img_0001 --contact-sheet\n");
  render->callback([&ctx, r] { ctx.action = [&ctx, r] { return RunRender(ctx, *r); }; });

  auto c = std::make_shared<ContextCommandOptions>();
  CLI::App* context = app.add_subcommand(
      "context", "Render every (or the named) posed image into DIR/NAME/, in parallel");
  context->add_option("--out", c->common.out, "Output folder; each image gets DIR/NAME/")
      ->required();
  context->add_option("--images", c->images, "Posed images by name (NAME or SOURCE/NAME)");
  context->add_flag("--all", c->all, "Every posed image (geolift images lists them)");
  context->add_flag("--force", c->force, "Re-render images whose folder is already complete");
  AddCommonOptions(context, c->common);
  context->footer(
      std::string(kConventions) +
      "\nThe scene is loaded and its BVH built once for the batch. Each image is written into\n"
      "DIR/NAME.partial/ and renamed to DIR/NAME/ when complete (context.json last): an "
      "interrupted\n"
      "run leaves no half folder, and running it again skips what is done.\n"
      "\nExamples:\n"
      "  geolift context --all --out ctx\n"
      "  geolift context --all --out ctx --outputs depth,normals,labels --compress --jobs 2\n");
  context->callback([&ctx, c] { ctx.action = [&ctx, c] { return RunContext(ctx, *c); }; });
}

}  // namespace geolift::cli
