// geolift export cityjson|obj|ply|gltf OUT: write the lifted model.
#include <fmt/format.h>

#include <iostream>

#include "cli/context.h"
#include "cli/export_colmap.h"
#include "cli/reports.h"
#include "core/error.h"
#include "lift/lift_db.h"
#include "lift/writers/writers.h"

namespace geolift::cli {

nlohmann::json WriteModel(const lift::LiftedModel& model, const std::string& format,
                          const std::string& out, std::ostream& report) {
  int64_t triangles = 0;
  for (const auto& m : model.meshes) triangles += static_cast<int64_t>(m.triangles.size());
  if (format == "cityjson") {
    const lift::CityJsonReport r = lift::WriteCityJson(model, out);
    report << fmt::format("wrote {}: CityJSON 2.0, {} objects (", out, model.meshes.size());
    bool first = true;
    for (const auto& [type, n] : r.objects_by_type) {
      report << fmt::format("{}{} {}", first ? "" : ", ", type, n);
      first = false;
    }
    report << fmt::format("), {} vertices, {} triangles\n", r.vertices, r.triangles);
    if (r.dropped_degenerate_triangles > 0) {
      report << fmt::format(
          "  dropped {} triangles that the 1 mm grid of the file makes degenerate\n",
          r.dropped_degenerate_triangles);
    }
    if (!r.broken_solids.empty()) {
      report << fmt::format("  warning: {} solid(s) are not closed in the file (first: {})\n",
                            r.broken_solids.size(), r.broken_solids.front());
    }
    return {{"format", format},
            {"out", out},
            {"objects", model.meshes.size()},
            {"vertices", r.vertices},
            {"triangles", r.triangles},
            {"broken_solids", r.broken_solids.size()}};
  }
  if (format == "obj") {
    lift::WriteObj(model, out);
  } else if (format == "ply") {
    lift::WritePly(model, out);
  } else {
    lift::WriteGltf(model, out);
  }
  report << fmt::format(
      "wrote {}: {}, {} features, {} triangles (local frame; origin {} {:.3f} {:.3f} {:.3f})\n",
      out, format, model.meshes.size(), triangles, model.crs, model.origin.x(), model.origin.y(),
      model.origin.z());
  return {
      {"format", format}, {"out", out}, {"objects", model.meshes.size()}, {"triangles", triangles}};
}

namespace {

struct ExportOptions {
  std::string format, out;
  std::vector<std::string> labels;
  ExportColmapOptions colmap;
};

int RunExport(const Context& ctx, const ExportOptions& o) {
  if (o.format == "colmap") {
    ExportColmapOptions colmap = o.colmap;
    colmap.dir = o.out;
    return RunExportColmap(ctx, colmap);
  }
  if (!o.colmap.reconstruction.empty()) FailUsage("--reconstruction is for export colmap only");
  sql::Connection conn = ctx.Connect();
  const lift::LiftedModel model = lift::LoadModel(conn, o.labels);
  if (model.meshes.empty()) Fail("there is nothing to export: run geolift lift first");
  WriteModel(model, o.format, o.out, std::cout);
  return 0;
}

}  // namespace

void RegisterExportCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* e = app.add_subcommand(
      "export",
      "Write the lifted model: CityJSON 2.0, OBJ (+MTL), PLY or glTF 2.0 binary; or an aligned "
      "reconstruction as a COLMAP model");
  e->add_option("FORMAT", o->format, "cityjson | obj | ply | gltf | colmap")
      ->required()
      ->check(CLI::IsMember({"cityjson", "obj", "ply", "gltf", "colmap"}));
  e->add_option("OUT", o->out, "Output file (written whole, then renamed into place)")->required();
  e->add_option("--label", o->labels, "Only meshes with this label (repeatable)");
  e->add_option("--reconstruction", o->colmap.reconstruction,
                "colmap: the aligned reconstruction to write (OUT is a directory)");
  e->add_option("--frame", o->colmap.frame, "colmap: local (project origin subtracted) or crs")
      ->check(CLI::IsMember({"local", "crs"}))
      ->capture_default_str();
  e->footer(
      "\nCityJSON: buildings as LoD1 Solids (RoofSurface, WallSurface, GroundSurface), ground as "
      "LoD1\n"
      "MultiSurfaces (Road, PlantCover, WaterBody, LandUse), in the project CRS with a 1 mm "
      "transform.\n"
      "OBJ: one material per label. PLY: per-face label, feature id and surface kind. glTF: one\n"
      "primitive per label, y up. OBJ, PLY and glTF are in the project's local frame (the origin "
      "is\n"
      "written in the file).\n" +
      std::string(kExportColmapHelp));
  e->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunExport(ctx, *o); }; });
}

}  // namespace geolift::cli
