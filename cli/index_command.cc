// geolift index --all | --images NAME...: what each posed image sees (pixels per feature, share of
// the image, nearest and median depth), ray-cast from the lifted model without writing any map,
// stored in image_visibility for images_seeing / features_seen_by (migration 0011).
#include <fmt/format.h>

#include <iostream>
#include <map>

#include "cli/context.h"
#include "core/error.h"
#include "core/progress.h"
#include "query/raycaster.h"
#include "query/scene_db.h"
#include "query/visibility.h"
#include "sql/posed_images.h"

namespace geolift::cli {
namespace {

struct IndexOptions {
  std::vector<std::string> images;
  bool all = false;
  double range_m = 0;
  bool json = false;
};

int RunIndex(const Context& ctx, const IndexOptions& o) {
  if (o.all == !o.images.empty()) throw UsageError("give --all or --images NAME...");
  sql::Connection conn = ctx.Connect();
  const std::vector<sql::PosedImageRecord> records = sql::SelectPosedImages(conn, o.all, o.images);
  query::SceneLoadOptions load;
  load.range_m = o.range_m;
  for (const auto& r : records) load.camera_centres_map.push_back(r.camera.cam_from_map.Origin());
  const query::LoadedScene scene = query::LoadScene(conn, load);
  const query::RayScene bvh(scene.triangles);
  Progress progress("index", records.size(), "images");
  std::map<int64_t, query::ImageVisibility> seen;
  int64_t sightings = 0;
  for (const auto& r : records) {
    seen[r.id] = query::RenderVisibility(bvh, scene.origin_map, r.camera);
    sightings += static_cast<int64_t>(seen[r.id].features.size());
    progress.Add(1);
  }
  progress.Finish();
  sql::Transaction tx(conn);
  for (const auto& [image_id, v] : seen) query::StoreVisibility(conn, image_id, v);
  tx.Commit();
  if (o.json) {
    PrintJson({{"images", seen.size()}, {"sightings", sightings}});
  } else {
    std::cout << fmt::format(
        "indexed {} image(s): {} (image, feature) sightings stored for the current model\n",
        seen.size(), sightings);
  }
  return 0;
}

}  // namespace

void RegisterIndexCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<IndexOptions>();
  CLI::App* c = app.add_subcommand(
      "index", "Record what each posed image sees (ray-cast, no maps written): images_seeing");
  c->add_flag("--all", o->all, "Every posed image");
  c->add_option("--images", o->images, "These posed images (NAME or SOURCE/NAME)");
  c->add_option("--range", o->range_m, "Only meshes within this distance of a camera (m; 0: all)")
      ->capture_default_str();
  c->add_flag("--json", o->json, "Print {images, sightings} as JSON");
  c->footer(
      "\nPer posed image and feature: the pixels that hit its mesh, their share of the image, and\n"
      "their nearest and median depth, tied to the lift run and the pose they came from (tables\n"
      "image_visibility, image_visibility_runs). `geolift context` records the same from its own\n"
      "rays. Queries serve only rows of the current model and pose:\n"
      "  psql \"$(geolift db url)\" -c \"SELECT * FROM geolift.images_seeing(42)\"\n"
      "  psql \"$(geolift db url)\" -c \"SELECT * FROM geolift.features_seen_by('img_0001.jpg')\"");
  c->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunIndex(ctx, *o); }; });
}

}  // namespace geolift::cli
