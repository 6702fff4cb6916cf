// geolift features NAME --images DIR: SIFT descriptors of a stored reconstruction's points,
// computed with OpenCV on its images at the stored observations (ingest/sift_features.h), in one
// transaction.
#include <fmt/format.h>

#include <chrono>
#include <iostream>

#include "cli/context.h"
#include "ingest/sift_features.h"

namespace geolift::cli {
namespace {

struct FeaturesCommandOptions {
  ingest::FeaturesOptions features;
  std::string images_dir;
  bool json = false;
};

int RunFeatures(const Context& ctx, FeaturesCommandOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  o.features.images_dir = o.images_dir;
  o.features.Check();
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const ingest::FeaturesReport r = ingest::ComputePointFeatures(conn, o.features);
  tx.Commit();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (o.json) {
    PrintJson({{"name", r.name},
               {"id", r.recon_id},
               {"images", r.images},
               {"points", r.points},
               {"observations", r.observations},
               {"matched", r.matched},
               {"fallback", r.fallback},
               {"outside", r.outside},
               {"replaced", r.replaced},
               {"seconds", seconds}});
    return 0;
  }
  std::cout << fmt::format(
      "{}: descriptors of {} points from {} observations in {} images{} ({:.2f} s)\n", r.name,
      r.points, r.observations, r.images, r.replaced ? " (replaced the earlier ones)" : "",
      seconds);
  std::cout << fmt::format(
      "  {} observations at a SIFT detection within {} px, {} at the median scale, upright{}\n",
      r.matched, o.features.match_radius_px, r.fallback,
      r.outside ? fmt::format(", {} outside their image (left out)", r.outside) : "");
  return 0;
}

}  // namespace

void RegisterFeaturesCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<FeaturesCommandOptions>();
  CLI::App* c = app.add_subcommand(
      "features", "Compute SIFT descriptors of a reconstruction's points from its images");
  c->add_option("NAME", o->features.name, "The reconstruction (as ingested with --name)")
      ->required();
  c->add_option("--images", o->images_dir, "Folder of its images (by the names it stores)")
      ->required();
  c->add_option("--jobs", o->features.jobs, "Images described at once")->capture_default_str();
  c->add_option("--radius", o->features.match_radius_px,
                "Largest distance (px) of a SIFT detection from an observation to take its scale "
                "and orientation")
      ->capture_default_str();
  c->add_flag("--replace", o->features.replace, "Compute descriptors the reconstruction has again");
  c->add_flag("--json", o->json,
              "Print {name, id, images, points, observations, matched, fallback, outside, "
              "replaced, seconds}");
  c->footer(
      "\nFor models without descriptors (OpenMVG, OpenSfM, Bundler, COLMAP without database.db).\n"
      "Each observation is described at its own position with the scale and orientation of the\n"
      "nearest SIFT detection within --radius px (else the image's median scale, upright), in\n"
      "COLMAP's L1-root bytes; a point's descriptor is the mean of its track's (table\n"
      "point_descriptors, docs/schema.md). Images are read with OpenCV (JPEG, PNG, TIFF, ...).\n\n"
      "  geolift features campus_sfm --images photos/ --jobs 2");
  c->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunFeatures(ctx, *o); }; });
}

}  // namespace geolift::cli
