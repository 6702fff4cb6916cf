// The project row: CRS and local origin. One project per database.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>

#include "sql/connection.h"

namespace geolift::sql {

struct Project {
  std::string crs;  // "EPSG:28992"
  int srid = 0;
  std::optional<Eigen::Vector3d> origin;  // local metric origin in the project CRS
};

std::optional<Project> LoadProject(Connection& conn);

// Creates the project row and types the geometry columns with the SRID. `srs_wkt` is stored in
// spatial_ref_sys when PostGIS does not know the SRID. Must run inside the caller's transaction.
Project CreateProject(Connection& conn, int srid, const std::string& srs_wkt,
                      const std::string& proj4);

// Sets the origin if the project has none yet; returns the origin in force.
Eigen::Vector3d EnsureProjectOrigin(Connection& conn, const Eigen::Vector3d& proposed);

// Snaps a point to a 100 m grid: the origin proposed for data around it.
Eigen::Vector3d RoundedOrigin(const Eigen::Vector3d& centre);

}  // namespace geolift::sql
