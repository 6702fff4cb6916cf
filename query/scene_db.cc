#include "query/scene_db.h"

#include <chrono>

#include "core/error.h"
#include "core/labels.h"
#include "sql/project.h"
#include "sql/wkb.h"

namespace geolift::query {

void SceneLoadOptions::Check() const {
  if (!(range_m >= 0))
    FailUsage("the scene range must be 0 (everything) or positive metres, not {}", range_m);
  for (const auto& c : camera_centres_map) {
    if (!c.allFinite()) Fail("a camera centre is not finite");
  }
}

LoadedScene LoadScene(sql::Connection& conn, const SceneLoadOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const auto project = sql::LoadProject(conn);
  if (!project) Fail("the project has no CRS yet: ingest a map and run geolift lift first");
  LoadedScene scene;
  scene.crs = project->crs;
  scene.origin_map = project->origin.value_or(Eigen::Vector3d::Zero());
  scene.meshes_in_model = conn.Query("SELECT count(*) FROM meshes").Int(0, 0);
  if (scene.meshes_in_model == 0) Fail("nothing has been lifted yet: run geolift lift first");
  const std::string columns = "m.feature_id, m.label_id, ST_AsBinary(m.geom, 'NDR')";
  sql::Result rows;
  if (options.range_m > 0 && !options.camera_centres_map.empty()) {
    std::vector<double> xs, ys;
    for (const auto& c : options.camera_centres_map) {
      xs.push_back(c.x());
      ys.push_back(c.y());
    }
    // One index probe per camera; a mesh near several cameras is loaded once.
    rows = conn.Query("SELECT " + columns +
                          " FROM meshes m WHERE m.feature_id IN (SELECT DISTINCT n.feature_id FROM "
                          "unnest($1::float8[], "
                          "$2::float8[]) AS c(x, y) JOIN meshes n ON n.geom && ST_MakeEnvelope(c.x "
                          "- $3, c.y - $3, c.x + $3, "
                          "c.y + $3, $4)) ORDER BY m.feature_id",
                      xs, ys, options.range_m, project->srid);
  } else {
    rows = conn.Query("SELECT " + columns + " FROM meshes m ORDER BY m.feature_id");
  }
  for (int i = 0; i < rows.Rows(); ++i) {
    const int64_t feature_id = rows.Int(i, 0);
    const int64_t label_id = rows.Int(i, 1);
    if (label_id < 0 || label_id > 255)
      Fail("database: feature {} has label id {} (labels are 0..255)", feature_id, label_id);
    const std::vector<uint8_t> wkb = sql::BytesFromByteaText(rows.Text(i, 2));
    const sql::WkbMesh mesh = sql::MeshFromWkb(wkb.data(), wkb.size(), scene.origin_map, false,
                                               fmt::format("the mesh of feature {}", feature_id));
    scene.triangles.Add(mesh.vertices, mesh.triangles, feature_id, static_cast<uint8_t>(label_id));
  }
  scene.meshes = rows.Rows();
  scene.load_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return scene;
}

LabelLegend LoadLabelLegend(sql::Connection& conn) {
  LabelLegend legend;
  sql::Result r = conn.Query("SELECT id, name, color_r, color_g, color_b FROM labels ORDER BY id");
  for (int i = 0; i < r.Rows(); ++i) {
    const int id = static_cast<int>(r.Int(i, 0));
    legend.names[id] = std::string(r.Text(i, 1));
    legend.colours[id] = {static_cast<uint8_t>(r.Int(i, 2)), static_cast<uint8_t>(r.Int(i, 3)),
                          static_cast<uint8_t>(r.Int(i, 4))};
    if (legend.names[id] == "sky") legend.sky_id = id;
    if (legend.names[id] == "unknown") legend.unknown_id = id;
  }
  return legend;
}

}  // namespace geolift::query
