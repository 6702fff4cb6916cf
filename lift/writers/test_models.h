// Small lifted models with exact, known geometry for the writer tests.
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "lift/model.h"

namespace geolift::lift::test {

// The local frame origin of the test models (EPSG:28992, Amersfoort / RD New).
inline const Eigen::Vector3d kOrigin(85000.25, 447500.5, 0.0);

// A closed LoD1 solid: the footprint `rings` (outer ring counter-clockwise, holes clockwise, seen
// from above; their vertices numbered in order across the rings) extruded from base_m to roof_m.
// `footprint` is a triangulation of the rings' vertices, counter-clockwise from above. Vertices:
// first every ring vertex at base_m, then every ring vertex at roof_m.
FeatureMesh ExtrudedBuilding(int64_t feature_id, const std::string& source_id,
                             const std::vector<std::vector<Eigen::Vector2d>>& rings,
                             const std::vector<std::array<int, 3>>& footprint, double base_m,
                             double roof_m);

// The unit cube [10, 11] x [20, 21] x [0, 1] (local frame), volume 1 m^3.
FeatureMesh UnitCubeBuilding();
// An L (6 m x 6 m minus the 3 m x 3 m upper right) with a 1 m x 1 m courtyard, shifted by
// (-30, -40), from 2 m to 7 m: 26 m^2 x 5 m = 130 m^3.
FeatureMesh LShapedBuilding();
inline constexpr double kLShapedVolumeM3 = 130.0;
// Pavement [0, 1] x [0, 1] at height 0.
FeatureMesh GroundSquareLow();
// Water [1, 2] x [0, 1] at height 1, with a wall facing -x down to height 0 along x = 1 whose
// bottom corners are 1e-7 m off the low square's corners (they meet on the 1 mm grid).
FeatureMesh GroundSquareHigh();

// The cube, the L, the two squares, and a small "grass_verge" triangle whose layer and source id
// repeat the low square's (so its CityObject id needs the feature id appended).
// model.labels: the canonical six and grass_verge (id 16), as a database with a label map has them.
LiftedModel TestModel();

// The legend colour of `label` in model.labels.
std::array<uint8_t, 3> ColourOf(const LiftedModel& model, const std::string& label);

// A fresh empty directory under the test temporary directory.
std::filesystem::path FreshDir(const std::string& name);
std::string ReadBytes(const std::filesystem::path& path);

}  // namespace geolift::lift::test
