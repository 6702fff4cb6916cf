// geolift classify NAME [--reclassify] [--json]: a reconstruction's points classified against the
// map (ground, building, water, vegetation, unclassified), stored in the database.
#include <fmt/format.h>

#include <iostream>

#include "cli/context.h"
#include "ingest/classify_db.h"

namespace geolift::cli {
namespace {

struct ClassifyCommandOptions {
  std::string name;
  bool json = false;
  ingest::ClassifyOptions classify;
};

void PrintReport(const ingest::ClassifyReport& r) {
  if (!r.classified) {
    std::cout << fmt::format(
        "{}: kept the {} classes of its {} points ({}); use --reclassify to classify it again{}\n",
        r.name, *r.kept == "source" ? "source's own" : "earlier geolift", r.points,
        *r.kept == "source" ? "as ingested" : "geolift classify ran before",
        *r.kept == "source" ? " (the source's classes are then kept in source_classification)"
                            : "");
  } else {
    std::cout << fmt::format("classified {} points of {} against {} building footprints", r.points,
                             r.name, r.buildings);
    if (r.water) std::cout << fmt::format(", {} water polygons", r.water);
    if (r.vegetation) std::cout << fmt::format(", {} vegetation polygons", r.vegetation);
    std::cout << "\n";
  }
  for (const auto& [code, n] : r.classes) {
    std::cout << fmt::format("  {:>3} {:<18} {:>10}  {:5.1f}%\n", code,
                             ingest::AsprsClassName(code), n,
                             r.points ? 100.0 * n / r.points : 0.0);
  }
  if (r.agreement_with_source) {
    std::cout << fmt::format(
        "  ground / non-ground agrees with the source's classes on {:.2f}% of {} points\n",
        100 * r.agreement_with_source->share(), r.agreement_with_source->compared);
  }
  if (r.classified) {
    std::cout << fmt::format(
        "  load {:.3f} s, filter {:.3f} s ({:.2f} M points/s), store {:.3f} s\n", r.load_s,
        r.filter_s, r.filter_s > 0 ? r.points / r.filter_s / 1e6 : 0.0, r.store_s);
  }
  for (const auto& w : r.warnings) std::cout << "  warning: " << w << "\n";
}

int RunClassify(const Context& ctx, const ClassifyCommandOptions& o) {
  o.classify.Check();
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const ingest::ClassifyReport report = ingest::ClassifyReconstruction(conn, o.name, o.classify);
  tx.Commit();
  if (o.json)
    PrintJson(ingest::ClassifyReportJson(report));
  else
    PrintReport(report);
  return 0;
}

}  // namespace

void RegisterClassifyCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<ClassifyCommandOptions>();
  ingest::GroundFilterOptions& f = o->classify.filter;
  CLI::App* c = app.add_subcommand(
      "classify", "Classify a reconstruction's points against the map: ground, building, water");
  c->add_option("NAME", o->name, "The reconstruction (as named at ingest)")->required();
  c->add_flag("--reclassify", o->classify.reclassify,
              "Classify a cloud that has classes already (lidar's own, or an earlier run's); the "
              "source's own classes are kept in source_classification and compared");
  c->add_flag("--json", o->json,
              "Print {points, classes: {ground, building, unclassified, ...}, "
              "agreement_with_source, ...} as JSON");
  c->add_option("--cell", f.cell_m, "Ground filter: grid cell (m)")->capture_default_str();
  c->add_option("--slope", f.slope, "Ground filter: steepest terrain (rise over run)")
      ->capture_default_str();
  c->add_option("--max-window", f.max_window_m,
                "Ground filter: largest opening radius (m); objects up to about twice as wide are "
                "removed without the map")
      ->capture_default_str();
  c->add_option("--threshold", f.elevation_threshold_m,
                "A point this close to the ground surface is ground (m)")
      ->capture_default_str();
  c->add_option("--scaling", f.elevation_scaling,
                "... plus this times the ground surface's local slope")
      ->capture_default_str();
  c->add_option("--building-buffer", f.building_buffer_m,
                "Points within this distance of a footprint's edge (or inside) and above the "
                "ground are building (m)")
      ->capture_default_str();
  c->add_option("--building-height", f.building_min_height_m,
                "... when more than this above the ground (m)")
      ->capture_default_str();
  c->add_option("--facade-band", f.facade_band_m,
                "Points outside a footprint this close to its edge seed the ground only where "
                "they stand near the ground found without them (m; 0: off)")
      ->capture_default_str();
  c->add_option("--camera-eye-height", f.camera_eye_height_m,
                "Ground-level cameras stand this high above the ground, a ground sample each (m; "
                "0: off)")
      ->capture_default_str();
  c->add_option("--camera-slope", f.camera_slope,
                "... and no point seeds the ground farther above or below theirs than "
                "camera_rise_m (0.5 m) plus this times its distance from them")
      ->capture_default_str();
  c->footer(
      "\nClasses are ASPRS codes, stored beside the points (sfm_point_rows.classification,\n"
      "point_patch_classes) and seen through the view sfm_points:\n"
      "  2 ground, 6 building, 9 water (ground inside a water polygon), 5 high vegetation (above\n"
      "  the ground inside a plants polygon), 1 unclassified (anything else: cars, trees, "
      "poles).\n\n"
      "The ground filter is a simple morphological filter (after SMRF, Pingel et al. 2013): the\n"
      "lowest point per cell, opened by growing windows; cells that drop more than --slope per\n"
      "metre of window hold objects; the remaining cells, interpolated, are the ground surface,\n"
      "and a point within --threshold of it is ground. Points inside a building footprint or\n"
      "within a metre of its edges never seed the ground (facades and roofs are not terrain), but\n"
      "are ground where they lie at the ground around the footprint. Points within --facade-band\n"
      "of the edges (outside) seed it only where they stand within half a metre of the ground\n"
      "found without them: street-level SfM puts lower-facade points metres out of their\n"
      "footprints. The reconstruction's ground-level cameras are ground samples\n"
      "(--camera-eye-height below each), and bound the points that seed (within 0.5 m plus\n"
      "--camera-slope per metre from them). SfM points are classified in\n"
      "the map frame: `geolift align` classifies them; after editing the map, --reclassify.\n\n"
      "A cloud with classes of its own (AHN lidar) keeps them unless --reclassify; then they are\n"
      "kept as source_classification and agreement_with_source is the share of points whose ground "
      "/\n"
      "non-ground decision (class 2 or not) matches theirs. Each run is recorded in\n"
      "point_classifications. Example:\n"
      "  geolift ingest sfm ahn3.las --name ahn3 --crs EPSG:7415\n"
      "  geolift classify ahn3 --reclassify --json\n"
      "  psql \"$(geolift db url)\" -c \"SELECT classification, count(*) FROM sfm_points p JOIN\n"
      "    reconstructions r ON r.id = p.recon_id WHERE r.name = 'ahn3' GROUP BY 1\"");
  c->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunClassify(ctx, *o); }; });
}

}  // namespace geolift::cli
