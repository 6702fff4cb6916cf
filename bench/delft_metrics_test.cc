// Hand-made CityJSON documents with known answers for the measures of bench/delft_metrics.h.
#include "bench/delft_metrics.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "core/error.h"

namespace geolift::bench {
namespace {

using nlohmann::json;

// Builds a CityJSON document; vertices with the same coordinates get the same index.
class DocBuilder {
 public:
  int V(double x, double y, double z) {
    const std::array<double, 3> key = {x, y, z};
    const auto it = index_.find(key);
    if (it != index_.end()) return it->second;
    const int index = static_cast<int>(vertices_.size());
    vertices_.push_back(key);
    index_[key] = index;
    return index;
  }

  // A square [x0, x0 + size] x [y0, y0 + size] at height z, counter-clockwise from above.
  json Square(double x0, double y0, double size, double z) {
    return json::array({json::array({json::array(
        {V(x0, y0, z), V(x0 + size, y0, z), V(x0 + size, y0 + size, z), V(x0, y0 + size, z)})})});
  }

  // The six faces of a box [x0, x1] x [y0, y1] from z0 up to top_z (one height per corner:
  // (x0, y0), (x1, y0), (x1, y1), (x0, y1)), outward: bottom, top, y0 side, x1 side, y1 side,
  // x0 side.
  json BoxFaces(double x0, double y0, double x1, double y1, double z0,
                std::array<double, 4> top_z) {
    const int b0 = V(x0, y0, z0), b1 = V(x1, y0, z0), b2 = V(x1, y1, z0), b3 = V(x0, y1, z0);
    const int t0 = V(x0, y0, top_z[0]), t1 = V(x1, y0, top_z[1]), t2 = V(x1, y1, top_z[2]),
              t3 = V(x0, y1, top_z[3]);
    auto face = [](std::initializer_list<int> ring) {
      return json::array({json(std::vector<int>(ring))});
    };
    return json::array({face({b0, b3, b2, b1}), face({t0, t1, t2, t3}), face({b0, b1, t1, t0}),
                        face({b1, b2, t2, t1}), face({b2, b3, t3, t2}), face({b3, b0, t0, t3})});
  }

  void Add(const std::string& id, const std::string& type, json geometry) {
    objects_[id] = {{"type", type}, {"geometry", json::array({std::move(geometry)})}};
  }

  json Build() const {
    json vertices = json::array();
    for (const auto& v : vertices_) vertices.push_back({v[0], v[1], v[2]});
    return {{"type", "CityJSON"},
            {"version", "1.0"},
            {"CityObjects", objects_},
            {"vertices", std::move(vertices)}};
  }

 private:
  std::vector<std::array<double, 3>> vertices_;
  std::map<std::array<double, 3>, int> index_;
  json objects_ = json::object();
};

json Solid(json faces) {
  return {{"type", "Solid"}, {"lod", 1}, {"boundaries", json::array({std::move(faces)})}};
}

json MultiSurface(json faces) {
  return {{"type", "MultiSurface"}, {"lod", 1}, {"boundaries", std::move(faces)}};
}

Metrics Measure(const DocBuilder& builder, const std::vector<LidarPoint>& points = {}) {
  return ComputeMetrics(ParseCityJson(builder.Build()), points);
}

// An n x n grid of points over [x0, x1] x [y0, y1] (cell centres), height from z_of(x, y).
template <typename ZOf>
std::vector<LidarPoint> GridPoints(double x0, double y0, double x1, double y1, int n, uint8_t cls,
                                   ZOf z_of) {
  std::vector<LidarPoint> points;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const double x = x0 + (x1 - x0) * (i + 0.5) / n;
      const double y = y0 + (y1 - y0) * (j + 0.5) / n;
      points.push_back({x, y, z_of(x, y), cls});
    }
  }
  return points;
}

TEST(DelftMetricsTest, ClosedBoxRoofErrorIsTheMedianDistanceToTheFlatRoof) {
  DocBuilder b;
  b.Add("box", "Building", Solid(b.BoxFaces(0, 0, 10, 10, 0, {10, 10, 10, 10})));
  std::vector<LidarPoint> points =
      GridPoints(0, 0, 10, 10, 5, 6, [](double, double) { return 10.3; });
  points.push_back({20, 20, 50, 6});  // outside the footprint
  points.push_back({5, 5, 0, 2});     // ground class: not a roof point
  const Metrics m = Measure(b, points);
  EXPECT_EQ(m.buildings.count, 1u);
  EXPECT_EQ(m.buildings.with_points, 1u);
  ASSERT_EQ(m.buildings.per_object.size(), 1u);
  EXPECT_EQ(m.buildings.per_object[0].point_count, 25u);
  EXPECT_NEAR(m.buildings.per_object[0].median_abs_error_m, 0.3, 1e-9);
  EXPECT_NEAR(m.buildings.per_object[0].median_signed_error_m, -0.3, 1e-9);
  EXPECT_NEAR(m.buildings.median_of_medians_m, 0.3, 1e-9);
  EXPECT_NEAR(m.buildings.mean_of_medians_m, 0.3, 1e-9);
  EXPECT_NEAR(m.buildings.overall_median_m, 0.3, 1e-9);
  EXPECT_EQ(m.solids, 1u);
  EXPECT_EQ(m.open_solids, 0u);
  EXPECT_EQ(m.misoriented_solids, 0u);
  EXPECT_EQ(m.negative_volume_solids, 0u);
  EXPECT_EQ(m.objects_per_type.at("Building"), 1u);
  EXPECT_EQ(m.vertex_count, 8u);
  EXPECT_EQ(m.face_count, 6u);
  // The building's bottom is the whole surface here: its 4 edges are on the outer boundary.
  EXPECT_EQ(m.boundary_edges, 4u);
  EXPECT_EQ(m.crack_edges, 0u);
}

TEST(DelftMetricsTest, BuildingsWithFewerThanTenPointsAreLeftOutOfTheAggregates) {
  DocBuilder b;
  b.Add("box", "Building", Solid(b.BoxFaces(0, 0, 10, 10, 0, {10, 10, 10, 10})));
  const Metrics m = Measure(b, GridPoints(0, 0, 10, 10, 3, 6, [](double, double) { return 11.0; }));
  EXPECT_EQ(m.buildings.per_object[0].point_count, 9u);
  EXPECT_NEAR(m.buildings.per_object[0].median_abs_error_m, 1.0, 1e-9);
  EXPECT_EQ(m.buildings.with_points, 0u);
  EXPECT_TRUE(std::isnan(m.buildings.median_of_medians_m));
  EXPECT_NEAR(m.buildings.overall_median_m, 1.0, 1e-9);
  EXPECT_EQ(MetricsToJson(m, false)["buildings"]["median_of_medians_m"], nullptr);
}

TEST(DelftMetricsTest, OpenBoxIsCountedOpen) {
  DocBuilder b;
  json faces = b.BoxFaces(0, 0, 10, 10, 0, {10, 10, 10, 10});
  faces.erase(3);  // the x1 wall
  b.Add("open", "Building", Solid(faces));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.solids, 1u);
  EXPECT_EQ(m.open_solids, 1u);
  EXPECT_EQ(m.misoriented_solids, 0u);
}

TEST(DelftMetricsTest, FlippedFaceIsCountedMisorientedButClosed) {
  DocBuilder b;
  json faces = b.BoxFaces(0, 0, 10, 10, 0, {10, 10, 10, 10});
  std::vector<int> ring = faces[2][0].get<std::vector<int>>();
  std::reverse(ring.begin(), ring.end());
  faces[2][0] = ring;
  b.Add("flipped", "Building", Solid(faces));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.open_solids, 0u);
  EXPECT_EQ(m.misoriented_solids, 1u);
}

TEST(DelftMetricsTest, InsideOutBoxHasANegativeVolumeAndIsConsistent) {
  DocBuilder b;
  json faces = b.BoxFaces(0, 0, 10, 10, 0, {10, 10, 10, 10});
  for (json& face : faces) {
    std::vector<int> ring = face[0].get<std::vector<int>>();
    std::reverse(ring.begin(), ring.end());
    face[0] = ring;
  }
  b.Add("inside-out", "Building", Solid(faces));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.open_solids, 0u);
  EXPECT_EQ(m.misoriented_solids, 0u);
  EXPECT_EQ(m.negative_volume_solids, 1u);
}

TEST(DelftMetricsTest, CompositeSolidMembersAreCheckedOneByOne) {
  DocBuilder b;
  json open = b.BoxFaces(10, 0, 20, 10, 0, {5, 5, 5, 5});
  open.erase(0);
  b.Add("composite", "Building",
        {{"type", "CompositeSolid"},
         {"lod", 1},
         {"boundaries", json::array({json::array({b.BoxFaces(0, 0, 10, 10, 0, {5, 5, 5, 5})}),
                                     json::array({open})})}});
  const Metrics m = Measure(b);
  EXPECT_EQ(m.solids, 2u);
  EXPECT_EQ(m.open_solids, 1u);
}

TEST(DelftMetricsTest, GroundSquaresSharingAnEdgeAtTheSameHeightHaveNoCrack) {
  DocBuilder b;
  b.Add("a", "LandUse", MultiSurface(b.Square(0, 0, 1, 0)));
  b.Add("b", "Road", MultiSurface(b.Square(1, 0, 1, 0)));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.boundary_edges, 6u);  // the outer boundary only, which does not count
  EXPECT_EQ(m.crack_edges, 0u);
  EXPECT_DOUBLE_EQ(m.crack_length_m, 0);
}

TEST(DelftMetricsTest, HeightJumpWithoutAWallIsACrackOnBothSides) {
  DocBuilder b;
  b.Add("low", "LandUse", MultiSurface(b.Square(0, 0, 1, 0)));
  b.Add("high", "PlantCover", MultiSurface(b.Square(1, 0, 1, 0.5)));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.boundary_edges, 8u);
  EXPECT_EQ(m.crack_edges, 2u);
  EXPECT_NEAR(m.crack_length_m, 2.0, 1e-9);  // 1 m long, counted on both sides
  EXPECT_EQ(m.crack_edges_height_mismatch, 2u);
  EXPECT_NEAR(m.crack_length_height_mismatch_m, 2.0, 1e-9);
  ASSERT_EQ(m.crack_pairs_by_types.count("LandUse/PlantCover"), 1u);
  const CrackPairStats& pair = m.crack_pairs_by_types.at("LandUse/PlantCover");
  EXPECT_EQ(pair.pairs, 1u);
  EXPECT_NEAR(pair.overlap_length_m, 1.0, 1e-9);
  EXPECT_NEAR(pair.median_dz_m, 0.5, 1e-9);
}

TEST(DelftMetricsTest, HeightJumpClosedByAVerticalWallHasNoCrack) {
  DocBuilder b;
  json high = b.Square(1, 0, 1, 0.5);
  high.push_back(json::array(
      {json::array({b.V(1, 0, 0), b.V(1, 1, 0), b.V(1, 1, 0.5), b.V(1, 0, 0.5)})}));  // the wall
  b.Add("low", "LandUse", MultiSurface(b.Square(0, 0, 1, 0)));
  b.Add("high", "PlantCover", MultiSurface(high));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.crack_edges, 0u);
  EXPECT_DOUBLE_EQ(m.crack_length_m, 0);
}

TEST(DelftMetricsTest, TJunctionIsACrackEvenAtTheSameHeight) {
  DocBuilder b;
  // A is 2 m wide above B and C, whose shared vertex (1, 0) is not a vertex of A.
  b.Add("a", "LandUse",
        MultiSurface(json::array({json::array(
            {json::array({b.V(0, 0, 0), b.V(2, 0, 0), b.V(2, 1, 0), b.V(0, 1, 0)})})})));
  b.Add("b", "Road", MultiSurface(b.Square(0, -1, 1, 0)));
  b.Add("c", "Road", MultiSurface(b.Square(1, -1, 1, 0)));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.crack_edges, 3u);                  // A's long edge and the top edges of B and C
  EXPECT_NEAR(m.crack_length_m, 4.0, 1e-9);      // 2 m on A's side, 1 + 1 m on the other
  EXPECT_EQ(m.crack_edges_height_mismatch, 0u);  // it closes in 3D, not topologically
}

TEST(DelftMetricsTest, VerticesWithinAMillimetreAreMerged) {
  DocBuilder b;
  b.Add("a", "LandUse", MultiSurface(b.Square(0, 0, 1, 0)));
  b.Add("b", "LandUse",
        MultiSurface(json::array({json::array(
            {json::array({b.V(1.0004, 0, 0), b.V(2, 0, 0), b.V(2, 1, 0), b.V(1, 1, 0.0003)})})})));
  EXPECT_EQ(Measure(b).crack_edges, 0u);
}

TEST(DelftMetricsTest, VerticesOneMillimetreApartStayDistinct) {
  DocBuilder b;
  b.Add("a", "LandUse", MultiSurface(b.Square(85000.121, 447000.5, 1, 0)));
  b.Add("b", "LandUse",
        MultiSurface(json::array({json::array(
            {json::array({b.V(85001.122, 447000.5, 0), b.V(85002.121, 447000.5, 0),
                          b.V(85002.121, 447001.5, 0), b.V(85001.122, 447001.5, 0)})})})));
  EXPECT_EQ(Measure(b).crack_edges, 2u);  // a 1 mm sliver between the squares
}

TEST(DelftMetricsTest, SmallHeightDifferenceIsACrackWithoutHeightMismatch) {
  DocBuilder b;
  b.Add("a", "LandUse", MultiSurface(b.Square(0, 0, 1, 0)));
  b.Add("b", "LandUse", MultiSurface(b.Square(1, 0, 1, 0.005)));
  const Metrics m = Measure(b);
  EXPECT_EQ(m.crack_edges, 2u);
  EXPECT_EQ(m.crack_edges_height_mismatch, 0u);
}

TEST(DelftMetricsTest, BuildingBottomIsPartOfTheWatertightSurface) {
  for (const double ground_z : {0.0, 0.5}) {
    DocBuilder b;
    b.Add("house", "Building", Solid(b.BoxFaces(0, 0, 1, 1, 0, {3, 3, 3, 3})));
    b.Add("garden", "LandUse", MultiSurface(b.Square(1, 0, 1, ground_z)));
    const Metrics m = Measure(b);
    EXPECT_EQ(m.crack_surface_faces, 2u);
    EXPECT_EQ(m.crack_edges, ground_z == 0 ? 0u : 2u) << ground_z;
  }
}

TEST(DelftMetricsTest, BridgesAndGenericObjectsAreNotGround) {
  DocBuilder b;
  b.Add("ground", "LandUse", MultiSurface(b.Square(0, 0, 2, 0)));
  b.Add("bridge", "Bridge", MultiSurface(b.Square(0.5, 0, 1, 3)));
  b.Add("wall", "GenericCityObject", MultiSurface(b.Square(0.2, 0, 1, 1)));
  const Metrics m = Measure(b, GridPoints(0, 0, 2, 2, 4, 2, [](double, double) { return 0.1; }));
  EXPECT_EQ(m.ground.count, 1u);
  EXPECT_EQ(m.ground.matched_points, 16u);
  EXPECT_EQ(m.crack_surface_faces, 1u);
  EXPECT_EQ(m.crack_edges, 0u);
  EXPECT_EQ(m.objects_per_type.at("Bridge"), 1u);
}

TEST(DelftMetricsTest, GroundErrorIsInterpolatedOnTheTriangleUnderThePoint) {
  DocBuilder b;
  // z = 0.5 x over [0, 4] x [0, 4], as two triangles; and a flat square at z = 1 beside it.
  b.Add("slope", "LandUse",
        MultiSurface(
            json::array({json::array({json::array({b.V(0, 0, 0), b.V(4, 0, 2), b.V(4, 4, 2)})}),
                         json::array({json::array({b.V(0, 0, 0), b.V(4, 4, 2), b.V(0, 4, 0)})})})));
  b.Add("flat", "WaterBody", MultiSurface(b.Square(4, 0, 4, 1)));
  std::vector<LidarPoint> points =
      GridPoints(0, 0, 4, 4, 4, 2, [](double x, double) { return 0.5 * x - 0.2; });
  for (LidarPoint p : GridPoints(4, 0, 8, 4, 2, 9, [](double, double) { return 0.0; })) {
    points.push_back(p);  // 4 water points 1 m under the flat square
  }
  points.push_back({1, 1, 100, 6});  // a building point: ignored
  const Metrics m = Measure(b, points);
  EXPECT_EQ(m.ground.count, 2u);
  EXPECT_EQ(m.ground.with_points, 1u);
  ASSERT_EQ(m.ground.per_object.size(), 2u);
  EXPECT_EQ(m.ground.per_object[0].id == "slope" ? m.ground.per_object[0].point_count
                                                 : m.ground.per_object[1].point_count,
            16u);
  EXPECT_NEAR(m.ground.median_of_medians_m, 0.2, 1e-9);
  EXPECT_NEAR(m.ground.mean_of_medians_m, 0.2, 1e-9);
  EXPECT_NEAR(m.ground.overall_median_m, 0.2, 1e-9);  // 16 at 0.2, 4 at 1.0
  EXPECT_NEAR(m.ground.overall_signed_median_m, 0.2, 1e-9);
  EXPECT_EQ(m.ground.matched_points, 20u);
}

TEST(DelftMetricsTest, CityJson2WithTransformSemanticsAndSeveralLods) {
  // Vertices in millimetres around (85000, 447000); a box at LoD 1.2 (roof 10 m) and a shed roof
  // at LoD 2.2 (z = 6 + 0.4 x), which must be the one measured.
  const double tx = 85000, ty = 447000;
  std::vector<std::array<int64_t, 3>> ints;
  auto v = [&](double x, double y, double z) {
    ints.push_back({std::llround(x * 1000), std::llround(y * 1000), std::llround(z * 1000)});
    return static_cast<int>(ints.size() - 1);
  };
  auto box = [&](std::array<double, 4> top_z) {
    const int b0 = v(0, 0, 0), b1 = v(10, 0, 0), b2 = v(10, 10, 0), b3 = v(0, 10, 0);
    const int t0 = v(0, 0, top_z[0]), t1 = v(10, 0, top_z[1]), t2 = v(10, 10, top_z[2]),
              t3 = v(0, 10, top_z[3]);
    return json::array(
        {json::array({json::array({b0, b3, b2, b1})}), json::array({json::array({t0, t1, t2, t3})}),
         json::array({json::array({b0, b1, t1, t0})}), json::array({json::array({b1, b2, t2, t1})}),
         json::array({json::array({b2, b3, t3, t2})}),
         json::array({json::array({b3, b0, t0, t3})})});
  };
  const json semantics = {{"surfaces", json::array({{{"type", "GroundSurface"}},
                                                    {{"type", "RoofSurface"}},
                                                    {{"type", "WallSurface"}}})},
                          {"values", json::array({json::array({0, 1, 2, 2, 2, 2})})}};
  json lod12 = {{"type", "Solid"},
                {"lod", "1.2"},
                {"boundaries", json::array({box({10, 10, 10, 10})})},
                {"semantics", semantics}};
  json lod22 = {{"type", "Solid"},
                {"lod", "2.2"},
                {"boundaries", json::array({box({6, 10, 10, 6})})},
                {"semantics", semantics}};
  json vertices = json::array();
  for (const auto& i : ints) vertices.push_back({i[0], i[1], i[2]});
  const json doc = {{"type", "CityJSON"},
                    {"version", "2.0"},
                    {"transform", {{"scale", {0.001, 0.001, 0.001}}, {"translate", {tx, ty, 0.0}}}},
                    {"CityObjects",
                     {{"house", {{"type", "Building"}, {"geometry", json::array({lod12, lod22})}}},
                      {"empty", {{"type", "Building"}}}}},
                    {"vertices", vertices}};
  const CityModel model = ParseCityJson(doc);
  ASSERT_EQ(model.objects.size(), 2u);
  EXPECT_TRUE(model.has_transform);
  const Metrics m =
      ComputeMetrics(model, GridPoints(tx, ty, tx + 10, ty + 10, 6, 6,
                                       [&](double x, double) { return 6 + 0.4 * (x - tx) + 0.5; }));
  EXPECT_EQ(m.objects_per_type.at("Building"), 2u);
  EXPECT_EQ(m.buildings.count, 1u);
  EXPECT_EQ(m.buildings.matched_points, 36u);
  EXPECT_NEAR(m.buildings.median_of_medians_m, 0.5, 1e-6);
  EXPECT_NEAR(m.buildings.overall_signed_median_m, -0.5, 1e-6);
  EXPECT_EQ(m.roof_fallback_points, 0u);
  EXPECT_EQ(m.solids, 1u);
  EXPECT_EQ(m.open_solids, 0u);
  EXPECT_EQ(m.misoriented_solids, 0u);
  EXPECT_EQ(m.negative_volume_solids, 0u);
  EXPECT_EQ(m.face_count, 6u);
}

TEST(DelftMetricsTest, BuildingWithoutSolidIsMeasuredButNotCheckedForClosure) {
  DocBuilder b;
  json faces = b.BoxFaces(0, 0, 10, 10, 0, {4, 4, 4, 4});
  b.Add("shell", "BuildingPart", {{"type", "CompositeSurface"}, {"lod", 1}, {"boundaries", faces}});
  const Metrics m = Measure(b, GridPoints(0, 0, 10, 10, 4, 6, [](double, double) { return 4.25; }));
  EXPECT_EQ(m.solids, 0u);
  EXPECT_EQ(m.non_solid_buildings, 1u);
  EXPECT_NEAR(m.buildings.median_of_medians_m, 0.25, 1e-9);
}

TEST(DelftMetricsTest, BadVertexIndexIsAnError) {
  DocBuilder b;
  b.Add("a", "LandUse", MultiSurface(json::array({json::array({json::array({0, 1, 7})})})));
  EXPECT_THROW(ParseCityJson(b.Build()), geolift::Error);
}

TEST(DelftMetricsTest, JsonReportHasTheStableKeys) {
  DocBuilder b;
  b.Add("a", "LandUse", MultiSurface(b.Square(0, 0, 1, 0)));
  const json j = MetricsToJson(Measure(b), true);
  for (const char* key : {"open_solids", "misoriented_solids", "negative_volume_solids",
                          "crack_edges", "crack_length_m", "objects_per_type"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  for (const char* group : {"buildings", "ground"}) {
    for (const char* key : {"count", "with_points", "median_of_medians_m", "mean_of_medians_m"}) {
      EXPECT_TRUE(j[group].contains(key)) << group << "." << key;
    }
  }
  EXPECT_TRUE(j["ground"].contains("overall_median_m"));
  EXPECT_EQ(j["objects_per_type"]["LandUse"], 1);
  EXPECT_EQ(j["ground"]["per_object"].size(), 1u);
}

}  // namespace
}  // namespace geolift::bench
