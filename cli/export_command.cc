// geolift export cityjson|obj|ply|gltf OUT [--label L] [--layer L] [--bbox B] [--json]: write the
// lifted model, or part of it.
#include <fmt/format.h>

#include <charconv>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "cli/context.h"
#include "cli/export_colmap.h"
#include "cli/reports.h"
#include "core/bbox.h"
#include "core/error.h"
#include "lift/lift_db.h"
#include "lift/writers/writers.h"

namespace geolift::cli {
namespace {

namespace fs = std::filesystem;

const char* FormatName(lift::ModelFormat format) {
  switch (format) {
    case lift::ModelFormat::kCityJson:
      return "CityJSON 2.0";
    case lift::ModelFormat::kObj:
      return "OBJ";
    case lift::ModelFormat::kPly:
      return "PLY";
    case lift::ModelFormat::kGltfJson:
      return "glTF 2.0 (JSON)";
    case lift::ModelFormat::kGlb:
      return "glTF 2.0 (binary)";
  }
  return "?";
}

// The files written, each with its final path and size, and their total.
nlohmann::json FilesReport(lift::ModelFormat format, const fs::path& written, const fs::path& shown,
                           int64_t& total_bytes) {
  const std::vector<fs::path> at = lift::FilesWritten(format, written);
  const std::vector<fs::path> names = lift::FilesWritten(format, shown);
  nlohmann::json files = nlohmann::json::array();
  total_bytes = 0;
  for (size_t i = 0; i < at.size(); ++i) {
    std::error_code ec;
    const uintmax_t size = fs::file_size(at[i], ec);
    if (ec) continue;  // an empty glTF has no .bin
    files.push_back({{"path", names[i].string()}, {"bytes", size}});
    total_bytes += static_cast<int64_t>(size);
  }
  return files;
}

}  // namespace

nlohmann::json WriteModel(const lift::LiftedModel& model, const std::string& format,
                          const std::string& out, std::ostream& report,
                          const std::string& shown_as) {
  const lift::ModelFormat kind = lift::ModelFormatFor(format, out);
  const std::string shown = shown_as.empty() ? out : shown_as;
  int64_t triangles = 0;
  for (const auto& m : model.meshes) triangles += static_cast<int64_t>(m.triangles.size());
  nlohmann::json json = {
      {"path", shown},          {"format", format}, {"features", model.meshes.size()},
      {"triangles", triangles}, {"out", shown},     {"objects", model.meshes.size()}};
  if (kind == lift::ModelFormat::kCityJson) {
    const lift::CityJsonReport r = lift::WriteCityJson(model, out);
    report << fmt::format("wrote {}: CityJSON 2.0, {} objects (", shown, model.meshes.size());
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
    json["vertices"] = r.vertices;
    json["triangles"] = r.triangles;
    json["broken_solids"] = r.broken_solids.size();
  } else {
    if (kind == lift::ModelFormat::kObj) {
      lift::WriteObj(model, out);
    } else if (kind == lift::ModelFormat::kPly) {
      lift::WritePly(model, out);
    } else {
      lift::WriteGltf(model, out);
    }
    report << fmt::format(
        "wrote {}: {}, {} features, {} triangles (local frame; origin {} {:.3f} {:.3f} {:.3f})\n",
        shown, FormatName(kind), model.meshes.size(), triangles, model.crs, model.origin.x(),
        model.origin.y(), model.origin.z());
  }
  int64_t bytes = 0;
  json["files"] = FilesReport(kind, out, shown, bytes);
  json["bytes"] = bytes;
  return json;
}

namespace {

struct ExportOptions {
  std::string format, out;
  lift::ModelFilter filter;
  std::string bbox;  // MINX,MINY,MAXX,MAXY as given
  bool json = false;
  ExportColmapOptions colmap;

  // Parses --bbox into filter.bbox_crs and checks what needs no database.
  void Check() {
    lift::ModelFormatFor(format, out);
    for (const auto* names : {&filter.labels, &filter.layers}) {
      for (const std::string& name : *names) {
        if (name.empty()) FailUsage("--label and --layer take a name, not ''");
      }
    }
    if (!bbox.empty()) filter.bbox_crs = ParseBbox(bbox);
    filter.Check();
  }

  static std::array<double, 4> ParseBbox(const std::string& text) {
    const BboxParse parsed = geolift::ParseBbox(text);
    if (!parsed.box) FailUsage("--bbox '{}': {} (in the project CRS)", text, parsed.error);
    return *parsed.box;
  }
};

int RunExport(const Context& ctx, ExportOptions& o) {
  if (o.format == "colmap") {
    ExportColmapOptions colmap = o.colmap;
    colmap.dir = o.out;
    return RunExportColmap(ctx, colmap);
  }
  if (!o.colmap.reconstruction.empty()) FailUsage("--reconstruction is for export colmap only");
  o.Check();
  const lift::ModelFormat kind = lift::ModelFormatFor(o.format, o.out);
  for (const fs::path& f : lift::FilesWritten(kind, o.out)) lift::CheckOutputFile(f);
  sql::Connection conn = ctx.Connect();
  const lift::LiftedModel model = lift::LoadModel(conn, o.filter);
  if (model.meshes.empty()) {
    const bool filtered =
        !o.filter.labels.empty() || !o.filter.layers.empty() || o.filter.bbox_crs.has_value();
    if (filtered) Fail("no lifted feature matches --label, --layer and --bbox: nothing written");
    Fail("there is nothing to export: run geolift lift first");
  }
  std::ostringstream quiet;
  const nlohmann::json report =
      WriteModel(model, o.format, o.out, o.json ? static_cast<std::ostream&>(quiet) : std::cout);
  if (o.json) PrintJson(report);
  return 0;
}

}  // namespace

void RegisterExportCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* e = app.add_subcommand(
      "export",
      "Write the lifted model: CityJSON 2.0, OBJ (+MTL), PLY or glTF 2.0 (.gltf, .glb); or an "
      "aligned reconstruction as a COLMAP model");
  e->add_option("FORMAT", o->format, "cityjson | obj | ply | gltf | colmap")
      ->required()
      ->check(CLI::IsMember({"cityjson", "obj", "ply", "gltf", "colmap"}));
  e->add_option("OUT", o->out,
                "Output file: .json/.cityjson, .obj, .ply, .gltf or .glb as FORMAT says (written "
                "whole, then renamed into place; a new name or a regular file)")
      ->required();
  e->add_option("--label", o->filter.labels, "Only meshes with this label (repeatable)");
  e->add_option("--layer", o->filter.layers, "Only meshes of this layer (repeatable)");
  e->add_option("--bbox", o->bbox,
                "MINX,MINY,MAXX,MAXY in the project CRS: only features whose footprint meets it");
  e->add_flag("--json", o->json,
              "Print the report as JSON: path, format, features, triangles, bytes, files");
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
      "OBJ: one material per label. PLY: per-face label id, feature id and surface kind. glTF: "
      "one\n"
      "indexed primitive per label, y up, feature ids by EXT_mesh_features; OUT.gltf is JSON "
      "with\n"
      "its buffer in OUT.bin beside it, OUT.glb one binary file. Labels are numbered by their "
      "ids\n"
      "in the project (0 unknown, 1 building, ...; the legend is in the file). OBJ, PLY and glTF "
      "are\n"
      "in the project's local frame (the origin is written in the file). OUT (and the .mtl or "
      ".bin)\n"
      "must be a new name or a regular file: a symbolic link, FIFO, device or directory is "
      "refused.\n" +
      std::string(kExportColmapHelp));
  e->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunExport(ctx, *o); }; });
}

}  // namespace geolift::cli
