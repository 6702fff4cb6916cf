// The map of the SQL API and serve tests, whose answers are known exactly: in EPSG:28992, two
// buildings (A: 85000..85020 x 447000..447020, 10 m high; B: 85040..85060, 20 m high) on a lawn L
// (84980..85080 x 446980..447040), with the properties id, class and height_m.
#pragma once

#include <filesystem>
#include <fstream>

namespace geolift::testing {

inline void WriteLawnMap(const std::filesystem::path& path) {
  std::ofstream(path) << R"({"type": "FeatureCollection",
  "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}},
  "features": [
  {"type": "Feature", "properties": {"id": "A", "class": "building", "height_m": 10},
   "geometry": {"type": "Polygon", "coordinates": [[[85000, 447000], [85020, 447000],
     [85020, 447020], [85000, 447020], [85000, 447000]]]}},
  {"type": "Feature", "properties": {"id": "B", "class": "building", "height_m": 20},
   "geometry": {"type": "Polygon", "coordinates": [[[85040, 447000], [85060, 447000],
     [85060, 447020], [85040, 447020], [85040, 447000]]]}},
  {"type": "Feature", "properties": {"id": "L", "class": "plants"},
   "geometry": {"type": "Polygon", "coordinates": [[[84980, 446980], [85080, 446980],
     [85080, 447040], [84980, 447040], [84980, 446980]]]}}]})";
}

}  // namespace geolift::testing
