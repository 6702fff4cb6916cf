// The 3D CRS of the project's heights (project.crs_3d): the compound CRS of the point clouds whose
// heights the model keeps (EPSG:7415, RD New + NAP, over a project in EPSG:28992).
#pragma once

#include <optional>
#include <string>

#include "sql/connection.h"

namespace geolift::sql {

// "EPSG:7415", or nullopt when no cloud recorded one (or there is no project).
std::optional<std::string> LoadProjectCrs3d(Connection& conn);

// Records `crs_3d` if none is recorded yet; returns the one in force. Throws Error when there is
// no project.
std::string RecordProjectCrs3d(Connection& conn, const std::string& crs_3d);

}  // namespace geolift::sql
