// Validators for lifted meshes and their exports: the shell check val3dity makes (closed,
// 2-manifold, outward), minus self-intersections, and the structural rules of CityJSON 2.0 that
// need no schema library. Used by the writer tests and by the lift report.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "lift/model.h"

namespace geolift::lift {

// By vertex identity after merging vertices within 1e-9 m of each other, so the result does not
// depend on how the mesh indexed its vertices.
struct ShellCheck {
  bool closed = false;         // every edge is used by exactly two triangles
  bool oriented = false;       // no edge used twice in the same direction, and volume_m3 > 0
  double volume_m3 = 0;        // divergence theorem; the enclosed volume when closed and oriented
  int64_t boundary_edges = 0;  // used by one triangle
  int64_t non_manifold_edges = 0;  // used by three or more
  int64_t inconsistent_edges = 0;  // used by two triangles in the same direction
  // Triangles with a repeated (merged) vertex, left out of the edge counts, or of zero area.
  int64_t degenerate_triangles = 0;
  // Vertices where the triangles around them form more than one fan (two pieces touching there).
  int64_t non_manifold_vertices = 0;
  int64_t components = 0;  // pieces connected through edges
  // One closed, outward, 2-manifold shell without degenerate triangles.
  bool IsValidSolid() const {
    return closed && oriented && degenerate_triangles == 0 && non_manifold_vertices == 0 &&
           components == 1;
  }
};
ShellCheck CheckShell(const std::vector<Eigen::Vector3d>& vertices,
                      const std::vector<std::array<int, 3>>& triangles);
inline ShellCheck CheckShell(const FeatureMesh& mesh) {
  return CheckShell(mesh.vertices, mesh.triangles);
}

// The violations of CityJSON 2.0's structural rules in `doc` (empty: valid): required members,
// City Object and geometry types, boundary nesting depths, vertex indices, semantics shaped like
// the boundaries, parents/children references, extents. Not checked: appearance, attribute types.
std::vector<std::string> CheckCityJson(const nlohmann::json& doc);
// The same for a file; a file that cannot be read or parsed is one violation.
std::vector<std::string> CheckCityJsonFile(const std::filesystem::path& path);

// A triangulated shell read back from CityJSON, with the transform applied (CRS coordinates).
struct CityJsonShell {
  std::vector<Eigen::Vector3d> vertices_crs;
  std::vector<std::array<int, 3>> triangles;  // rings of more than 3 vertices are fanned
};
// The outer shell of the first Solid geometry of City Object `object_id`. Throws Error when there
// is no such object or Solid, or when a surface has inner rings.
CityJsonShell ReadCityJsonSolid(const nlohmann::json& doc, const std::string& object_id);

}  // namespace geolift::lift
