#include "sql/project.h"

#include <cmath>

#include "core/error.h"

namespace geolift::sql {

std::optional<Project> LoadProject(Connection& conn) {
  Result r = conn.Exec("SELECT crs, srid, origin_x, origin_y, origin_z FROM project WHERE id = 1");
  if (r.Rows() == 0) return std::nullopt;
  Project p;
  p.crs = std::string(r.Text(0, 0));
  p.srid = static_cast<int>(r.Int(0, 1));
  if (!r.IsNull(0, 2))
    p.origin = Eigen::Vector3d(r.Double(0, 2), r.Double(0, 3), r.OptDouble(0, 4).value_or(0));
  return p;
}

Project CreateProject(Connection& conn, int srid, const std::string& srs_wkt,
                      const std::string& proj4) {
  if (LoadProject(conn)) Fail("the project already exists");
  Result known = conn.Query("SELECT 1 FROM spatial_ref_sys WHERE srid = $1", srid);
  if (known.Rows() == 0) {
    conn.Query(
        "INSERT INTO spatial_ref_sys (srid, auth_name, auth_srid, srtext, proj4text) "
        "VALUES ($1, 'EPSG', $1, $2, $3)",
        srid, srs_wkt, proj4);
  }
  conn.Query("INSERT INTO project (id, crs, srid) VALUES (1, $1, $2)",
             "EPSG:" + std::to_string(srid), srid);
  // The typmods need a literal; srid is an integer we produced, not user text.
  const std::string s = std::to_string(srid);
  conn.Exec("ALTER TABLE features ALTER COLUMN geom TYPE geometry(MultiPolygon, " + s +
            ") USING ST_SetSRID(geom, " + s + ")");
  // The view of all points depends on the column: made again after the change.
  conn.Exec("DROP VIEW sfm_points");
  conn.Exec("ALTER TABLE sfm_point_rows ALTER COLUMN geom TYPE geometry(PointZ, " + s +
            ") USING ST_SetSRID(geom, " + s + ")");
  conn.Exec("SELECT create_sfm_points_view()");
  conn.Exec(
      "CREATE INDEX point_patches_extent_idx ON point_patches USING gist (ST_MakeEnvelope(min_x, "
      "min_y, max_x, max_y, " +
      s + "))");
  conn.Exec("ALTER TABLE posed_images ALTER COLUMN center TYPE geometry(PointZ, " + s +
            ") USING ST_SetSRID(center, " + s + ")");
  conn.Exec("ALTER TABLE meshes ALTER COLUMN geom TYPE geometry(PolyhedralSurfaceZ, " + s +
            ") USING ST_SetSRID(geom, " + s + ")");
  // The type change resets the column's compression: lz4 again (pglz took 40% of the server's
  // time storing a lift).
  conn.Exec("SELECT compress_meshes_by_lz4()");
  return *LoadProject(conn);
}

Eigen::Vector3d EnsureProjectOrigin(Connection& conn, const Eigen::Vector3d& proposed) {
  conn.Query(
      "UPDATE project SET origin_x = $1, origin_y = $2, origin_z = $3 WHERE id = 1 AND origin_x IS "
      "NULL",
      proposed.x(), proposed.y(), proposed.z());
  auto project = LoadProject(conn);
  if (!project || !project->origin) Fail("the project has no origin");
  return *project->origin;
}

Eigen::Vector3d RoundedOrigin(const Eigen::Vector3d& centre) {
  auto snap = [](double v) { return std::round(v / 100.0) * 100.0; };
  return {snap(centre.x()), snap(centre.y()), std::round(centre.z())};
}

}  // namespace geolift::sql
