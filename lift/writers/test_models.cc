#include "lift/writers/test_models.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

namespace geolift::lift::test {

FeatureMesh ExtrudedBuilding(int64_t feature_id, const std::string& source_id,
                             const std::vector<std::vector<Eigen::Vector2d>>& rings,
                             const std::vector<std::array<int, 3>>& footprint, double base_m,
                             double roof_m) {
  FeatureMesh mesh;
  mesh.feature_id = feature_id;
  mesh.source_id = source_id;
  mesh.layer = "bgt_pand";
  mesh.label = "building";
  mesh.rule = "extrude";
  mesh.height_source = "attribute height";
  mesh.roof_height_m = roof_m;
  mesh.base_height_m = base_m;
  mesh.solid = true;
  std::vector<Eigen::Vector2d> ring_points;
  for (const auto& ring : rings) ring_points.insert(ring_points.end(), ring.begin(), ring.end());
  const int n = static_cast<int>(ring_points.size());
  for (double z : {base_m, roof_m}) {
    for (const Eigen::Vector2d& p : ring_points) mesh.vertices.emplace_back(p.x(), p.y(), z);
  }
  for (const auto& [a, b, c] : footprint) {
    mesh.triangles.push_back({a, c, b});  // the floor faces down
    mesh.kinds.push_back(SurfaceKind::kFloor);
    mesh.triangles.push_back({n + a, n + b, n + c});
    mesh.kinds.push_back(SurfaceKind::kRoof);
  }
  // The material is left of every ring edge (outer counter-clockwise, holes clockwise), so the
  // quad (a, b, b', a') faces out.
  int first = 0;
  for (const auto& ring : rings) {
    const int size = static_cast<int>(ring.size());
    for (int i = 0; i < size; ++i) {
      const int a = first + i, b = first + (i + 1) % size;
      mesh.triangles.push_back({a, b, n + b});
      mesh.triangles.push_back({a, n + b, n + a});
      mesh.kinds.insert(mesh.kinds.end(), 2, SurfaceKind::kWall);
    }
    first += size;
  }
  return mesh;
}

FeatureMesh UnitCubeBuilding() {
  FeatureMesh mesh = ExtrudedBuilding(101, "cube", {{{10, 20}, {11, 20}, {11, 21}, {10, 21}}},
                                      {{0, 1, 2}, {0, 2, 3}}, 0.0, 1.0);
  mesh.attributes = {{"bouwjaar", 1931}, {"status", "bestaand"}, {"empty", nullptr}};
  return mesh;
}

FeatureMesh LShapedBuilding() {
  const Eigen::Vector2d shift(-30, -40);
  std::vector<std::vector<Eigen::Vector2d>> rings = {
      {{0, 0}, {6, 0}, {6, 3}, {3, 3}, {3, 6}, {0, 6}},  // 0..5, counter-clockwise
      {{1, 1}, {1, 2}, {2, 2}, {2, 1}},                  // 6..9, the courtyard, clockwise
  };
  for (auto& ring : rings) {
    for (auto& p : ring) p += shift;
  }
  // Ten triangles (10 vertices + 2 per hole - 2), 26 m^2 in all, written out by hand.
  const std::vector<std::array<int, 3>> footprint = {{0, 9, 6}, {0, 1, 9}, {1, 2, 9}, {9, 2, 8},
                                                     {8, 2, 3}, {8, 3, 4}, {7, 8, 4}, {7, 4, 5},
                                                     {0, 6, 7}, {0, 7, 5}};
  return ExtrudedBuilding(102, "L", rings, footprint, 2.0, 7.0);
}

FeatureMesh GroundSquareLow() {
  FeatureMesh mesh;
  mesh.feature_id = 201;
  mesh.source_id = "w1";
  mesh.layer = "bgt_wegdeel";
  mesh.label = "pavement";
  mesh.rule = "drape";
  mesh.height_source = "points p50";
  mesh.height_points = 17;
  mesh.base_height_m = 0.0;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  mesh.triangles = {{0, 1, 2}, {0, 2, 3}};
  mesh.kinds = {SurfaceKind::kGround, SurfaceKind::kGround};
  mesh.attributes = {{"functie", "rijbaan lokale weg"}};
  return mesh;
}

FeatureMesh GroundSquareHigh() {
  FeatureMesh mesh;
  mesh.feature_id = 202;
  mesh.source_id = "wd1";
  mesh.layer = "bgt_waterdeel";
  mesh.label = "water";
  mesh.rule = "flat";
  mesh.height_source = "default";
  mesh.base_height_m = 1.0;
  const double off = 1e-7;  // the wall's foot, a rounding error away from the low square
  mesh.vertices = {{1, 0, 1}, {2, 0, 1}, {2, 1, 1}, {1, 1, 1}, {1 + off, 0, 0}, {1 + off, 1, 0}};
  mesh.triangles = {{0, 1, 2}, {0, 2, 3}, {4, 3, 5}, {4, 0, 3}};
  mesh.kinds = {SurfaceKind::kGround, SurfaceKind::kGround, SurfaceKind::kWall, SurfaceKind::kWall};
  return mesh;
}

LiftedModel TestModel() {
  LiftedModel model;
  model.crs = "EPSG:28992";
  model.srid = 28992;
  model.origin = kOrigin;
  model.meshes = {UnitCubeBuilding(), LShapedBuilding(), GroundSquareLow(), GroundSquareHigh()};
  FeatureMesh verge;
  verge.feature_id = 203;
  verge.source_id = "w1";  // the same id as the low square: the CityObject id gets "-203"
  verge.layer = "bgt_wegdeel";
  verge.label = "grass_verge";
  verge.vertices = {{0, 1, 0}, {1, 1, 0}, {0, 2, 0}};
  verge.triangles = {{0, 1, 2}};
  verge.kinds = {SurfaceKind::kGround};
  model.meshes.push_back(verge);
  // The database's labels: the canonical six and one a label map added.
  model.labels = CanonicalLabels();
  model.labels.push_back({16, "grass_verge", {20, 160, 60}});
  return model;
}

std::array<uint8_t, 3> ColourOf(const LiftedModel& model, const std::string& label) {
  for (const LabelInfo& l : model.labels) {
    if (l.name == label) return l.rgb;
  }
  ADD_FAILURE() << "no label " << label << " in the model";
  return {};
}

std::filesystem::path FreshDir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / ("geolift_writers_" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

std::string ReadBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  return bytes.str();
}

}  // namespace geolift::lift::test
