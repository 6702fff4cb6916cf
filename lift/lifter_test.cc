// The lifter on hand-built maps with exact answers: building solids (closed, outward, right
// volume), heights from attributes and points, stitching, walls at jumps, T-junctions, ramps, TINs,
// overrides.
#include "lift/lifter.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <map>
#include <random>
#include <set>

#include "core/error.h"

namespace geolift::lift {
namespace {

PolygonRings Rect(double x0, double y0, double x1, double y1) {
  return {{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}};
}

LiftFeature Feature(int64_t id, const std::string& label, std::vector<PolygonRings> parts,
                    nlohmann::json attrs = nlohmann::json::object()) {
  LiftFeature f;
  f.id = id;
  f.source_id = std::to_string(id);
  f.layer = "test";
  f.label = label;
  f.parts = std::move(parts);
  f.attributes = std::move(attrs);
  return f;
}

// Rules with one building rule and flat ground.
Rules SimpleRules(const std::string& ground_surface = "flat", double threshold = 0.5) {
  return ParseRules(fmt::format(R"(
stitch_threshold_m: {}
rules:
  - name: buildings
    match: {{labels: [building]}}
    lift: building
    roof:
      - height_field: {{}}
      - points: {{cloud: classified, classes: [6], percentile: 50, min_points: 5}}
      - default_m: 10
    base:
      - points: {{cloud: classified, classes: [2], percentile: 10, buffer_m: 3, min_points: 3}}
  - name: ground
    match: {{labels: [pavement, plants]}}
    lift: ground
    surface: {}
    height:
      - points: {{cloud: classified, classes: [2], percentile: 50, min_points: 3}}
      - attribute: z
      - default_m: 0
)",
                                threshold, ground_surface),
                    "test rules");
}

double MeshVolume(const FeatureMesh& m) {
  double v6 = 0;
  for (const auto& t : m.triangles)
    v6 += m.vertices[t[0]].dot(m.vertices[t[1]].cross(m.vertices[t[2]]));
  return v6 / 6;
}

const FeatureMesh& MeshOf(const LiftedModel& model, int64_t id) {
  for (const auto& m : model.meshes) {
    if (m.feature_id == id) return m;
  }
  throw std::runtime_error("no mesh for feature " + std::to_string(id));
}

void AddPoints(PointCloud& cloud, double x0, double y0, double x1, double y1, double step,
               int16_t cls, const std::function<double(double, double)>& z) {
  for (double x = x0 + step / 2; x < x1; x += step) {
    for (double y = y0 + step / 2; y < y1; y += step) {
      cloud.xyz.emplace_back(x, y, z(x, y));
      cloud.classification.push_back(cls);
    }
  }
}

// Counts the edges of the ground sheet (every non-solid triangle plus building floors) that only
// one triangle uses and that lie inside the map (not on its outer boundary): an independent crack
// count.
int OpenInnerEdges(const LiftedModel& model, double x0, double y0, double x1, double y1) {
  std::map<std::array<int64_t, 3>, int> ids;
  auto id = [&](const Eigen::Vector3d& p) {
    return ids
        .emplace(std::array<int64_t, 3>{std::llround(p.x() * 1e6), std::llround(p.y() * 1e6),
                                        std::llround(p.z() * 1e6)},
                 static_cast<int>(ids.size()))
        .first->second;
  };
  std::map<std::pair<int, int>, int> use;
  std::map<int, Eigen::Vector3d> pos;
  for (const auto& m : model.meshes) {
    for (size_t t = 0; t < m.triangles.size(); ++t) {
      if (m.solid && m.kinds[t] != SurfaceKind::kFloor) continue;
      int v[3];
      for (int c = 0; c < 3; ++c) {
        v[c] = id(m.vertices[m.triangles[t][c]]);
        pos[v[c]] = m.vertices[m.triangles[t][c]];
      }
      for (int c = 0; c < 3; ++c)
        ++use[{std::min(v[c], v[(c + 1) % 3]), std::max(v[c], v[(c + 1) % 3])}];
    }
  }
  int open = 0;
  for (const auto& [e, n] : use) {
    if (n != 1) continue;
    const Eigen::Vector2d a = pos[e.first].head<2>(), b = pos[e.second].head<2>();
    auto on_outer = [&](const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
      return (std::abs(p.x() - x0) < 1e-9 && std::abs(q.x() - x0) < 1e-9) ||
             (std::abs(p.x() - x1) < 1e-9 && std::abs(q.x() - x1) < 1e-9) ||
             (std::abs(p.y() - y0) < 1e-9 && std::abs(q.y() - y0) < 1e-9) ||
             (std::abs(p.y() - y1) < 1e-9 && std::abs(q.y() - y1) < 1e-9);
    };
    if (!on_outer(a, b)) ++open;
  }
  return open;
}

TEST(Lifter, TheShellCheckRejectsEveryWayOfNotBeingAClosedOutwardShell) {
  // A unit cube, outward: 8 corners (bit 0 x, bit 1 y, bit 2 z), two triangles per side.
  std::vector<Eigen::Vector3d> v;
  for (int i = 0; i < 8; ++i) v.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  const std::vector<std::array<int, 3>> cube = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6},
                                                {0, 1, 5}, {0, 5, 4}, {2, 6, 7}, {2, 7, 3},
                                                {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
  ASSERT_TRUE(IsClosedOutwardShell(v, cube));
  // The same corners indexed twice (a mesh that does not share its vertices) is still closed.
  std::vector<Eigen::Vector3d> split;
  std::vector<std::array<int, 3>> split_tris;
  for (const auto& t : cube) {
    split_tris.push_back({0, 1, 2});
    for (int c = 0; c < 3; ++c) {
      split.push_back(v[t[c]] + Eigen::Vector3d(1e-8, 0, 0));  // below the micrometre
      split_tris.back()[c] = static_cast<int>(split.size()) - 1;
    }
  }
  EXPECT_TRUE(IsClosedOutwardShell(split, split_tris));
  auto without = [&](size_t i) {
    auto t = cube;
    t.erase(t.begin() + static_cast<std::ptrdiff_t>(i));
    return t;
  };
  for (size_t i = 0; i < cube.size(); ++i)
    EXPECT_FALSE(IsClosedOutwardShell(v, without(i))) << "a hole where triangle " << i << " was";
  auto flipped = cube;
  std::swap(flipped[5][1], flipped[5][2]);
  EXPECT_FALSE(IsClosedOutwardShell(v, flipped)) << "one triangle against the others";
  auto inward = cube;
  for (auto& t : inward) std::swap(t[1], t[2]);
  EXPECT_FALSE(IsClosedOutwardShell(v, inward)) << "closed, but facing in: negative volume";
  auto twice = cube;
  twice.push_back(cube[0]);
  EXPECT_FALSE(IsClosedOutwardShell(v, twice)) << "a triangle repeated";
  auto degenerate = cube;
  degenerate.push_back({0, 1, 1});
  EXPECT_FALSE(IsClosedOutwardShell(v, degenerate)) << "a triangle with two equal corners";
  EXPECT_FALSE(IsClosedOutwardShell(v, {}));
}

// Two ground squares side by side: a crack where they meet at different heights (two boundary
// edges with one plan view), none where they meet at one height; a building whose floor lies in
// the sheet, and one whose shell lacks a triangle.
TEST(Lifter, TheModelCheckFindsCracksAndOpenSolids) {
  auto square = [](int64_t id, double x0, double z) {
    FeatureMesh m;
    m.feature_id = id;
    m.vertices = {{x0, 0, z}, {x0 + 1, 0, z}, {x0 + 1, 1, z}, {x0, 1, z}};
    m.triangles = {{0, 1, 2}, {0, 2, 3}};
    m.kinds = {SurfaceKind::kGround, SurfaceKind::kGround};
    return m;
  };
  LiftedModel model;
  model.meshes = {square(1, 0, 0), square(2, 1, 0)};
  const std::vector<int64_t> sheet = {1, 2};
  LiftReport flush = CheckModel(model, sheet);
  EXPECT_EQ(flush.crack_edges, 0);
  EXPECT_EQ(flush.triangles, 4);
  model.meshes[1] = square(2, 1, 0.5);
  EXPECT_EQ(CheckModel(model, sheet).crack_edges, 2);
  EXPECT_EQ(CheckModel(model, {1}).crack_edges, 0) << "only the sheet's meshes count";
  model.meshes[1] = square(2, 1, 0);

  // A 1 m cube on the far side of the second square: its floor's edge meets that square's edge.
  FeatureMesh cube;
  cube.feature_id = 3;
  cube.solid = true;
  for (int i = 0; i < 8; ++i) cube.vertices.emplace_back(2 + (i & 1), (i >> 1) & 1, (i >> 2) & 1);
  cube.triangles = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                    {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
  cube.kinds.assign(12, SurfaceKind::kWall);
  cube.kinds[0] = cube.kinds[1] = SurfaceKind::kFloor;
  model.meshes.push_back(cube);
  LiftReport with_cube = CheckModel(model, {1, 2, 3});
  EXPECT_EQ(with_cube.buildings, 1);
  EXPECT_EQ(with_cube.closed_solids, 1);
  EXPECT_EQ(with_cube.crack_edges, 0) << "the floor shares the square's edge";
  model.meshes.back().vertices[0].z() = -0.25;  // the floor's corner off the ground: a gap
  model.meshes.back().vertices[2].z() = -0.25;
  EXPECT_EQ(CheckModel(model, {1, 2, 3}).crack_edges, 2);
  model.meshes.back().triangles.pop_back();
  model.meshes.back().kinds.pop_back();
  LiftReport open = CheckModel(model, {1, 2});
  EXPECT_EQ(open.open_solids, 1);
  EXPECT_EQ(open.closed_solids, 0);
  ASSERT_EQ(open.problems.size(), 1u);
  EXPECT_NE(open.problems[0].find("feature 3"), std::string::npos) << open.problems[0];
}

TEST(Lifter, BuildingFromItsHeightFieldIsAClosedPrism) {
  LiftInput in;
  in.features.push_back(Feature(1, "building", {Rect(0, 0, 10, 8)}));
  in.features[0].height_m = 12.5;
  LiftReport report;
  const LiftedModel model = Lift(in, SimpleRules(), report);
  const FeatureMesh& m = MeshOf(model, 1);
  EXPECT_TRUE(m.solid);
  EXPECT_TRUE(IsClosedOutwardShell(m.vertices, m.triangles));
  EXPECT_NEAR(MeshVolume(m), 10 * 8 * 12.5, 1e-9);
  EXPECT_EQ(m.height_source, "height field");
  EXPECT_DOUBLE_EQ(*m.roof_height_m, 12.5);
  EXPECT_EQ(report.closed_solids, 1);
  EXPECT_EQ(report.open_solids, 0);
  int roof = 0, walls = 0, floor = 0;
  for (SurfaceKind k : m.kinds) {
    roof += k == SurfaceKind::kRoof;
    walls += k == SurfaceKind::kWall;
    floor += k == SurfaceKind::kFloor;
  }
  EXPECT_EQ(roof, 2);
  EXPECT_EQ(floor, 2);
  EXPECT_EQ(walls, 8);
}

TEST(Lifter, CourtyardAndLShapeStayClosedWithTheirHoles) {
  LiftInput in;
  // An L: 20 x 20 minus the 10 x 10 top-right quarter, and a 30 x 30 block with a 10 x 10
  // courtyard.
  in.features.push_back(
      Feature(1, "building", {{{{0, 0}, {20, 0}, {20, 10}, {10, 10}, {10, 20}, {0, 20}}}}));
  PolygonRings court = Rect(40, 0, 70, 30);
  court.push_back({{50, 10}, {50, 20}, {60, 20}, {60, 10}});
  in.features.push_back(Feature(2, "building", {court}));
  for (auto& f : in.features) f.height_m = 9.0;
  LiftReport report;
  const LiftedModel model = Lift(in, SimpleRules(), report);
  EXPECT_NEAR(MeshVolume(MeshOf(model, 1)), 300 * 9.0, 1e-9);
  EXPECT_NEAR(MeshVolume(MeshOf(model, 2)), 800 * 9.0, 1e-9) << "the courtyard is left out";
  EXPECT_EQ(report.closed_solids, 2);
}

TEST(Lifter, RoofAndBaseFromLidarPoints) {
  LiftInput in;
  in.features.push_back(Feature(1, "building", {Rect(0, 0, 10, 10)}));
  // Roof points at 15.3 (class 6) with a few chimney outliers; ground (class 2) around at 0.2.
  AddPoints(in.points, 0, 0, 10, 10, 0.5, 6,
            [](double x, double y) { return (x < 1 && y < 1) ? 18.0 : 15.3; });
  AddPoints(in.points, -3, -3, 13, 13, 0.5, 2, [](double, double) { return 0.2; });
  LiftReport report;
  const LiftedModel model = Lift(in, SimpleRules(), report);
  const FeatureMesh& m = MeshOf(model, 1);
  EXPECT_NEAR(*m.roof_height_m, 15.3, 1e-9) << "the median ignores the chimney";
  EXPECT_NEAR(*m.base_height_m, 0.2, 1e-9);
  EXPECT_EQ(m.height_source, "points p50");
  EXPECT_EQ(*m.height_points, 400);
  EXPECT_NEAR(MeshVolume(m), 100 * 15.1, 1e-9);
}

TEST(Lifter, SmallJumpsAreStitchedLargeOnesGetWalls) {
  for (double jump : {0.3, 2.0}) {
    LiftInput in;
    in.features.push_back(Feature(1, "pavement", {Rect(0, 0, 10, 10)}, {{"z", 0.0}}));
    in.features.push_back(Feature(2, "plants", {Rect(10, 0, 20, 10)}, {{"z", jump}}));
    LiftReport report;
    const LiftedModel model = Lift(in, SimpleRules(), report);
    EXPECT_EQ(report.crack_edges, 0) << jump;
    EXPECT_EQ(OpenInnerEdges(model, 0, 0, 20, 10), 0)
        << "jump " << jump << ": the sheet is watertight";
    if (jump < 0.5) {
      EXPECT_EQ(report.walls, 0);
      // Shared vertices take one height: the mean.
      for (const auto& m : model.meshes) {
        for (const auto& v : m.vertices) {
          if (std::abs(v.x() - 10) < 1e-9) {
            EXPECT_NEAR(v.z(), jump / 2, 1e-12);
          }
        }
      }
    } else {
      EXPECT_EQ(report.walls, 2) << "one quad along the shared edge";
      const FeatureMesh& higher = MeshOf(model, 2);
      int walls = 0;
      for (size_t t = 0; t < higher.triangles.size(); ++t) {
        if (higher.kinds[t] != SurfaceKind::kWall) continue;
        ++walls;
        const auto& tri = higher.triangles[t];
        const Eigen::Vector3d n = (higher.vertices[tri[1]] - higher.vertices[tri[0]])
                                      .cross(higher.vertices[tri[2]] - higher.vertices[tri[0]]);
        EXPECT_LT(n.x(), 0) << "the wall faces the lower surface (west)";
        EXPECT_NEAR(n.z(), 0, 1e-9);
      }
      EXPECT_EQ(walls, 2);
    }
  }
}

// The sink (which streams meshes into the database while the lift goes on) gets every mesh once,
// already as the lift returns it: a building's mesh (two parts here) after its last face, a ground
// mesh only once the walls closing its jumps are in it; and the lift is the same with or without.
TEST(Lifter, TheSinkGetsEveryMeshOnceWhenItIsFinal) {
  LiftInput in;
  in.features.push_back(Feature(1, "pavement", {Rect(0, 0, 10, 10)}, {{"z", 0.0}}));
  in.features.push_back(Feature(2, "plants", {Rect(10, 0, 20, 10)}, {{"z", 2.0}}));
  in.features.push_back(
      Feature(3, "building", {Rect(2, 2, 4, 4), Rect(6, 2, 8, 4)}, {{"height", 5.0}}));
  in.features[2].height_m = 5.0;
  in.features.push_back(Feature(4, "building", {Rect(12, 2, 14, 4)}));
  in.features[3].height_m = 7.0;
  std::vector<std::pair<int64_t, FeatureMesh>> got;
  LiftReport report;
  std::vector<int64_t> sheet;
  const LiftedModel model = LiftMeshes(in, SimpleRules(), report, sheet, [&](const FeatureMesh& m) {
    got.emplace_back(m.feature_id, m);
  });
  ASSERT_EQ(got.size(), model.meshes.size());
  ASSERT_EQ(model.meshes.size(), 4u);
  std::map<int64_t, int> times;
  for (const auto& [id, m] : got) ++times[id];
  for (const FeatureMesh& final_mesh : model.meshes) {
    EXPECT_EQ(times[final_mesh.feature_id], 1) << final_mesh.feature_id;
    for (const auto& [id, m] : got) {
      if (id != final_mesh.feature_id) continue;
      EXPECT_EQ(m.triangles, final_mesh.triangles) << "feature " << id << " changed after the sink";
      EXPECT_EQ(m.vertices, final_mesh.vertices) << id;
      EXPECT_EQ(m.kinds, final_mesh.kinds) << id;
    }
  }
  EXPECT_GT(report.walls, 0) << "the 2 m jump gets walls, in the higher ground mesh";
  // The buildings come first, as their faces are done; the ground after the walls.
  EXPECT_EQ(got[0].first, 3);
  EXPECT_EQ(got[1].first, 4);
  LiftReport plain_report;
  const LiftedModel plain = Lift(in, SimpleRules(), plain_report);
  ASSERT_EQ(plain.meshes.size(), model.meshes.size());
  for (size_t i = 0; i < plain.meshes.size(); ++i)
    EXPECT_EQ(plain.meshes[i].triangles, model.meshes[i].triangles) << i;
}

TEST(Lifter, TJunctionsAreSplitSoNeighboursMeetEdgeToEdge) {
  LiftInput in;
  in.features.push_back(Feature(1, "pavement", {Rect(0, 0, 10, 10)}, {{"z", 1.0}}));
  in.features.push_back(Feature(2, "pavement", {Rect(10, 0, 20, 5)}, {{"z", 1.2}}));
  in.features.push_back(Feature(3, "pavement", {Rect(10, 5, 20, 10)}, {{"z", 1.1}}));
  LiftReport report;
  const LiftedModel model = Lift(in, SimpleRules(), report);
  bool has_split = false;
  for (const auto& v : MeshOf(model, 1).vertices)
    has_split |= (v.head<2>() - Eigen::Vector2d(10, 5)).norm() < 1e-9;
  EXPECT_TRUE(has_split) << "the square's east edge got the neighbours' vertex";
  EXPECT_EQ(OpenInnerEdges(model, 0, 0, 20, 10), 0);
  EXPECT_EQ(report.crack_edges, 0);
}

TEST(Lifter, BuildingBaseIsStitchedToTheGroundAroundIt) {
  LiftInput in;
  in.features.push_back(Feature(1, "building", {Rect(5, 5, 15, 15)}));
  in.features[0].height_m = 6.0;
  // The ground around it: a square with the footprint as its hole.
  PolygonRings ground = Rect(0, 0, 20, 20);
  ground.push_back({{5, 5}, {5, 15}, {15, 15}, {15, 5}});
  in.features.push_back(Feature(2, "plants", {ground}, {{"z", 0.35}}));
  LiftReport report;
  const LiftedModel model = Lift(in, SimpleRules(), report);
  const FeatureMesh& b = MeshOf(model, 1);
  EXPECT_TRUE(IsClosedOutwardShell(b.vertices, b.triangles));
  for (size_t t = 0; t < b.triangles.size(); ++t) {
    if (b.kinds[t] != SurfaceKind::kFloor) continue;
    for (int k : b.triangles[t])
      EXPECT_NEAR(b.vertices[k].z(), 0.35, 1e-12) << "the base follows the ground";
  }
  EXPECT_EQ(OpenInnerEdges(model, 0, 0, 20, 20), 0);
  // With a large jump the ground closes the gap with a wall instead.
  in.features[1].attributes["z"] = -2.0;
  const LiftedModel jumped = Lift(in, SimpleRules(), report);
  EXPECT_GT(report.walls, 0);
  EXPECT_EQ(OpenInnerEdges(jumped, 0, 0, 20, 20), 0);
}

TEST(Lifter, TiltedSurfacesFollowARamp) {
  LiftInput in;
  in.features.push_back(Feature(1, "pavement", {Rect(0, 0, 20, 4)}));
  AddPoints(in.points, 0, 0, 20, 4, 0.25, 2, [](double x, double) { return 0.08 * x + 1.0; });
  LiftReport report;
  const LiftedModel model = Lift(in, SimpleRules("tilted"), report);
  for (const auto& v : MeshOf(model, 1).vertices) EXPECT_NEAR(v.z(), 0.08 * v.x() + 1.0, 1e-6);
}

// Stairs between a low and a high plaza: steps of the configured rise between the two sides, the
// treads level, risers vertical, and the sheet without a crack where the steps meet the plazas.
TEST(Lifter, StairsGetStepsOfTheConfiguredRiseBetweenTheirLowAndHighSides) {
  LiftInput in;
  in.features.push_back(Feature(1, "pavement", {Rect(0, 0, 10, 10)}));
  in.features.push_back(Feature(2, "pavement", {Rect(10, 0, 14, 10)}, {{"function", "trap"}}));
  in.features.push_back(Feature(3, "pavement", {Rect(14, 0, 24, 10)}));
  AddPoints(in.points, 0, 0, 10, 10, 0.5, 2, [](double, double) { return 0.0; });
  AddPoints(in.points, 14, 0, 24, 10, 0.5, 2, [](double, double) { return 1.02; });
  // The stairs' own points: a staircase of 6 steps of 0.17 m (a ramp to a plane fit).
  AddPoints(in.points, 10, 0, 14, 10, 0.1, 2,
            [](double x, double) { return 0.17 * std::floor((x - 10) / 4 * 7); });
  Rules rules = ParseRules(R"(
rules:
  - name: stairs
    match: {attributes: {function: [trap]}}
    lift: stairs
    rise_m: 0.17
    height: [{points: {cloud: classified, classes: [2], percentile: 50, min_points: 3}}]
  - name: ground
    match: {}
    lift: ground
    height: [{points: {cloud: classified, classes: [2], percentile: 50, min_points: 3}}]
)",
                           "stairs rules");
  LiftReport report;
  const LiftedModel model = Lift(in, rules, report);
  EXPECT_EQ(report.stairs, 1);
  EXPECT_EQ(report.stair_steps, 7);
  const FeatureMesh& stairs = MeshOf(model, 2);
  std::map<int64_t, double> tread_area;  // by height in mm
  double riser_area = 0;
  for (size_t t = 0; t < stairs.triangles.size(); ++t) {
    const Eigen::Vector3d a = stairs.vertices[stairs.triangles[t][0]],
                          b = stairs.vertices[stairs.triangles[t][1]],
                          c = stairs.vertices[stairs.triangles[t][2]];
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (stairs.kinds[t] == SurfaceKind::kTread) {
      EXPECT_NEAR(a.z(), b.z(), 1e-9);
      EXPECT_NEAR(a.z(), c.z(), 1e-9);
      EXPECT_GT(n.z(), 0) << "treads face up";
      tread_area[std::llround(a.z() * 1000)] += n.norm() / 2;
    } else if (stairs.kinds[t] == SurfaceKind::kRiser) {
      EXPECT_NEAR(n.z(), 0, 1e-9) << "risers are vertical";
      EXPECT_LT(n.x(), 0) << "risers face the low side";
      riser_area += n.norm() / 2;
    }
  }
  ASSERT_EQ(tread_area.size(), 7u);
  int k = 0;
  for (const auto& [mm, area] : tread_area) {
    EXPECT_EQ(mm, 170 * k) << "tread " << k;
    EXPECT_NEAR(area, 40.0 / 7, 1e-6) << "tread " << k;
    ++k;
  }
  EXPECT_NEAR(riser_area, 6 * 0.17 * 10, 1e-6);
  EXPECT_EQ(OpenInnerEdges(model, 0, 0, 24, 10), 0);
  EXPECT_EQ(report.crack_edges, 0);

  // A lawn along the stairs' side: the step points are inserted into its edge too, so the sheet
  // still has no open edge inside the map.
  LiftInput flanked = in;
  flanked.features.push_back(Feature(4, "plants", {Rect(0, 10, 24, 14)}));
  AddPoints(flanked.points, 0, 10, 24, 14, 0.5, 2, [](double, double) { return 0.4; });
  LiftReport flanked_report;
  const LiftedModel flanked_model = Lift(flanked, rules, flanked_report);
  EXPECT_EQ(flanked_report.stairs, 1);
  EXPECT_EQ(OpenInnerEdges(flanked_model, 0, 0, 24, 14), 0);
  EXPECT_EQ(flanked_report.crack_edges, 0);

  // A level "stairs" polygon stays a surface.
  LiftInput flat = in;
  flat.points = {};
  AddPoints(flat.points, 0, 0, 24, 10, 0.5, 2, [](double, double) { return 0.3; });
  LiftReport flat_report;
  Lift(flat, rules, flat_report);
  EXPECT_EQ(flat_report.stairs, 0);
}

TEST(Lifter, TinSurfacesFollowTheTerrainWithinTheTolerance) {
  LiftInput in;
  in.features.push_back(Feature(1, "plants", {Rect(0, 0, 40, 40)}));
  auto terrain = [](double x, double y) {
    return 0.5 * std::exp(-((x - 20) * (x - 20) + (y - 20) * (y - 20)) / 50.0);
  };
  AddPoints(in.points, 0, 0, 40, 40, 0.5, 2, terrain);
  LiftReport report;
  const LiftedModel flat_model = Lift(in, SimpleRules("flat"), report);
  const LiftedModel tin_model = Lift(in, SimpleRules("tin"), report);
  auto worst = [&](const LiftedModel& model) {
    const FeatureMesh& m = MeshOf(model, 1);
    double w = 0;
    for (double x = 1; x < 40; x += 1.3) {
      for (double y = 1; y < 40; y += 1.7) {
        for (const auto& t : m.triangles) {
          const Eigen::Vector3d a = m.vertices[t[0]], b = m.vertices[t[1]], c = m.vertices[t[2]];
          const double det = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
          const double l1 = ((x - a.x()) * (c - a).y() - (y - a.y()) * (c - a).x()) / det;
          const double l2 = ((b - a).x() * (y - a.y()) - (b - a).y() * (x - a.x())) / det;
          if (l1 < -1e-12 || l2 < -1e-12 || l1 + l2 > 1 + 1e-12) continue;
          w = std::max(
              w, std::abs(a.z() + l1 * (b.z() - a.z()) + l2 * (c.z() - a.z()) - terrain(x, y)));
          break;
        }
      }
    }
    return w;
  };
  EXPECT_GT(worst(flat_model), 0.3);
  EXPECT_LT(worst(tin_model), 0.15) << "within the 0.1 m tolerance of the 2 m cell medians";
}

TEST(Lifter, OverridesWinOverEveryRule) {
  LiftInput in;
  in.features.push_back(Feature(1, "building", {Rect(0, 0, 10, 10)}));
  in.features[0].height_m = 5;
  in.features.push_back(Feature(2, "pavement", {Rect(20, 0, 30, 10)}, {{"z", 1.0}}));
  in.overrides[1] = {22.0, 1.5, std::nullopt};
  in.overrides[2] = {std::nullopt, std::nullopt, std::string("buildings")};
  LiftReport report;
  const LiftedModel model = Lift(in, SimpleRules(), report);
  EXPECT_DOUBLE_EQ(*MeshOf(model, 1).roof_height_m, 23.5);
  EXPECT_DOUBLE_EQ(*MeshOf(model, 1).base_height_m, 1.5);
  EXPECT_EQ(MeshOf(model, 1).height_source, "override");
  EXPECT_TRUE(MeshOf(model, 2).solid) << "the pavement is lifted as a building by its override";
  EXPECT_EQ(report.features_per_rule["buildings"], 2);
}

// --- Heights on campus maps (issue 12): ground from ground points only, bases from the ground
// around, roofs from the facades' top, terrain interpolated where a polygon has no points.

// Facade points of a building: uniform along its walls (about `per_m` a metre of wall) and up its
// height from `base` to `top`, within 0.15 m of the wall, of class `cls`.
void AddFacade(PointCloud& cloud, const PolygonRings& footprint, double base, double top,
               double per_m, int16_t cls, std::mt19937& rng) {
  const Ring& r = footprint[0];
  std::uniform_real_distribution<double> u(0.0, 1.0), off(-0.15, 0.15);
  for (size_t i = 0; i < r.size(); ++i) {
    const Eigen::Vector2d a = r[i], b = r[(i + 1) % r.size()];
    const Eigen::Vector2d along = b - a,
                          normal = Eigen::Vector2d(along.y(), -along.x()).normalized();
    const int n = static_cast<int>(std::lround(along.norm() * per_m));
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector2d xy = a + u(rng) * along + off(rng) * normal;
      cloud.xyz.emplace_back(xy.x(), xy.y(), base + u(rng) * (top - base));
      cloud.classification.push_back(cls);
    }
  }
}

// A lawn that runs under two buildings (as OpenStreetMap landuse does), with ground points at
// 0.5 m between them and, ten times as many, the buildings' facade points up to 20 and 30 m: the
// lawn lies at the ground, the buildings stand on it and reach their roofs. With the points
// classified (ground 2, building 6) and unclassified (-1) alike: where they carry no class, the
// map tells which points are near the footprints.
TEST(Lifter, ALawnUnderBuildingsIsLiftedAtTheGroundNotAtTheirFacades) {
  for (const int16_t ground_class : {int16_t{2}, int16_t{-1}}) {
    const int16_t facade_class = ground_class < 0 ? int16_t{-1} : int16_t{6};
    LiftInput in;
    in.features.push_back(Feature(1, "plants", {Rect(0, 0, 60, 40)}));
    in.features.push_back(Feature(2, "building", {Rect(10, 10, 25, 30)}));
    in.features.push_back(Feature(3, "building", {Rect(35, 10, 50, 25)}));
    std::mt19937 rng(7);
    AddPoints(in.points, 0, 0, 60, 40, 2.0, ground_class, [](double, double) { return 0.5; });
    // No ground points under the roofs: those are left out of the grid above.
    PointCloud open;
    for (size_t i = 0; i < in.points.xyz.size(); ++i) {
      const Eigen::Vector3d& p = in.points.xyz[i];
      const bool under = (p.x() > 10 && p.x() < 25 && p.y() > 10 && p.y() < 30) ||
                         (p.x() > 35 && p.x() < 50 && p.y() > 10 && p.y() < 25);
      if (under) continue;
      open.xyz.push_back(p);
      open.classification.push_back(in.points.classification[i]);
    }
    in.points = open;
    const size_t ground_points = in.points.xyz.size();
    AddFacade(in.points, in.features[1].parts[0], 0.5, 20.5, 40, facade_class, rng);
    AddFacade(in.points, in.features[2].parts[0], 0.5, 30.5, 40, facade_class, rng);
    ASSERT_GT(in.points.xyz.size() - ground_points, 5 * ground_points) << "mostly facade points";
    LiftReport report;
    const LiftedModel model = Lift(in, DefaultRules(), report);
    const std::string what = ground_class < 0 ? "unclassified" : "classified";
    const FeatureMesh& lawn = MeshOf(model, 1);
    ASSERT_FALSE(lawn.vertices.empty());
    for (const auto& v : lawn.vertices) EXPECT_NEAR(v.z(), 0.5, 1e-9) << what;
    EXPECT_NEAR(*lawn.base_height_m, 0.5, 1e-9) << what;
    const FeatureMesh& b2 = MeshOf(model, 2);
    const FeatureMesh& b3 = MeshOf(model, 3);
    EXPECT_NEAR(*b2.base_height_m, 0.5, 1e-9) << what << ": the base at the ground around it";
    EXPECT_NEAR(*b3.base_height_m, 0.5, 1e-9) << what;
    EXPECT_NEAR(*b2.roof_height_m, 20.5, 0.02 * 20) << what << " " << b2.height_source;
    EXPECT_NEAR(*b3.roof_height_m, 30.5, 0.02 * 30) << what << " " << b3.height_source;
    EXPECT_EQ(b2.height_source, "facade top") << what;
    EXPECT_EQ(report.open_solids, 0);
  }
}

// A building without a height attribute whose facade points (6 a metre of wall, as the truth
// campus's SfM has, and a few stray points above it) reach its 22 m roof: the facades' top gives
// the roof within 2%, where the 95th percentile of the points near it (the old rule) falls short.
TEST(Lifter, ARoofFromGroundLevelSfmIsTheTopOfItsFacades) {
  LiftInput in;
  const PolygonRings footprint = {{{0, 0}, {20, 0}, {20, 14}, {8, 14}, {8, 22}, {0, 22}}};
  in.features.push_back(Feature(1, "building", {footprint}));
  std::mt19937 rng(12);
  AddFacade(in.points, footprint, 0.0, 22.0, 6, -1, rng);
  for (double x : {3.0, 12.0, 17.0}) {  // strays above the roof
    in.points.xyz.emplace_back(x, -0.1, 27.0 + x / 10);
    in.points.classification.push_back(-1);
  }
  AddPoints(in.points, -6, -6, 26, 28, 1.0, -1, [](double, double) { return 0.0; });
  LiftReport report;
  const LiftedModel model = Lift(in, DefaultRules(), report);
  const FeatureMesh& m = MeshOf(model, 1);
  EXPECT_EQ(m.height_source, "facade top");
  EXPECT_NEAR(*m.base_height_m, 0.0, 1e-9);
  EXPECT_NEAR(*m.roof_height_m, 22.0, 0.02 * 22.0);
  EXPECT_TRUE(IsClosedOutwardShell(m.vertices, m.triangles));
  // The old rule: the 95th percentile of the unclassified points within a metre of the footprint.
  const Rules old = ParseRules(R"(
rules:
  - name: b
    match: {labels: [building]}
    lift: building
    roof: [{points: {cloud: unclassified, percentile: 95, buffer_m: 1.0, min_points: 20}}]
    base: [{default_m: 0}]
)",
                               "old rules");
  LiftReport old_report;
  const double old_roof = *MeshOf(Lift(in, old, old_report), 1).roof_height_m;
  EXPECT_GT(std::abs(old_roof - 22.0), 0.02 * 22.0) << old_roof;
  // Facade points classified as building (6) give the same; ground (2) points are not facades.
  for (size_t i = 0; i < in.points.xyz.size(); ++i)
    in.points.classification[i] = in.points.xyz[i].z() > 0 ? 6 : 2;
  LiftReport classified_report;
  const FeatureMesh& classified = MeshOf(Lift(in, DefaultRules(), classified_report), 1);
  EXPECT_EQ(classified.height_source, "facade top");
  EXPECT_NEAR(*classified.roof_height_m, 22.0, 0.02 * 22.0);
}

// Where aerial lidar sees a roof, its building points inside the footprint give it (their median),
// not the facades' top.
TEST(Lifter, ARoofSeenFromAboveIsTheMedianOfItsRoofPoints) {
  LiftInput in;
  in.features.push_back(Feature(1, "building", {Rect(0, 0, 12, 10)}));
  AddPoints(in.points, 0, 0, 12, 10, 0.5, 6, [](double x, double) { return 9.0 + 0.1 * x; });
  AddPoints(in.points, -4, -4, 16, 14, 0.5, 2, [](double, double) { return 0.2; });
  LiftReport report;
  const FeatureMesh& m = MeshOf(Lift(in, DefaultRules(), report), 1);
  EXPECT_EQ(m.height_source, "roof points p50");
  EXPECT_NEAR(*m.roof_height_m, 9.6, 1e-9);
  EXPECT_NEAR(*m.base_height_m, 0.2, 1e-9);
}

// A lawn without a point between two with ground points at 1 and 2 m: its height is the ground
// around it interpolated (by symmetry, 1.5 m at its middle), not a fixed default; the source says
// so. Without any ground point in the project, the terrain default is the last resort.
TEST(Lifter, TerrainWithoutPointsIsTheGroundAroundItInterpolated) {
  LiftInput in;
  in.features.push_back(Feature(1, "plants", {Rect(0, 0, 8, 8)}));
  in.features.push_back(Feature(2, "plants", {Rect(8, 0, 24, 8)}));
  in.features.push_back(Feature(3, "plants", {Rect(24, 0, 32, 8)}));
  AddPoints(in.points, 0, 0, 8, 8, 0.5, 2, [](double, double) { return 1.0; });
  AddPoints(in.points, 24, 0, 32, 8, 0.5, 2, [](double, double) { return 2.0; });
  LiftReport report;
  const LiftedModel model = Lift(in, DefaultRules(), report);
  const FeatureMesh& middle = MeshOf(model, 2);
  EXPECT_EQ(middle.height_source, "ground interpolated");
  // The terrain is the lower envelope of the ground around it: between ground at 1 m and ground a
  // metre higher (a terrace, a raised plaza) the polygon stays at 1 m, with a wall up to the
  // other side, as a building stands on the lowest ground meeting it.
  EXPECT_NEAR(*middle.base_height_m, 1.0, 1e-9);
  for (const auto& v : middle.vertices) {
    EXPECT_GE(v.z(), 1.0 - 1e-9);
    EXPECT_LE(v.z(), 2.0 + 1e-9);
  }
  EXPECT_EQ(report.height_sources["ground interpolated"], 1);
  EXPECT_EQ(report.crack_edges, 0);
  // Ground that rises gently (0.4 m from one side to the other) is interpolated between.
  LiftInput gentle = in;
  gentle.points = {};
  AddPoints(gentle.points, 0, 0, 8, 8, 0.5, 2, [](double, double) { return 1.0; });
  AddPoints(gentle.points, 24, 0, 32, 8, 0.5, 2, [](double, double) { return 1.4; });
  LiftReport gentle_report;
  const LiftedModel gentle_model = Lift(gentle, DefaultRules(), gentle_report);
  EXPECT_NEAR(*MeshOf(gentle_model, 2).base_height_m, 1.2, 1e-9);
  LiftInput bare = in;
  bare.points = {};
  LiftReport bare_report;
  const LiftedModel bare_model = Lift(bare, DefaultRules(), bare_report);
  EXPECT_EQ(MeshOf(bare_model, 2).height_source, "terrain default");
  EXPECT_EQ(bare_report.height_sources["terrain default"], 3);
}

TEST(Rules, DefaultRulesParseAndMatchTheBgt) {
  const Rules rules = DefaultRules();
  ASSERT_NE(rules.Find("building", "buildingpart", {}), nullptr);
  EXPECT_EQ(rules.Find("building", "buildingpart", {})->name, "buildings");
  EXPECT_EQ(
      rules.Find("pavement", "bridgeconstructionelement", {{"relatievehoogteligging", "1"}})->name,
      "elevated");
  EXPECT_EQ(rules.Find("pavement", "trafficarea", {{"function", "voetpad op trap"}})->name,
            "stairs");
  EXPECT_EQ(rules.Find("pavement", "trafficarea", {{"function", "rijbaan lokale weg"}})->name,
            "pavement");
  EXPECT_EQ(rules.Find("water", "waterdeel", {})->name, "water");
  EXPECT_EQ(rules.Find("dirt", "x", {})->name, "other");
  EXPECT_NE(DefaultRulesYaml().find("stitch_threshold_m"), std::string::npos);
  // The attributes the lift loads for them: those matched and those heights come from.
  const std::set<std::string> names = rules.AttributeNames();
  for (const char* n : {"relatievehoogteligging", "function", "levels"})
    EXPECT_TRUE(names.count(n)) << n;
  const Rules own = ParseRules(R"(
rules:
  - name: b
    match: {labels: [building], attributes: {kind: [shed]}}
    lift: building
    roof: [{attribute: h, unit: cm}, {levels: storeys}, {points: {}}, {default_m: 3}]
    base: [{attribute: ground_m, unit: m}]
  - name: g
    lift: ground
    height: [{attribute: z}]
)",
                               "test");
  EXPECT_EQ(own.AttributeNames(), (std::set<std::string>{"kind", "h", "storeys", "ground_m", "z"}));
}

TEST(Rules, ThePointSourcesOfCampusMapsParseWithTheirDefaults) {
  const Rules rules = ParseRules(R"(
rules:
  - name: b
    lift: building
    roof: [{roof_points: {classes: [6]}}, {facade_top: {edge_m: 0.5}}]
    base: [{ground_around: {away_from_buildings_m: 1}}, {interpolated: {max_distance_m: 50}}]
)",
                                 "test");
  const Rule& r = rules.rules[0];
  EXPECT_EQ(r.roof[0].kind, HeightSource::Kind::kRoofPoints);
  EXPECT_EQ(r.roof[0].min_points, 10);
  EXPECT_DOUBLE_EQ(r.roof[0].min_coverage, 0.5);
  EXPECT_EQ(r.roof[1].kind, HeightSource::Kind::kFacadeTop);
  EXPECT_DOUBLE_EQ(r.roof[1].percentile, 90);
  EXPECT_DOUBLE_EQ(r.roof[1].edge_m, 0.5);
  EXPECT_EQ(r.base[0].kind, HeightSource::Kind::kGroundAround);
  EXPECT_DOUBLE_EQ(r.base[0].buffer_m, 3.0);
  EXPECT_DOUBLE_EQ(r.base[0].away_from_buildings_m, 1.0);
  EXPECT_EQ(r.base[1].kind, HeightSource::Kind::kInterpolated);
  EXPECT_DOUBLE_EQ(r.base[1].max_distance_m, 50.0);
  auto error = [](const std::string& yaml) {
    try {
      ParseRules(yaml, "r.yaml");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error("rules:\n  - {name: a, lift: ground, height: [{interpolated: {bin_m: 1}}]}\n")
                .find("unknown key 'bin_m'"),
            std::string::npos);
  EXPECT_NE(
      error("rules:\n  - {name: a, lift: building, roof: [{roof_points: {min_coverage: 2}}]}\n")
          .find("min_coverage must be within 0..1"),
      std::string::npos);
  EXPECT_NE(
      error(
          "rules:\n  - {name: a, lift: ground, height: [{points: {away_from_buildings_m: -1}}]}\n")
          .find("must not be negative"),
      std::string::npos);
}

TEST(Rules, MistakesAreErrorsWithTheLine) {
  auto error = [](const std::string& yaml) {
    try {
      ParseRules(yaml, "r.yaml");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error("rules:\n  - name: a\n    lift: ground\n    colour: red\n")
                .find("r.yaml:4: unknown key 'colour'"),
            std::string::npos)
      << error("rules:\n  - name: a\n    lift: ground\n    colour: red\n");
  EXPECT_NE(error("stich_threshold_m: 1\nrules: []\n").find("unknown key 'stich_threshold_m'"),
            std::string::npos);
  EXPECT_NE(error("rules:\n  - name: a\n    lift: tower\n")
                .find("lift must be building, ground, stairs or skip"),
            std::string::npos);
  EXPECT_NE(
      error("rules:\n  - name: a\n    lift: ground\n    roof: []\n").find("'roof' does not apply"),
      std::string::npos);
  EXPECT_NE(
      error("rules:\n  - name: a\n    lift: ground\n    height: [{points: {percentile: 120}}]\n")
          .find("0..100"),
      std::string::npos);
  EXPECT_NE(error("rules:\n  - name: a\n    lift: ground\n    height: [{magic: 1}]\n")
                .find("unknown height source"),
            std::string::npos);
  EXPECT_NE(error("rules:\n  - name: a\n    lift: ground\n  - name: a\n    lift: ground\n")
                .find("two rules are named 'a'"),
            std::string::npos);
  EXPECT_NE(error("rules: [\n").find("not valid YAML"), std::string::npos);
}

}  // namespace
}  // namespace geolift::lift
