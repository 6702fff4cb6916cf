#include "cli/export_colmap.h"

#include <fmt/format.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "core/colmap_text.h"
#include "core/error.h"
#include "sql/colmap_export.h"

namespace fs = std::filesystem;

namespace geolift::cli {

const char* const kExportColmapHelp =
    "\nCOLMAP: `export colmap DIR --reconstruction NAME` writes the aligned reconstruction as a "
    "COLMAP\n"
    "sparse text model (cameras.txt, images.txt, points3D.txt) in map coordinates, metres: poses "
    "are\n"
    "the posed images' (cam_from_world, the alignment applied), points their map positions, "
    "tracks\n"
    "and intrinsics as ingested (each image's keypoints renumbered 0..n-1: only those with a 3D "
    "point\n"
    "are stored). --frame local (default) subtracts the project origin, as OBJ, PLY and glTF do, "
    "so\n"
    "tools that work in float (OpenMVS, COLMAP's viewer) lose nothing; --frame crs writes project "
    "CRS\n"
    "coordinates. DIR/georeference.json gives the CRS and the origin to add back.\n";

namespace {

sql::ColmapExportFrame ParseFrame(const std::string& frame) {
  if (frame == "local") return sql::ColmapExportFrame::kLocal;
  if (frame == "crs") return sql::ColmapExportFrame::kCrs;
  FailUsage("--frame must be local or crs (got '{}')", frame);
}

std::string GeoreferenceJson(const sql::ColmapExport& e, const std::string& frame) {
  const nlohmann::json j = {
      {"crs", e.crs},
      {"frame", frame},
      {"origin_m", {e.origin_m.x(), e.origin_m.y(), e.origin_m.z()}},
      {"meaning", "x_crs = x_file + origin_m; poses are COLMAP's cam_from_world in the file frame"},
      {"units", "metres"}};
  return j.dump(2) + "\n";
}

}  // namespace

int RunExportColmap(const Context& ctx, const ExportColmapOptions& options) {
  sql::ColmapExportOptions load;
  load.reconstruction = options.reconstruction;
  load.frame = ParseFrame(options.frame);
  load.Check();
  sql::Connection conn = ctx.Connect();
  const sql::ColmapExport e = sql::LoadColmapExport(conn, load);
  if (e.model.images.empty())
    Fail("reconstruction '{}' has no posed image to export", options.reconstruction);
  WriteColmapText(options.dir, e.model);
  WriteTextFileAtomically(fs::path(options.dir) / "georeference.json",
                          GeoreferenceJson(e, options.frame));
  std::cout << fmt::format(
      "wrote {}: COLMAP text model of {}, {} cameras, {} images, {} points ({} frame, {}; origin "
      "{:.3f} {:.3f} {:.3f})\n",
      options.dir, options.reconstruction, e.model.cameras.size(), e.model.images.size(),
      e.model.points.size(), options.frame, e.crs, e.origin_m.x(), e.origin_m.y(), e.origin_m.z());
  if (e.observations_dropped > 0) {
    std::cout << fmt::format(
        "  left out {} observations of points or images without a map position\n",
        e.observations_dropped);
  }
  return 0;
}

}  // namespace geolift::cli
