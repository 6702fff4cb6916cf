// A tiny map for the export and build tests: two layers of GeoJSON in EPSG:28992 written into a
// directory. "pand" holds two buildings (10 m and 20 m high), "water" one pond between them.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace geolift::testing {

// A square polygon feature with its lower left corner at (x, y), side `side_m`.
inline std::string SquareFeature(const std::string& id, const std::string& cls, double x, double y,
                                 double side_m, double height_m) {
  const std::string ring = "[[" + std::to_string(x) + "," + std::to_string(y) + "],[" +
                           std::to_string(x + side_m) + "," + std::to_string(y) + "],[" +
                           std::to_string(x + side_m) + "," + std::to_string(y + side_m) + "],[" +
                           std::to_string(x) + "," + std::to_string(y + side_m) + "],[" +
                           std::to_string(x) + "," + std::to_string(y) + "]]";
  return R"({"type":"Feature","id":")" + id + R"(","properties":{"class":")" + cls +
         R"(","height_m":)" + std::to_string(height_m) +
         R"(},"geometry":{"type":"Polygon","coordinates":[)" + ring + "]}}";
}

inline std::filesystem::path WriteLayer(const std::filesystem::path& dir, const std::string& name,
                                        const std::vector<std::string>& features) {
  const std::filesystem::path path = dir / (name + ".geojson");
  std::ofstream out(path);
  out << R"({"type":"FeatureCollection","name":")" << name
      << R"(","crs":{"type":"name","properties":{"name":"urn:ogc:def:crs:EPSG::28992"}},)"
      << R"("features":[)";
  for (size_t i = 0; i < features.size(); ++i) out << (i ? "," : "") << features[i];
  out << "]}\n";
  return path;
}

// The two layer files: pand.geojson (buildings b1 at 85000,447000 and b2 at 85100,447000, 10 m
// squares) and water.geojson (pond w1, a 20 m square at 85040,447040).
inline std::vector<std::string> WriteTinyMap(const std::filesystem::path& dir) {
  return {WriteLayer(dir, "pand",
                     {SquareFeature("b1", "building", 85000, 447000, 10, 10),
                      SquareFeature("b2", "building", 85100, 447000, 10, 20)})
              .string(),
          WriteLayer(dir, "water", {SquareFeature("w1", "water", 85040, 447040, 20, 0)}).string()};
}

// The flags that ingest (or build) the tiny map with its labels and heights.
inline std::vector<std::string> TinyMapFlags() {
  return {"--label-field", "class", "--height-field", "height_m"};
}

}  // namespace geolift::testing
