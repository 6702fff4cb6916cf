// The scene a batch of images is rendered against, from the meshes table: every mesh, or only those
// within a range of the cameras (a spatial query on the meshes' index), in the project's local
// frame.
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

#include "query/raycaster.h"
#include "sql/connection.h"

namespace geolift::query {

struct SceneLoadOptions {
  // Only meshes whose bounding box comes within range_m (horizontally) of a camera centre; 0 loads
  // the whole model.
  double range_m = 0;
  std::vector<Eigen::Vector3d> camera_centres_map;  // project CRS

  void Check() const;
};

struct LoadedScene {
  SceneTriangles triangles;
  std::string crs;
  Eigen::Vector3d origin_map = Eigen::Vector3d::Zero();  // local frame origin in CRS coordinates
  int64_t meshes = 0;
  int64_t meshes_in_model = 0;
  double load_seconds = 0;
};

// Throws Error when nothing has been lifted yet.
LoadedScene LoadScene(sql::Connection& conn, const SceneLoadOptions& options);

// id -> name of every label (for labels.json), and id -> legend colour.
struct LabelLegend {
  std::map<int, std::string> names;
  std::map<int, std::array<uint8_t, 3>> colours;
  int sky_id = 5;
  int unknown_id = 0;
};
LabelLegend LoadLabelLegend(sql::Connection& conn);

}  // namespace geolift::query
