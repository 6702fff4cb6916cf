// The lifted model in memory: one triangle mesh per map feature, in the project's local frame
// (project CRS coordinates minus the project origin, metres, doubles). Lifting fills it; the
// database stores it; the writers (CityJSON, OBJ, PLY, glTF) export it.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/labels.h"

namespace geolift::lift {

// What a triangle is part of. Values are stored in the database (meshes.triangle_kinds).
enum class SurfaceKind : uint8_t {
  kGround = 0,  // the top of a ground surface (road, lawn, water, terrain)
  kRoof = 1,    // a building's roof
  kWall = 2,    // a building's facade, or a vertical wall closing a height jump between surfaces
  kFloor = 3,   // a building's bottom (faces down)
  kRiser = 4,   // the vertical face of a stair step
  kTread = 5,   // the flat face of a stair step
};
const char* SurfaceKindName(SurfaceKind kind);

struct FeatureMesh {
  int64_t feature_id = 0;  // features.id
  std::string source_id;   // the source's id of the feature
  std::string layer;       // the layer it came from
  std::string label;       // building, pavement, plants, water, unknown, ...
  std::string rule;        // the lifting rule that made it
  // Where the height came from: "attribute height", "levels x 3 m", "points p90", "default",
  // "override", ...; with the number of points when points decided it.
  std::string height_source;
  std::optional<int64_t> height_points;
  std::optional<double> roof_height_m;  // buildings: the roof (absolute height, map frame)
  std::optional<double>
      base_height_m;  // buildings: the base; ground: the surface height at its centre
  // True for a building: the triangles form one closed shell, consistently oriented outward.
  bool solid = false;
  // A surface lifted on its own above the ground (a bridge deck), not stitched into the ground.
  bool elevated = false;
  std::vector<Eigen::Vector3d> vertices;      // local frame
  std::vector<std::array<int, 3>> triangles;  // counter-clockwise seen from outside (or above)
  std::vector<SurfaceKind> kinds;             // one per triangle
  nlohmann::json attributes = nlohmann::json::object();  // the feature's source attributes
};

struct LiftedModel {
  std::string crs;  // "EPSG:N" (the project CRS)
  int srid = 0;     // the EPSG code of x, y and z: the compound CRS of the heights if known (7415)
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // local frame origin in CRS coordinates
  std::vector<FeatureMesh> meshes;
  // The database's labels (labels.id, name, legend colour), as LoadModel reads them; the writers
  // number labels by these ids (canonical labels need no entry).
  std::vector<LabelInfo> labels;
};

// The legend colour of a label (the paper's: building maroon, plants green, pavement purple, water
// blue, sky cyan, unknown black); extra labels get colours from core/labels.h.
std::array<uint8_t, 3> LabelColour(const std::string& label);

}  // namespace geolift::lift
