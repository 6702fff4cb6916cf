// The query scene: a map whose answers are known exactly, for the SQL API and the server's tests.
// Two buildings (A: 20 x 20 m at (85000, 447000), 10 m high; B: the same 40 m east, 20 m high) on
// a lawn L (84980..85080 x 446980..447040), lifted by the default rules, and one camera "north"
// 1.5 m above the ground 50 m south of the buildings, looking north (PINHOLE, 640 x 480,
// f = 500 px).
#pragma once

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/support/lawn_map.h"

namespace geolift::testing {

// Writes DIR/map.geojson and DIR/north.json; returns the geolift commands (without --db) that
// make the project from them: init, ingest, image add, lift.
inline std::vector<std::vector<std::string>> WriteQueryScene(const std::filesystem::path& dir) {
  WriteLawnMap(dir / "map.geojson");
  // x_cam = map x, y_cam = -map z, z_cam = map y: a quarter turn about x; centre
  // (85030, 446950, 1.5).
  std::ofstream(dir / "north.json") << R"({"name": "north", "width": 640, "height": 480,
  "model": "PINHOLE", "params": [500, 500, 320, 240],
  "qvec": [0.7071067811865476, 0.7071067811865476, 0, 0], "tvec": [-85030, 1.5, -446950],
  "crs": "EPSG:28992"})";
  return {{"init", "--crs", "EPSG:28992"},
          {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
           "--height-field", "height_m", "--id-field", "id"},
          {"image", "add", (dir / "north.json").string()},
          {"lift"}};
}

}  // namespace geolift::testing
