// Overlaps resolved before lifting, on hand-built maps with exact answers: a lawn under a
// building, a path across a lawn, a gap and a sliver at the tolerance, a lawn covered whole, a
// bridge left alone, ties broken by layer, a priority of one's own; then through the whole lift:
// one surface at each place, a crack-free sheet and closed solids.
#include "lift/overlay.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "lift/partition.h"

namespace geolift::lift {
namespace {

PolygonRings Rect(double x0, double y0, double x1, double y1) {
  return {{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}};
}

LiftFeature Feature(int64_t id, const std::string& label, std::vector<PolygonRings> parts,
                    const std::string& layer = "map") {
  LiftFeature f;
  f.id = id;
  f.source_id = std::to_string(id);
  f.layer = layer;
  f.label = label;
  f.parts = std::move(parts);
  return f;
}

// Area of parts (exterior minus holes, whatever the orientation).
double Area(const std::vector<PolygonRings>& parts) {
  double a = 0;
  for (const PolygonRings& part : parts) {
    for (size_t k = 0; k < part.size(); ++k) a += (k == 0 ? 1 : -1) * std::abs(SignedArea(part[k]));
  }
  return a;
}

bool Inside(const std::vector<PolygonRings>& parts, const Eigen::Vector2d& p) {
  bool in = false;
  for (const PolygonRings& part : parts) {
    for (const Ring& ring : part) {
      for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
        if ((ring[i].y() > p.y()) != (ring[j].y() > p.y()) &&
            p.x() <
                (ring[j].x() - ring[i].x()) * (p.y() - ring[i].y()) / (ring[j].y() - ring[i].y()) +
                    ring[i].x())
          in = !in;
      }
    }
  }
  return in;
}

struct Map {
  std::vector<LiftFeature> features;
  Rules rules = DefaultRules();
  std::vector<const Rule*> RuleOf() const {
    std::vector<const Rule*> out;
    for (const LiftFeature& f : features) out.push_back(rules.Find(f.label, f.layer, {}));
    return out;
  }
  OverlayResult Resolve() const { return ResolveOverlaps(features, RuleOf(), rules); }
};

TEST(Overlay, ALawnUnderABuildingLosesTheFootprint) {
  Map m;
  m.features = {Feature(1, "plants", {Rect(0, 0, 20, 20)}),
                Feature(2, "building", {Rect(5, 5, 10, 12)})};
  const OverlayResult r = m.Resolve();
  ASSERT_TRUE(r.parts[0].has_value());
  EXPECT_FALSE(r.parts[1].has_value()) << "the building keeps its footprint";
  EXPECT_NEAR(Area(*r.parts[0]), 400 - 35, 1e-9);
  ASSERT_EQ(r.parts[0]->size(), 1u);
  EXPECT_EQ((*r.parts[0])[0].size(), 2u) << "the footprint becomes a hole of the lawn";
  EXPECT_FALSE(Inside(*r.parts[0], {7, 8}));
  EXPECT_TRUE(Inside(*r.parts[0], {2, 2}));
  EXPECT_EQ(r.report.features_cut, 1);
  EXPECT_EQ(r.report.features_covered, 0);
  EXPECT_NEAR(r.report.area_lost_m2.at("terrain"), 35, 1e-9);
  EXPECT_FALSE(r.report.area_lost_m2.count("buildings"));
}

TEST(Overlay, APathAcrossALawnKeepsItsAreaAndTheLawnIsSplit) {
  Map m;
  m.features = {Feature(1, "plants", {Rect(0, 0, 20, 10)}),
                Feature(2, "pavement", {Rect(8, -2, 10, 12)})};
  const OverlayResult r = m.Resolve();
  ASSERT_TRUE(r.parts[0].has_value());
  EXPECT_FALSE(r.parts[1].has_value());
  EXPECT_EQ(r.parts[0]->size(), 2u) << "the lawn on either side of the path";
  EXPECT_NEAR(Area(*r.parts[0]), 200 - 20, 1e-9);
  EXPECT_NEAR(r.report.area_lost_m2.at("terrain"), 20, 1e-9);
}

TEST(Overlay, GapsAndSliversNarrowerThanTheToleranceClose) {
  Map m;  // tolerance 0.05 m
  m.features = {Feature(1, "building", {Rect(0, 0, 10, 10)}),
                // 2 cm short of the building's east wall: snapped onto it.
                Feature(2, "plants", {Rect(10.02, 0, 20, 10)}),
                // 3 cm into its north wall: cut back to it.
                Feature(3, "pavement", {Rect(0, 9.97, 10, 15)}),
                // 20 cm short of its west wall: a real gap, left alone.
                Feature(4, "plants", {Rect(-10, 0, -0.2, 10)})};
  const OverlayResult r = m.Resolve();
  ASSERT_TRUE(r.parts[1].has_value());
  EXPECT_NEAR(Area(*r.parts[1]), 100, 1e-9) << "the lawn now reaches the wall";
  EXPECT_NEAR(r.report.area_gained_m2.at("terrain"), 0.2, 1e-9);
  ASSERT_TRUE(r.parts[2].has_value());
  EXPECT_NEAR(Area(*r.parts[2]), 50, 1e-9);
  EXPECT_NEAR(r.report.area_lost_m2.at("pavement"), 0.3, 1e-9);
  EXPECT_FALSE(r.parts[3].has_value()) << "20 cm is wider than the tolerance";
  // Every vertex of the snapped lawn's west side lies on the wall.
  for (const Eigen::Vector2d& p : (*r.parts[1])[0][0]) {
    if (p.x() < 15) {
      EXPECT_DOUBLE_EQ(p.x(), 10.0);
    }
  }
}

TEST(Overlay, ASliverLeftOverIsDroppedAndACoveredLawnIsLiftedNowhere) {
  Map m;
  m.features = {Feature(1, "building", {Rect(0, 0, 10, 10)}),
                // Only a 1 cm strip of it pokes out past the building: dropped with the rest.
                Feature(2, "plants", {Rect(1, 1, 10.01, 9)}),
                // Under the building whole.
                Feature(3, "plants", {Rect(2, 2, 4, 4)})};
  const OverlayResult r = m.Resolve();
  ASSERT_TRUE(r.parts[1].has_value());
  EXPECT_TRUE(r.parts[1]->empty());
  ASSERT_TRUE(r.parts[2].has_value());
  EXPECT_TRUE(r.parts[2]->empty());
  EXPECT_EQ(r.report.features_covered, 2);
  EXPECT_NEAR(r.report.area_lost_m2.at("terrain"), 9.01 * 8 + 4, 1e-9);
}

TEST(Overlay, BridgesAreLeftAsTheyAre) {
  Map m;
  m.features = {Feature(1, "water", {Rect(0, 0, 20, 10)}),
                Feature(2, "pavement", {Rect(8, -2, 12, 12)})};
  m.features[1].attributes = {{"relatievehoogteligging", "1"}};
  std::vector<const Rule*> rule_of = {
      m.rules.Find("water", "map", {}),
      m.rules.Find("pavement", "map", {{"relatievehoogteligging", "1"}})};
  ASSERT_EQ(rule_of[1]->name, "elevated");
  const OverlayResult r = ResolveOverlaps(m.features, rule_of, m.rules);
  EXPECT_FALSE(r.parts[0].has_value()) << "the water runs on under the bridge";
  EXPECT_FALSE(r.parts[1].has_value());
  EXPECT_EQ(r.report.features_cut, 0);
}

TEST(Overlay, TiesGoToTheLayerIngestedFirstThenTheLowerId) {
  Map m;
  m.features = {Feature(1, "plants", {Rect(0, 0, 10, 10)}, "parks"),
                Feature(2, "plants", {Rect(5, 0, 15, 10)}, "lawns"),
                Feature(3, "plants", {Rect(12, 0, 20, 10)}, "parks")};
  const OverlayResult r = m.Resolve();
  EXPECT_FALSE(r.parts[0].has_value());
  EXPECT_FALSE(r.parts[2].has_value()) << "parks came first, so both parks polygons win";
  ASSERT_TRUE(r.parts[1].has_value());
  EXPECT_NEAR(Area(*r.parts[1]), 100 - 50 - 30, 1e-9);
}

TEST(Overlay, NeighboursThatShareAnEdgeAreNotTouched) {
  Map m;
  m.features = {Feature(1, "building", {Rect(0, 0, 10, 10)}),
                Feature(2, "plants", {{{{10, 0}, {20, 0}, {20, 10}, {10, 10}, {10, 5}}}}),
                Feature(3, "pavement", {Rect(0, 10, 20, 14)})};
  const OverlayResult r = m.Resolve();
  for (size_t i = 0; i < 3; ++i) EXPECT_FALSE(r.parts[i].has_value()) << i;
  EXPECT_EQ(r.report.features_cut, 0);
}

TEST(Overlay, APriorityOfTheRulesOwn) {
  Rules rules = ParseRules(R"(
overlaps: {priority: [plants, pavement], tolerance_m: 0.01}
rules:
  - {name: g, match: {}, lift: ground, height: [{default_m: 0}]}
)",
                           "own rules");
  EXPECT_EQ(OverlapRank(rules, "plants"), 0);
  EXPECT_EQ(OverlapRank(rules, "building"), 2) << "not listed: after those listed";
  std::vector<LiftFeature> features = {Feature(1, "pavement", {Rect(0, 0, 10, 10)}),
                                       Feature(2, "plants", {Rect(5, 0, 15, 10)})};
  std::vector<const Rule*> rule_of = {&rules.rules[0], &rules.rules[0]};
  const OverlayResult r = ResolveOverlaps(features, rule_of, rules);
  ASSERT_TRUE(r.parts[0].has_value());
  EXPECT_NEAR(Area(*r.parts[0]), 50, 1e-9);
  EXPECT_FALSE(r.parts[1].has_value());

  rules.resolve_overlaps = false;
  EXPECT_FALSE(ResolveOverlaps(features, rule_of, rules).parts[0].has_value());
}

TEST(Overlay, BadPrioritiesAreRefusedWithTheLine) {
  try {
    ParseRules("overlaps: {priority: [plants, plants]}\nrules: []\n", "r.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("r.yaml:1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ParseRules("overlaps: {tolerance_m: -1}\nrules: []\n", "r.yaml"), Error);
  EXPECT_THROW(ParseRules("overlaps: {order: [a]}\nrules: []\n", "r.yaml"), Error);
}

// Through the lift: a lawn under two buildings and a path across it. No ground triangle lies
// inside a footprint or under the path, the ground sheet has no crack and the solids are closed;
// the lawn stands at its ground points' height, whatever the facade points above it.
TEST(Overlay, TheLiftPutsOneSurfaceAtEachPlace) {
  LiftInput input;
  input.features = {Feature(1, "plants", {Rect(0, 0, 40, 30)}),
                    Feature(2, "building", {Rect(5, 5, 15, 15)}),
                    Feature(3, "building", {Rect(20, 8, 30, 20)}),
                    Feature(4, "pavement", {Rect(-2, 22, 42, 25)})};
  input.features[1].height_m = 12;
  input.features[2].height_m = 20;
  // Ground points (class 2) at 1 m all over, and facade points (class 6) up the walls.
  for (double x = 0.5; x < 40; x += 1) {
    for (double y = 0.5; y < 30; y += 1) {
      input.points.xyz.emplace_back(x, y, 1.0);
      input.points.classification.push_back(2);
    }
  }
  for (double z = 1; z < 20; z += 0.5) {
    for (double x = 20; x <= 30; x += 0.5) {
      input.points.xyz.emplace_back(x, 8, z);
      input.points.classification.push_back(6);
    }
  }
  LiftReport report;
  const LiftedModel model = Lift(input, DefaultRules(), report);
  EXPECT_EQ(report.overlaps.features_cut, 1);
  EXPECT_NEAR(report.overlaps.area_lost_m2.at("terrain"), 100 + 120 + 40 * 3, 1e-6);
  EXPECT_EQ(report.crack_edges, 0);
  EXPECT_EQ(report.closed_solids, 2);
  auto centroid_inside = [](const FeatureMesh& m, const std::array<int, 3>& t,
                            const std::vector<PolygonRings>& parts) {
    const Eigen::Vector3d c = (m.vertices[t[0]] + m.vertices[t[1]] + m.vertices[t[2]]) / 3;
    return Inside(parts, c.head<2>());
  };
  for (const FeatureMesh& m : model.meshes) {
    if (m.feature_id != 1) continue;
    for (size_t k = 0; k < m.triangles.size(); ++k) {
      if (m.kinds[k] != SurfaceKind::kGround) continue;
      for (size_t other = 1; other < input.features.size(); ++other)
        EXPECT_FALSE(centroid_inside(m, m.triangles[k], input.features[other].parts))
            << "a lawn triangle under feature " << input.features[other].id;
      for (int v : m.triangles[k]) EXPECT_NEAR(m.vertices[v].z(), 1.0, 1e-9);
    }
  }
}

}  // namespace
}  // namespace geolift::lift
