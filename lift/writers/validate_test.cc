#include "lift/writers/validate.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include "core/error.h"
#include "lift/writers/test_models.h"

namespace geolift::lift {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Not;

struct Mesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> triangles;
};

// The unit cube at far-away map coordinates, outward.
Mesh Cube(const Eigen::Vector3d& corner = test::kOrigin) {
  const FeatureMesh cube = test::ExtrudedBuilding(1, "c", {{{0, 0}, {1, 0}, {1, 1}, {0, 1}}},
                                                  {{0, 1, 2}, {0, 2, 3}}, 0.0, 1.0);
  Mesh mesh{cube.vertices, cube.triangles};
  for (auto& v : mesh.vertices) v += corner;
  return mesh;
}

TEST(CheckShell, AClosedOutwardCubeIsAValidSolidOfOneCubicMetre) {
  const Mesh cube = Cube();
  const ShellCheck check = CheckShell(cube.vertices, cube.triangles);
  EXPECT_TRUE(check.closed);
  EXPECT_TRUE(check.oriented);
  EXPECT_TRUE(check.IsValidSolid());
  EXPECT_NEAR(check.volume_m3, 1.0, 1e-9);
  EXPECT_EQ(check.boundary_edges, 0);
  EXPECT_EQ(check.non_manifold_edges, 0);
  EXPECT_EQ(check.inconsistent_edges, 0);
  EXPECT_EQ(check.components, 1);
}

TEST(CheckShell, TheLShapedBuildingWithACourtyardIsClosedWithItsAnalyticVolume) {
  const FeatureMesh l = test::LShapedBuilding();
  const ShellCheck check = CheckShell(l);
  EXPECT_TRUE(check.IsValidSolid());
  EXPECT_NEAR(check.volume_m3, test::kLShapedVolumeM3, 1e-9);
}

TEST(CheckShell, JudgesByVertexIdentityNotByIndex) {
  // Every triangle with its own three vertices, a few 1e-10 m apart: the same closed cube.
  const Mesh cube = Cube();
  Mesh soup;
  for (size_t t = 0; t < cube.triangles.size(); ++t) {
    std::array<int, 3> tri;
    for (int k = 0; k < 3; ++k) {
      tri[k] = static_cast<int>(soup.vertices.size());
      soup.vertices.push_back(cube.vertices[cube.triangles[t][k]] +
                              Eigen::Vector3d::Constant(t % 2 == 0 ? 1e-10 : -1e-10));
    }
    soup.triangles.push_back(tri);
  }
  const ShellCheck check = CheckShell(soup.vertices, soup.triangles);
  EXPECT_TRUE(check.IsValidSolid());
  EXPECT_NEAR(check.volume_m3, 1.0, 1e-6);
}

TEST(CheckShell, AnOpenBoxIsNotClosed) {
  Mesh box = Cube();
  // The roof is triangles 1 and 3 (ExtrudedBuilding puts floor, roof for each footprint triangle).
  box.triangles.erase(box.triangles.begin() + 3);
  box.triangles.erase(box.triangles.begin() + 1);
  const ShellCheck check = CheckShell(box.vertices, box.triangles);
  EXPECT_FALSE(check.closed);
  EXPECT_EQ(check.boundary_edges, 4);
  EXPECT_FALSE(check.IsValidSolid());
}

TEST(CheckShell, AFlippedFaceMakesEdgesInconsistent) {
  Mesh box = Cube();
  std::swap(box.triangles[5][1], box.triangles[5][2]);
  const ShellCheck check = CheckShell(box.vertices, box.triangles);
  EXPECT_TRUE(check.closed);
  EXPECT_FALSE(check.oriented);
  EXPECT_EQ(check.inconsistent_edges, 3);
}

TEST(CheckShell, AnInvertedBoxHasNegativeVolume) {
  Mesh box = Cube();
  for (auto& tri : box.triangles) std::swap(tri[1], tri[2]);
  const ShellCheck check = CheckShell(box.vertices, box.triangles);
  EXPECT_TRUE(check.closed);
  EXPECT_EQ(check.inconsistent_edges, 0);
  EXPECT_FALSE(check.oriented);
  EXPECT_NEAR(check.volume_m3, -1.0, 1e-9);
}

TEST(CheckShell, AFinOnAnEdgeIsNonManifold) {
  Mesh box = Cube();
  // A triangle standing on the bottom edge from vertex 0 to vertex 1.
  box.vertices.push_back(test::kOrigin + Eigen::Vector3d(0.5, -1, 0));
  box.triangles.push_back({0, 1, static_cast<int>(box.vertices.size()) - 1});
  const ShellCheck check = CheckShell(box.vertices, box.triangles);
  EXPECT_FALSE(check.closed);
  EXPECT_EQ(check.non_manifold_edges, 1);
  EXPECT_EQ(check.boundary_edges, 2);
}

TEST(CheckShell, TwoCubesTouchingAtACornerAreNotOneSolid) {
  Mesh a = Cube(), b = Cube(test::kOrigin + Eigen::Vector3d(1, 1, 1));
  const int offset = static_cast<int>(a.vertices.size());
  a.vertices.insert(a.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (auto tri : b.triangles)
    a.triangles.push_back({tri[0] + offset, tri[1] + offset, tri[2] + offset});
  const ShellCheck check = CheckShell(a.vertices, a.triangles);
  EXPECT_TRUE(check.closed);
  EXPECT_TRUE(check.oriented);
  EXPECT_EQ(check.non_manifold_vertices, 1);
  EXPECT_EQ(check.components, 2);
  EXPECT_FALSE(check.IsValidSolid());
  EXPECT_NEAR(check.volume_m3, 2.0, 1e-9);
}

TEST(CheckShell, RepeatedVerticesAreDegenerateAndBadIndicesThrow) {
  Mesh box = Cube();
  box.triangles.push_back({0, 0, 1});
  EXPECT_EQ(CheckShell(box.vertices, box.triangles).degenerate_triangles, 1);
  box.triangles.push_back({0, 1, 99});
  EXPECT_THROW(CheckShell(box.vertices, box.triangles), Error);
}

// A small valid CityJSON 2.0 document: a cube Building with semantics and a MultiSurface.
json ValidDocument() {
  return json::parse(R"({
    "type": "CityJSON", "version": "2.0",
    "transform": {"scale": [0.001, 0.001, 0.001], "translate": [85000.25, 447500.5, 0]},
    "metadata": {"referenceSystem": "https://www.opengis.net/def/crs/EPSG/0/28992",
                 "geographicalExtent": [85000.25, 447500.5, 0, 85001.25, 447501.5, 1]},
    "CityObjects": {
      "b1": {"type": "Building", "children": ["b1-part"], "geometry": [{
        "type": "Solid", "lod": "1",
        "boundaries": [[[[0, 3, 2, 1]], [[4, 5, 6, 7]], [[0, 1, 5, 4]], [[1, 2, 6, 5]],
                        [[2, 3, 7, 6]], [[3, 0, 4, 7]]]],
        "semantics": {"surfaces": [{"type": "GroundSurface"}, {"type": "RoofSurface"},
                                   {"type": "WallSurface"}],
                      "values": [[0, 1, 2, 2, 2, null]]}}]},
      "b1-part": {"type": "BuildingPart", "parents": ["b1"]},
      "r1": {"type": "Road", "attributes": {"label": "pavement"}, "geometry": [{
        "type": "MultiSurface", "lod": "1", "boundaries": [[[0, 1, 2]], [[0, 2, 3]]],
        "semantics": {"surfaces": [{"type": "TrafficArea"}], "values": [0, null]}}]}
    },
    "vertices": [[0, 0, 0], [1000, 0, 0], [1000, 1000, 0], [0, 1000, 0],
                 [0, 0, 1000], [1000, 0, 1000], [1000, 1000, 1000], [0, 1000, 1000]]
  })");
}

std::string Joined(const std::vector<std::string>& violations) {
  std::string text;
  for (const auto& v : violations) text += v + "\n";
  return text;
}

TEST(CheckCityJson, AcceptsAValidDocument) {
  EXPECT_THAT(CheckCityJson(ValidDocument()), IsEmpty());
}

TEST(CheckCityJson, CatchesAMissingVersion) {
  json doc = ValidDocument();
  doc.erase("version");
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("has no \"version\""));
  doc["version"] = "1.1";
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("not \"2.0\""));
}

TEST(CheckCityJson, CatchesAMissingTransformAndBadVertices) {
  json doc = ValidDocument();
  doc.erase("transform");
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("no \"transform\""));
  doc = ValidDocument();
  doc["vertices"][2] = {1.5, 0, 0};
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("\"vertices\"[2]"));
}

TEST(CheckCityJson, CatchesAVertexIndexOutOfRange) {
  json doc = ValidDocument();
  doc["CityObjects"]["r1"]["geometry"][0]["boundaries"][1][0][2] = 8;
  const std::string text = Joined(CheckCityJson(doc));
  EXPECT_THAT(text, HasSubstr("uses vertex 8, outside the 8 vertices"));
  EXPECT_THAT(text, HasSubstr("boundaries[1][0][2]"));
}

TEST(CheckCityJson, CatchesAWrongNestingDepth) {
  json doc = ValidDocument();
  // A Solid written with MultiSurface nesting (one level short).
  doc["CityObjects"]["b1"]["geometry"][0]["boundaries"] =
      doc["CityObjects"]["b1"]["geometry"][0]["boundaries"][0];
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("nesting depth 4 expected"));
}

TEST(CheckCityJson, CatchesMisShapedSemanticsValues) {
  json doc = ValidDocument();
  // A Solid's values are one array per shell.
  doc["CityObjects"]["b1"]["geometry"][0]["semantics"]["values"] = json::array({0});
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("where an array shaped like the boundaries"));
  doc = ValidDocument();
  doc["CityObjects"]["b1"]["geometry"][0]["semantics"]["values"] = {{0, 1, 2, 2, 2}};
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("has 5 items for 6 in the boundaries"));
  doc = ValidDocument();
  doc["CityObjects"]["r1"]["geometry"][0]["semantics"]["values"] = json::array({0});
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("has 1 items for 2 in the boundaries"));
  doc = ValidDocument();
  doc["CityObjects"]["r1"]["geometry"][0]["semantics"]["values"] = {0, 1};
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("outside the 1 semantic surfaces"));
}

TEST(CheckCityJson, CatchesUnknownTypes) {
  json doc = ValidDocument();
  doc["CityObjects"]["r1"]["type"] = "Street";
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("\"Street\", not a CityJSON 2.0 City Object"));
  doc = ValidDocument();
  doc["CityObjects"]["r1"]["geometry"][0]["type"] = "Polygon";
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("\"Polygon\", not a CityJSON geometry type"));
  doc = ValidDocument();
  doc["CityObjects"]["r1"]["geometry"][0]["semantics"]["surfaces"][0]["type"] = "Asphalt";
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("\"Asphalt\", not a CityJSON semantic"));
}

TEST(CheckCityJson, CatchesBrokenParentsLodAndExtent) {
  json doc = ValidDocument();
  doc["CityObjects"]["b1-part"]["parents"] = {"b2"};
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("refers to \"b2\", which is not"));
  doc = ValidDocument();
  doc["CityObjects"]["b1-part"].erase("parents");
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("2nd-level City Object) without"));
  doc = ValidDocument();
  doc["CityObjects"]["r1"]["geometry"][0]["lod"] = 1;
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("not a string such as \"1\""));
  doc = ValidDocument();
  doc["metadata"]["geographicalExtent"].erase(5);
  EXPECT_THAT(Joined(CheckCityJson(doc)), HasSubstr("is not an array of 6 numbers"));
}

TEST(CheckCityJson, AFileThatIsNotJsonIsOneViolation) {
  const auto dir = test::FreshDir("checkfile");
  std::ofstream(dir / "broken.city.json") << "{\"type\": \"CityJSON\",";
  const auto violations = CheckCityJsonFile(dir / "broken.city.json");
  ASSERT_EQ(violations.size(), 1u);
  EXPECT_THAT(violations[0], HasSubstr("not valid JSON"));
  EXPECT_THAT(CheckCityJsonFile(dir / "missing.city.json"), Not(IsEmpty()));
}

TEST(ReadCityJsonSolid, AppliesTheTransformAndFansRings) {
  const CityJsonShell shell = ReadCityJsonSolid(ValidDocument(), "b1");
  EXPECT_EQ(shell.triangles.size(), 12u);
  ASSERT_EQ(shell.vertices_crs.size(), 8u);
  EXPECT_NEAR(shell.vertices_crs[0].x(), 85000.25, 1e-9);
  EXPECT_NEAR(shell.vertices_crs[2].y(), 447501.5, 1e-9);
  const ShellCheck check = CheckShell(shell.vertices_crs, shell.triangles);
  EXPECT_TRUE(check.IsValidSolid());
  EXPECT_NEAR(check.volume_m3, 1.0, 1e-9);
  EXPECT_THROW(ReadCityJsonSolid(ValidDocument(), "r1"), Error);
  EXPECT_THROW(ReadCityJsonSolid(ValidDocument(), "nope"), Error);
}

}  // namespace
}  // namespace geolift::lift
