#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <set>

#include "core/error.h"
#include "lift/writers/test_models.h"
#include "lift/writers/validate.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

using nlohmann::json;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Pair;

json ReadJson(const std::filesystem::path& path) {
  std::ifstream in(path);
  return json::parse(in);
}

struct Written {
  CityJsonReport report;
  json doc;
};

Written WriteTestModel(const std::string& name) {
  const auto path = test::FreshDir(name) / "model.city.json";
  Written w;
  w.report = WriteCityJson(test::TestModel(), path);
  w.doc = ReadJson(path);
  return w;
}

// The CRS coordinates of vertex `index` of a written document.
Eigen::Vector3d VertexCrs(const json& doc, int64_t index) {
  const json& v = doc["vertices"][index];
  const json& t = doc["transform"];
  Eigen::Vector3d p;
  for (int i = 0; i < 3; ++i) {
    p[i] = v[i].get<int64_t>() * t["scale"][i].get<double>() + t["translate"][i].get<double>();
  }
  return p;
}

// Every vertex index the object's geometry uses.
std::set<int64_t> IndicesOf(const json& object) {
  std::set<int64_t> indices;
  std::function<void(const json&)> collect = [&](const json& b) {
    if (b.is_number_integer()) {
      indices.insert(b.get<int64_t>());
    } else {
      for (const json& item : b) collect(item);
    }
  };
  for (const json& g : object["geometry"]) collect(g["boundaries"]);
  return indices;
}

TEST(WriteCityJson, WritesAValidCityJson2Document) {
  const auto path = test::FreshDir("cityjson_valid") / "model.city.json";
  const CityJsonReport report = WriteCityJson(test::TestModel(), path);
  EXPECT_THAT(CheckCityJsonFile(path), IsEmpty());
  EXPECT_FALSE(std::filesystem::exists(path.string() + ".tmp"));
  EXPECT_THAT(report.objects_by_type, ElementsAre(Pair("Building", 2), Pair("LandUse", 1),
                                                  Pair("Road", 1), Pair("WaterBody", 1)));
  // 12 + 40 (the L: 10 roof, 10 floor, 20 wall) + 2 + 4 + 1.
  EXPECT_EQ(report.triangles, 59);
  EXPECT_EQ(report.dropped_degenerate_triangles, 0);
  EXPECT_THAT(report.broken_solids, IsEmpty());

  const json doc = ReadJson(path);
  EXPECT_EQ(doc["type"], "CityJSON");
  EXPECT_EQ(doc["version"], "2.0");
  EXPECT_EQ(doc["metadata"]["referenceSystem"], "https://www.opengis.net/def/crs/EPSG/0/28992");
  EXPECT_EQ(doc["vertices"].size(), static_cast<size_t>(report.vertices));
  const json& objects = doc["CityObjects"];
  EXPECT_EQ(objects["bgt_pand.cube"]["type"], "Building");
  EXPECT_EQ(objects["bgt_pand.L"]["geometry"][0]["type"], "Solid");
  EXPECT_EQ(objects["bgt_pand.L"]["geometry"][0]["lod"], "1");
  EXPECT_EQ(objects["bgt_wegdeel.w1"]["type"], "Road");
  EXPECT_EQ(objects["bgt_waterdeel.wd1"]["type"], "WaterBody");
  EXPECT_EQ(objects["bgt_waterdeel.wd1"]["geometry"][0]["type"], "MultiSurface");
  // The verge repeats the square's layer and source id.
  ASSERT_TRUE(objects.contains("bgt_wegdeel.w1-203"));
  EXPECT_EQ(objects["bgt_wegdeel.w1-203"]["type"], "LandUse");
  EXPECT_EQ(objects["bgt_wegdeel.w1-203"]["attributes"]["label"], "grass_verge");
  EXPECT_FALSE(objects["bgt_wegdeel.w1-203"]["geometry"][0].contains("semantics"));
}

TEST(WriteCityJson, KeepsAttributesAndSkipsNulls) {
  const Written w = WriteTestModel("cityjson_attributes");
  const json& cube = w.doc["CityObjects"]["bgt_pand.cube"]["attributes"];
  EXPECT_EQ(cube["bouwjaar"], 1931);
  EXPECT_EQ(cube["status"], "bestaand");
  EXPECT_FALSE(cube.contains("empty"));
  EXPECT_EQ(cube["label"], "building");
  EXPECT_EQ(cube["feature_id"], 101);
  EXPECT_EQ(cube["rule"], "extrude");
  EXPECT_EQ(cube["roof_height_m"], 1.0);
  EXPECT_EQ(cube["measuredHeight"], 1.0);
  const json& road = w.doc["CityObjects"]["bgt_wegdeel.w1"]["attributes"];
  EXPECT_EQ(road["height_points"], 17);
  EXPECT_EQ(road["height_source"], "points p50");
  EXPECT_EQ(road["functie"], "rijbaan lokale weg");
}

TEST(WriteCityJson, MapsSurfaceKindsToSemantics) {
  const Written w = WriteTestModel("cityjson_semantics");
  const auto count = [](const json& geometry) {
    std::map<std::string, int> by_type;
    const json& surfaces = geometry["semantics"]["surfaces"];
    std::function<void(const json&)> walk = [&](const json& v) {
      if (v.is_array()) {
        for (const json& x : v) walk(x);
      } else {
        by_type[v.is_null() ? "null" : surfaces[v.get<int>()]["type"].get<std::string>()]++;
      }
    };
    walk(geometry["semantics"]["values"]);
    return by_type;
  };
  const json& objects = w.doc["CityObjects"];
  EXPECT_THAT(
      count(objects["bgt_pand.cube"]["geometry"][0]),
      ElementsAre(Pair("GroundSurface", 2), Pair("RoofSurface", 2), Pair("WallSurface", 8)));
  EXPECT_THAT(count(objects["bgt_wegdeel.w1"]["geometry"][0]), ElementsAre(Pair("TrafficArea", 2)));
  EXPECT_THAT(count(objects["bgt_waterdeel.wd1"]["geometry"][0]),
              ElementsAre(Pair("WaterClosureSurface", 2), Pair("WaterSurface", 2)));
}

TEST(WriteCityJson, NeighboursShareTheVerticesOfTheirCommonEdge) {
  const Written w = WriteTestModel("cityjson_dedup");
  const json& objects = w.doc["CityObjects"];
  // The low square's corners (1, 0, 0) and (1, 1, 0), and the wall's foot 1e-7 m beside them.
  const std::set<int64_t> low = IndicesOf(objects["bgt_wegdeel.w1"]);
  const std::set<int64_t> high = IndicesOf(objects["bgt_waterdeel.wd1"]);
  std::vector<int64_t> shared;
  std::set_intersection(low.begin(), low.end(), high.begin(), high.end(),
                        std::back_inserter(shared));
  ASSERT_EQ(shared.size(), 2u);
  for (int64_t index : shared) {
    const Eigen::Vector3d p = VertexCrs(w.doc, index) - test::kOrigin;
    EXPECT_NEAR(p.x(), 1.0, 1e-9);
    EXPECT_NEAR(p.z(), 0.0, 1e-9);
  }
  // No two written vertices are equal.
  std::set<std::vector<int64_t>> distinct;
  for (const json& v : w.doc["vertices"]) distinct.insert(v.get<std::vector<int64_t>>());
  EXPECT_EQ(distinct.size(), w.doc["vertices"].size());
  // The square and the verge share their edge along y = 1 too.
  const std::set<int64_t> verge = IndicesOf(objects["bgt_wegdeel.w1-203"]);
  shared.clear();
  std::set_intersection(low.begin(), low.end(), verge.begin(), verge.end(),
                        std::back_inserter(shared));
  EXPECT_EQ(shared.size(), 2u);
}

TEST(WriteCityJson, BuildingsReadBackAsClosedSolidsWithTheirVolume) {
  const Written w = WriteTestModel("cityjson_solids");
  for (const auto& [id, volume_m3] :
       {std::pair<std::string, double>{"bgt_pand.cube", 1.0}, {"bgt_pand.L", 130.0}}) {
    const CityJsonShell shell = ReadCityJsonSolid(w.doc, id);
    const ShellCheck check = CheckShell(shell.vertices_crs, shell.triangles);
    EXPECT_TRUE(check.IsValidSolid()) << id;
    // The corners lie on the 1 mm grid, so only the arithmetic of the transform is left.
    EXPECT_NEAR(check.volume_m3, volume_m3, 1e-6) << id;
  }
}

TEST(WriteCityJson, TheTransformPutsKnownCornersAtTheirCrsCoordinates) {
  const Written w = WriteTestModel("cityjson_transform");
  const json& translate = w.doc["transform"]["translate"];
  // The minimum corner: the L's (-30, -40) at height 0 (the cube's floor).
  EXPECT_DOUBLE_EQ(translate[0].get<double>(), test::kOrigin.x() - 30);
  EXPECT_DOUBLE_EQ(translate[1].get<double>(), test::kOrigin.y() - 40);
  EXPECT_DOUBLE_EQ(translate[2].get<double>(), 0.0);
  // The L's inner corner (3, 6) at the roof.
  const Eigen::Vector3d expected = test::kOrigin + Eigen::Vector3d(-30 + 3, -40 + 6, 7);
  int found = 0;
  for (int64_t index : IndicesOf(w.doc["CityObjects"]["bgt_pand.L"])) {
    if ((VertexCrs(w.doc, index) - expected).cwiseAbs().maxCoeff() < 0.0005) ++found;
  }
  EXPECT_EQ(found, 1);
  const json& extent = w.doc["metadata"]["geographicalExtent"];
  EXPECT_DOUBLE_EQ(extent[0].get<double>(), test::kOrigin.x() - 30);
  EXPECT_NEAR(extent[3].get<double>(), test::kOrigin.x() + 11, 1e-9);
  EXPECT_NEAR(extent[4].get<double>(), test::kOrigin.y() + 21, 1e-9);
  EXPECT_NEAR(extent[5].get<double>(), 7.0, 1e-9);
}

TEST(WriteCityJson, DropsTrianglesThatQuantisationFlattensAndReportsTheOpenedSolid) {
  // A pentagon whose fifth corner is 0.1 mm beside the edge of its neighbours: on the 1 mm grid
  // the sliver ear (2, 3, 4) of the roof and of the floor has no area.
  LiftedModel model;
  model.crs = "EPSG:28992";
  model.srid = 28992;
  model.origin = test::kOrigin;
  model.meshes.push_back(test::ExtrudedBuilding(7, "sliver",
                                                {{{0, 0}, {1, 0}, {1, 1}, {0.5, 1.0001}, {0, 1}}},
                                                {{0, 1, 2}, {2, 3, 4}, {0, 2, 4}}, 0.0, 3.0));
  ASSERT_TRUE(CheckShell(model.meshes[0]).IsValidSolid());
  const auto path = test::FreshDir("cityjson_sliver") / "sliver.city.json";
  const CityJsonReport report = WriteCityJson(model, path);
  EXPECT_EQ(report.dropped_degenerate_triangles, 2);
  EXPECT_THAT(report.broken_solids, ElementsAre("bgt_pand.sliver"));
  EXPECT_THAT(CheckCityJsonFile(path), IsEmpty());
  const json doc = ReadJson(path);
  EXPECT_EQ(doc["CityObjects"]["bgt_pand.sliver"]["geometry"][0]["boundaries"][0].size(), 14u);
}

TEST(WriteCityJson, NamesTheCompoundCrsTheHeightsAreIn) {
  LiftedModel model = test::TestModel();
  model.srid = 7415;  // RD New + NAP height, over the project's EPSG:28992
  const auto path = test::FreshDir("cityjson_crs_3d") / "model.city.json";
  WriteCityJson(model, path);
  EXPECT_EQ(ReadJson(path)["metadata"]["referenceSystem"],
            "https://www.opengis.net/def/crs/EPSG/0/7415");
}

TEST(WriteCityJson, AnEmptyModelIsAValidEmptyDocument) {
  LiftedModel model;
  model.crs = "EPSG:28992";
  model.srid = 28992;
  const auto path = test::FreshDir("cityjson_empty") / "empty.city.json";
  const CityJsonReport report = WriteCityJson(model, path);
  EXPECT_EQ(report.vertices, 0);
  EXPECT_THAT(CheckCityJsonFile(path), IsEmpty());
}

TEST(WriteCityJson, RejectsATriangleOutsideItsVertices) {
  LiftedModel model = test::TestModel();
  model.meshes[2].triangles[1][2] = 9;
  const auto path = test::FreshDir("cityjson_badindex") / "bad.city.json";
  try {
    WriteCityJson(model, path);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("feature 201"));
    EXPECT_THAT(e.what(), HasSubstr("vertex 9"));
  }
  EXPECT_FALSE(std::filesystem::exists(path));
}

}  // namespace
}  // namespace geolift::lift
