#include "sql/project_crs.h"

#include "core/error.h"

namespace geolift::sql {

std::optional<std::string> LoadProjectCrs3d(Connection& conn) {
  Result r = conn.Exec("SELECT crs_3d FROM project WHERE id = 1");
  if (r.Rows() == 0) return std::nullopt;
  return r.OptText(0, 0);
}

std::string RecordProjectCrs3d(Connection& conn, const std::string& crs_3d) {
  conn.Query("UPDATE project SET crs_3d = $1 WHERE id = 1 AND crs_3d IS NULL", crs_3d);
  const std::optional<std::string> in_force = LoadProjectCrs3d(conn);
  if (!in_force) Fail("the project does not exist");
  return *in_force;
}

}  // namespace geolift::sql
