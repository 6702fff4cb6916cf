// geolift ingest gis|sfm: bring map layers and reconstructions into the project, one transaction
// per command.
#include <fmt/format.h>

#include <chrono>
#include <iostream>

#include "cli/context.h"
#include "core/error.h"
#include "ingest/gis.h"
#include "ingest/sfm_ingest.h"
#include "sql/project.h"

namespace geolift::cli {
namespace {

struct GisCommandOptions {
  std::vector<std::string> files;
  ingest::GisIngestOptions ingest;
  std::vector<std::string> layers;
  std::string label_field, label, label_map, height_field, id_field, crs;
  bool json = false;
};

nlohmann::json ReportJson(const ingest::LayerIngestReport& r) {
  nlohmann::json j = {{"source", r.source},        {"layer", r.layer},
                      {"layer_id", r.layer_id},    {"features", r.features},
                      {"skipped", r.skipped},      {"repaired_ids", r.repaired_ids},
                      {"labels", r.labels},        {"unmapped_values", r.unmapped_values},
                      {"label_rule", r.label_rule}};
  j["reprojected_from"] =
      r.reprojected_from ? nlohmann::json(*r.reprojected_from) : nlohmann::json();
  j["replaced_layer_id"] =
      r.replaced_layer_id ? nlohmann::json(*r.replaced_layer_id) : nlohmann::json();
  return j;
}

void PrintLayerReport(const ingest::LayerIngestReport& r) {
  std::cout << fmt::format("{} [{}]: {} features", r.layer, r.source, r.features);
  if (r.replaced_layer_id) std::cout << fmt::format(" (replaced layer {})", *r.replaced_layer_id);
  if (r.reprojected_from) std::cout << fmt::format(" (reprojected from {})", *r.reprojected_from);
  std::cout << "\n  labels: " << r.label_rule << ":";
  for (const auto& [label, n] : r.labels) std::cout << fmt::format(" {} {}", label, n);
  std::cout << "\n";
  for (const auto& [reason, n] : r.skipped) {
    std::cout << fmt::format("  skipped {} feature(s): {}\n", n, reason);
  }
  if (!r.repaired_ids.empty()) {
    std::cout << fmt::format("  repaired {} invalid polygon(s):", r.repaired_ids.size());
    for (size_t i = 0; i < r.repaired_ids.size() && i < 20; ++i)
      std::cout << " " << r.repaired_ids[i];
    if (r.repaired_ids.size() > 20) std::cout << " ...";
    std::cout << "\n";
  }
  if (!r.unmapped_values.empty()) {
    std::cout << "  unmapped values (labelled unknown):";
    for (const auto& [value, n] : r.unmapped_values)
      std::cout << fmt::format(" '{}' x{}", value, n);
    std::cout << "\n";
  }
}

int RunIngestGis(const Context& ctx, GisCommandOptions& o) {
  ingest::GisIngestOptions base;
  base.layers = o.layers;
  if (!o.label_field.empty()) base.label_field = o.label_field;
  if (!o.label.empty()) base.label = o.label;
  if (!o.label_map.empty()) base.label_map = o.label_map;
  if (!o.height_field.empty()) base.height_field = o.height_field;
  if (!o.id_field.empty()) base.id_field = o.id_field;
  if (!o.crs.empty()) base.crs = o.crs;
  base.replace = o.ingest.replace;
  for (const std::string& file : o.files) {
    base.path = file;
    base.Check();
  }
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const bool had_project = sql::LoadProject(conn).has_value();
  nlohmann::json all = nlohmann::json::array();
  std::vector<ingest::GisIngestReport> reports;
  for (const std::string& file : o.files) {
    ingest::GisIngestOptions options = base;
    options.path = file;
    reports.push_back(ingest::IngestGis(conn, options));
  }
  int64_t total = 0;
  for (const auto& report : reports) {
    for (const auto& layer : report.layers) total += layer.features;
  }
  // The first ingest fixes the project's CRS: not from files that stored nothing (rolled back).
  if (!had_project && total == 0) {
    Fail(
        "{} no polygon, so the project's CRS is not set from it; ingest a source with polygons or "
        "run geolift init --crs EPSG:N first",
        o.files.size() == 1 ? o.files.front() + " holds" : std::string("the files hold"));
  }
  tx.Commit();
  for (const auto& report : reports) {
    for (const auto& layer : report.layers) {
      if (o.json) {
        all.push_back(ReportJson(layer));
      } else {
        PrintLayerReport(layer);
      }
    }
  }
  if (o.json) {
    PrintJson({{"crs", reports.empty() ? "" : reports.back().project_crs},
               {"layers", all},
               {"features", total}});
  } else {
    std::cout << fmt::format("ingested {} features into project {}\n", total,
                             reports.empty() ? "" : reports.back().project_crs);
  }
  return 0;
}

struct SfmCommandOptions {
  std::string path, name, format = "auto", crs, database;
  bool replace = false;
  bool no_descriptors = false;
  bool json = false;
};

int RunIngestSfm(const Context& ctx, const SfmCommandOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  ingest::SfmIngestOptions options;
  options.path = o.path;
  options.name = o.name;
  options.format = ingest::ParseSfmFormat(o.format);
  if (!o.crs.empty()) options.crs = o.crs;
  options.replace = o.replace;
  if (!o.database.empty()) options.database = o.database;
  options.descriptors = !o.no_descriptors;
  options.Check();
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const ingest::SfmIngestReport r = ingest::IngestSfm(conn, options);
  tx.Commit();
  // The whole command, connection and commit (the fsync of the new partition) included.
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (o.json) {
    PrintJson(
        {{"name", r.name},
         {"id", r.recon_id},
         {"format", r.format},
         {"cameras", r.cameras},
         {"images", r.images},
         {"points", r.points},
         {"observations", r.observations},
         {"crs", r.crs ? nlohmann::json(*r.crs) : nlohmann::json()},
         {"replaced_id", r.replaced_id ? nlohmann::json(*r.replaced_id) : nlohmann::json()},
         {"warnings", r.warnings},
         {"descriptors", r.descriptors ? nlohmann::json({{"database", r.descriptors->database},
                                                         {"points", r.descriptors->points},
                                                         {"averaged", r.descriptors->averaged}})
                                       : nlohmann::json()},
         {"seconds", seconds}});
  } else {
    std::cout << fmt::format(
        "{} ({}): {} cameras, {} images, {} points, {} observations{}{}\n", r.name, r.format,
        r.cameras, r.images, r.points, r.observations,
        r.crs ? " in " + *r.crs : std::string(" in its own frame"),
        r.replaced_id ? fmt::format(" (replaced reconstruction {})", *r.replaced_id) : "");
    if (r.descriptors) {
      std::cout << fmt::format(
          "  descriptors of {} points (the mean of {} observations') from {}\n",
          r.descriptors->points, r.descriptors->averaged, r.descriptors->database);
    }
    if (r.points >= 100000 && seconds > 0) {
      std::cout << fmt::format("  {:.2f} s, {:.2f} M points/s\n", seconds,
                               r.points / seconds / 1e6);
    } else {
      std::cout << fmt::format("  {:.2f} s\n", seconds);
    }
  }
  return 0;
}

}  // namespace

void RegisterIngestCommands(CLI::App& app, Context& ctx) {
  CLI::App* ingest = app.add_subcommand(
      "ingest", "Bring GIS layers or SfM reconstructions / point clouds into the project");
  ingest->require_subcommand(1);

  auto gis = std::make_shared<GisCommandOptions>();
  CLI::App* g = ingest->add_subcommand("gis",
                                       "Ingest polygon layers from any OGR source (Shapefile, "
                                       "GeoJSON, GeoPackage, SQLite, FlatGeobuf, ...)");
  g->add_option("FILE", gis->files, "Vector source(s); all in one transaction")
      ->required()
      ->check(CLI::ExistingPath);
  g->add_option("--layer", gis->layers, "Only this layer (repeatable); default all layers");
  g->add_option(
      "--label-field", gis->label_field,
      "Attribute whose values give the label (through --label-map and the default synonyms)");
  g->add_option(
      "--label", gis->label,
      "One label for every feature (unknown, building, plants, pavement, water, sky, ...)");
  g->add_option("--label-map", gis->label_map,
                "YAML mapping field values to labels (new labels must be declared under labels:)")
      ->check(CLI::ExistingFile);
  g->add_option("--height-field", gis->height_field,
                "Numeric attribute with the feature's height in metres");
  g->add_option("--id-field", gis->id_field,
                "Attribute with a unique source id (default: the OGR feature id)");
  g->add_option("--crs", gis->crs,
                "CRS of a source that declares none, as EPSG:N (overrides a declared one)");
  g->add_flag(
      "--replace", gis->ingest.replace,
      "Swap an earlier ingest of the same layer (same content, or same file and layer name)");
  g->add_flag("--json", gis->json, "Print the report as JSON");
  g->footer(
      "\nLabels: without --label-field or --label, the layer name (then the file name) goes "
      "through the\n"
      "synonyms: pand/buildingpart -> building, wegdeel/trafficarea/road/sidewalk -> pavement,\n"
      "begroeidterreindeel/plantcover/lawn/grass -> plants, waterdeel/pond -> water. Values no "
      "rule\n"
      "maps become 'unknown' and are counted in the report.\n"
      "Geometry: polygons and multipolygons are stored in the project CRS (reprojected as "
      "needed);\n"
      "other types are counted and skipped; invalid polygons are repaired and reported.\n\n"
      "  geolift ingest gis campus.gpkg --layer landuse --label-field class --label-map "
      "labels.yaml\n"
      "  geolift ingest gis footprints.geojson --label building --height-field height");
  g->callback([&ctx, gis] { ctx.action = [&ctx, gis] { return RunIngestGis(ctx, *gis); }; });

  auto sfm = std::make_shared<SfmCommandOptions>();
  CLI::App* s = ingest->add_subcommand("sfm",
                                       "Ingest an SfM reconstruction (COLMAP, OpenMVG, OpenSfM, "
                                       "Bundler) or a point cloud (PLY, LAS)");
  s->add_option("PATH", sfm->path, "Model directory or file")->required()->check(CLI::ExistingPath);
  s->add_option("--name", sfm->name, "Name of the reconstruction in the project (unique)")
      ->required();
  s->add_option("--format", sfm->format,
                "colmap|openmvg|opensfm|bundler|ply|las (default: detected)")
      ->check(CLI::IsMember({"auto", "colmap", "openmvg", "opensfm", "bundler", "ply", "las"}));
  s->add_option("--crs", sfm->crs,
                "The cloud is already in map coordinates of this CRS (lidar), e.g. EPSG:7415");
  s->add_flag("--replace", sfm->replace,
              "Swap an earlier reconstruction of the same name or content");
  s->add_option("--database", sfm->database,
                "COLMAP: the database.db with the images' keypoints and SIFT descriptors (default: "
                "database.db beside the model, its parent or grandparent, when there is one)");
  s->add_flag("--no-descriptors", sfm->no_descriptors,
              "COLMAP: store no point descriptors, whatever database.db there is");
  s->add_flag("--json", sfm->json, "Print the report as JSON");
  s->footer(
      "\nCOLMAP: a sparse model directory (cameras/images/points3D, .bin or .txt). OpenMVG: "
      "sfm_data.json.\n"
      "OpenSfM: reconstruction.json (its reference_lla is kept). Bundler: bundle.out with "
      "list.txt.\n"
      "A COLMAP model's points get SIFT descriptors (the mean of their track's) from its "
      "database.db;\n"
      "for the other formats, geolift features NAME --images DIR computes them.\n"
      "PLY (ascii/binary) and LAS 1.2-1.4 (uncompressed) load as point-only reconstructions.\n\n"
      "  geolift ingest sfm sparse/0 --name campus_sfm\n"
      "  geolift ingest sfm tile.las --name ahn3 --crs EPSG:7415");
  s->callback([&ctx, sfm] { ctx.action = [&ctx, sfm] { return RunIngestSfm(ctx, *sfm); }; });
}

}  // namespace geolift::cli
