// ICP's target selection (which surfaces do not come from the points being aligned) and ICP
// against a model whose ground was lifted from the misaligned points: with the selection it finds
// the truth, with every surface as a target it keeps part of the error it started with.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <iostream>
#include <random>

#include "lift/icp.h"

namespace geolift::lift {
namespace {

TEST(IcpTargets, HeightOriginOfEachSourceTheLifterWrites) {
  EXPECT_EQ(HeightOriginOf("attribute height_m"), HeightOrigin::kMeasured);
  EXPECT_EQ(HeightOriginOf("height field"), HeightOrigin::kMeasured);
  EXPECT_EQ(HeightOriginOf("levels x 3 m"), HeightOrigin::kMeasured);
  EXPECT_EQ(HeightOriginOf("bouwlagen x 2.8 m"), HeightOrigin::kMeasured);
  EXPECT_EQ(HeightOriginOf("override"), HeightOrigin::kMeasured);
  EXPECT_EQ(HeightOriginOf("default"), HeightOrigin::kDefault);
  EXPECT_EQ(HeightOriginOf("terrain default"), HeightOrigin::kDefault);
  EXPECT_EQ(HeightOriginOf("fallback 10 m"), HeightOrigin::kDefault);
  EXPECT_EQ(HeightOriginOf("points p50"), HeightOrigin::kPoints);
  EXPECT_EQ(HeightOriginOf("points p95"), HeightOrigin::kPoints);
  // Sources to come, and any this rule does not know: from the points (the safe side).
  EXPECT_EQ(HeightOriginOf("facade top p90"), HeightOrigin::kPoints);
  EXPECT_EQ(HeightOriginOf("ground interpolated 3 neighbours"), HeightOrigin::kPoints);
  EXPECT_EQ(HeightOriginOf("levels x many m"), HeightOrigin::kPoints);
  EXPECT_EQ(HeightOriginOf(""), HeightOrigin::kPoints);
}

// One triangle per kind given.
FeatureMesh MeshOf(const std::string& label, const std::string& height_source, bool solid,
                   const std::vector<SurfaceKind>& kinds) {
  FeatureMesh m;
  m.label = label;
  m.height_source = height_source;
  m.solid = solid;
  for (SurfaceKind k : kinds) {
    const int v = static_cast<int>(m.vertices.size());
    m.vertices.push_back({0, 0, 0});
    m.vertices.push_back({1, 0, 0});
    m.vertices.push_back({0, 1, 0});
    m.triangles.push_back({v, v + 1, v + 2});
    m.kinds.push_back(k);
  }
  return m;
}

using K = SurfaceKind;
const std::vector<SurfaceKind> kBuildingKinds = {K::kRoof, K::kWall, K::kWall, K::kFloor};

LiftedModel CampusModel() {
  LiftedModel model;
  model.meshes.push_back(MeshOf("building", "attribute height_m", true, kBuildingKinds));  // 0
  model.meshes.push_back(MeshOf("building", "levels x 3 m", true, kBuildingKinds));        // 1
  model.meshes.push_back(MeshOf("building", "points p95", true, kBuildingKinds));          // 2
  model.meshes.push_back(MeshOf("building", "default", true, kBuildingKinds));             // 3
  model.meshes.push_back(MeshOf("building", "override", true, kBuildingKinds));            // 4
  model.meshes.push_back(MeshOf("plants", "points p50", false, {K::kGround, K::kWall}));   // 5
  model.meshes.push_back(MeshOf("pavement", "terrain default", false, {K::kGround}));      // 6
  model.meshes.push_back(MeshOf("pavement", "override", false, {K::kGround, K::kWall}));   // 7
  model.meshes.push_back(
      MeshOf("pavement", "points p50", false, {K::kTread, K::kRiser, K::kTread}));  // 8: stairs
  return model;
}

TEST(IcpTargets, LeavesOutWhatWasLiftedFromTheReconstructionsOwnPoints) {
  const LiftedModel model = CampusModel();
  const IcpTargets t = SelectIcpTargets(model, "campus", std::vector<std::string>{"campus"});
  EXPECT_TRUE(t.lifted_from_recon);
  ASSERT_EQ(t.weights.size(), model.meshes.size());
  using W = std::vector<double>;
  EXPECT_EQ(t.weights[0], (W{1, 1, 1, 0})) << "attribute roof and walls; never the floor";
  EXPECT_EQ(t.weights[1], (W{1, 1, 1, 0})) << "levels";
  EXPECT_EQ(t.weights[2], (W{0, 1, 1, 0})) << "roof from its points: walls only";
  EXPECT_EQ(t.weights[3], (W{0, 1, 1, 0})) << "a default roof is a placeholder";
  EXPECT_EQ(t.weights[4], (W{1, 1, 1, 0})) << "override";
  EXPECT_EQ(t.weights[5], (W{0, 0})) << "a lawn from the points, and its jump wall";
  EXPECT_EQ(t.weights[6], (W{1})) << "ground at the terrain default";
  EXPECT_EQ(t.weights[7], (W{1, 1})) << "ground set by hand";
  EXPECT_EQ(t.weights[8], (W{0, 0, 0})) << "stairs from the points";
  EXPECT_EQ(t.used.at("wall"), 10 + 1);
  EXPECT_EQ(t.left_out.at("wall"), 1);
  EXPECT_EQ(t.used.at("roof"), 3);
  EXPECT_EQ(t.left_out.at("roof"), 2);
  EXPECT_EQ(t.used.at("ground"), 2);
  EXPECT_EQ(t.left_out.at("ground"), 1);
  EXPECT_EQ(t.left_out.at("floor"), 5);
  EXPECT_EQ(t.used.count("floor"), 0u);
  EXPECT_EQ(t.left_out.at("tread"), 2);
  EXPECT_EQ(t.left_out.at("riser"), 1);
}

TEST(IcpTargets, HeightsFromAnotherCloudAreTargetsAndAnUnknownRunCountsAsOwnPoints) {
  const LiftedModel model = CampusModel();
  // Lifted from a lidar survey only: its point heights are independent of the SfM model.
  const IcpTargets lidar = SelectIcpTargets(model, "campus", std::vector<std::string>{"ahn3"});
  EXPECT_FALSE(lidar.lifted_from_recon);
  EXPECT_EQ(lidar.weights[2], (std::vector<double>{1, 1, 1, 0}));
  EXPECT_EQ(lidar.weights[5], (std::vector<double>{1, 1}));
  EXPECT_EQ(lidar.weights[8], (std::vector<double>{1, 1, 1}));
  EXPECT_EQ(lidar.weights[3], (std::vector<double>{0, 1, 1, 0})) << "a default roof still is not";
  // Lifted from both: a percentile of the mixture is not independent.
  const IcpTargets both =
      SelectIcpTargets(model, "campus", std::vector<std::string>{"ahn3", "campus"});
  EXPECT_EQ(both.weights[5], (std::vector<double>{0, 0}));
  // A run that did not record its point sources: assumed to have read the reconstruction's.
  const IcpTargets unknown = SelectIcpTargets(model, "campus", std::nullopt);
  EXPECT_TRUE(unknown.lifted_from_recon);
  EXPECT_EQ(unknown.weights[2], (std::vector<double>{0, 1, 1, 0}));
  EXPECT_EQ(unknown.weights[5], (std::vector<double>{0, 0}));
}

// ---- ICP on a small exact scene.

// A box building: a footprint rectangle of half sizes (hx, hy) turned by `angle` about its centre,
// walls and roof (outward normals), from z0 to z1.
FeatureMesh Building(const Eigen::Vector2d& centre, double hx, double hy, double angle, double z0,
                     double z1, const std::string& height_source) {
  FeatureMesh m;
  m.label = "building";
  m.solid = true;
  m.height_source = height_source;
  const Eigen::Rotation2Dd r(angle);
  const Eigen::Vector2d c[4] = {
      centre + r * Eigen::Vector2d(-hx, -hy), centre + r * Eigen::Vector2d(hx, -hy),
      centre + r * Eigen::Vector2d(hx, hy), centre + r * Eigen::Vector2d(-hx, hy)};
  for (int i = 0; i < 4; ++i) {
    m.vertices.push_back({c[i].x(), c[i].y(), z0});
    m.vertices.push_back({c[i].x(), c[i].y(), z1});
  }
  for (int i = 0; i < 4; ++i) {
    const int j = (i + 1) % 4;
    m.triangles.push_back({2 * i, 2 * j, 2 * j + 1});
    m.triangles.push_back({2 * i, 2 * j + 1, 2 * i + 1});
    m.kinds.push_back(SurfaceKind::kWall);
    m.kinds.push_back(SurfaceKind::kWall);
  }
  m.triangles.push_back({1, 3, 5});
  m.triangles.push_back({1, 5, 7});
  m.kinds.push_back(SurfaceKind::kRoof);
  m.kinds.push_back(SurfaceKind::kRoof);
  return m;
}

// A square of ground, 2 triangles, with its corners moved by `lifted` (identity: the truth).
FeatureMesh Ground(double half, double z, const Sim3d& lifted, const std::string& height_source,
                   const Eigen::Vector2d& centre = Eigen::Vector2d::Zero()) {
  FeatureMesh m;
  m.label = "pavement";
  m.height_source = height_source;
  for (const Eigen::Vector2d& d : {Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, -1),
                                   Eigen::Vector2d(1, 1), Eigen::Vector2d(-1, 1)}) {
    const Eigen::Vector2d p = centre + half * d;
    m.vertices.push_back(lifted * Eigen::Vector3d(p.x(), p.y(), z));
  }
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  m.kinds = {SurfaceKind::kGround, SurfaceKind::kGround};
  return m;
}

struct Scene {
  std::vector<FeatureMesh> buildings;
  std::vector<Eigen::Vector3d> points_map;  // exact, on facades and the ground
  std::vector<bool> on_ground;
};

// Five buildings of several orientations and heights, 2,000 facade points and 3,000 ground points
// (none on roofs: ground-level views), with 1 cm noise; the roofs' heights from `roof_source`.
Scene MakeScene(const std::string& roof_source = "points p95") {
  Scene s;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.01);
  struct B {
    double x, y, hx, hy, angle, height;
  };
  for (const B& b :
       {B{-60, -50, 12, 8, 0.1, 22}, B{55, -45, 9, 15, 0.7, 14}, B{-50, 55, 15, 6, -0.4, 9},
        B{60, 60, 10, 10, 1.1, 30}, B{0, 0, 7, 12, 0.3, 18}}) {
    s.buildings.push_back(Building({b.x, b.y}, b.hx, b.hy, b.angle, 0, b.height, roof_source));
    const Eigen::Rotation2Dd r(b.angle);
    for (int k = 0; k < 400; ++k) {
      const int side = k % 4;
      const double t = 2 * u(rng) - 1;
      Eigen::Vector2d local = side == 0   ? Eigen::Vector2d(t * b.hx, -b.hy)
                              : side == 1 ? Eigen::Vector2d(b.hx, t * b.hy)
                              : side == 2 ? Eigen::Vector2d(t * b.hx, b.hy)
                                          : Eigen::Vector2d(-b.hx, t * b.hy);
      const Eigen::Vector2d p = Eigen::Vector2d(b.x, b.y) + r * local;
      s.points_map.push_back(Eigen::Vector3d(p.x(), p.y(), u(rng) * b.height) +
                             Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
      s.on_ground.push_back(false);
    }
  }
  while (s.on_ground.size() < 5000) {
    // The ground: [-100, 100]^2, and the plaza east of it, [100, 130] x [-15, 15].
    const Eigen::Vector3d p(230 * u(rng) - 100, 200 * u(rng) - 100, noise(rng));
    if (p.x() > 100 && std::abs(p.y()) > 15) continue;
    bool inside = false;
    for (const FeatureMesh& b : s.buildings) {
      // The footprint's box, grown by 2 m, is enough to stay off the buildings.
      Eigen::AlignedBox2d box;
      for (const auto& v : b.vertices) box.extend(v.head<2>());
      inside = inside || box.exteriorDistance(p.head<2>()) < 2.0;
    }
    if (inside) continue;
    s.points_map.push_back(p);
    s.on_ground.push_back(true);
  }
  return s;
}

// A small error of an alignment in the map frame: turned about z and tilted about the ground's
// centre, scaled about it, and shifted horizontally and vertically.
Sim3d SmallError(double vertical_m) {
  Sim3d e;
  e.rotation = (Eigen::AngleAxisd(0.4 * M_PI / 180, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(0.15 * M_PI / 180, Eigen::Vector3d(0.6, 0.8, 0)))
                   .toRotationMatrix();
  e.scale = 1.004;
  e.translation = Eigen::Vector3d(0.8, -0.5, vertical_m);
  return e;
}

double WorstError(const Scene& s, const Sim3d& map_from_sfm, const Sim3d& truth) {
  double worst = 0;
  for (const auto& p : s.points_map) {
    worst = std::max(worst, (map_from_sfm * (truth.Inverse() * p) - p).norm());
  }
  return worst;
}

struct Case {
  LiftedModel model;
  std::vector<Eigen::Vector3d> points_sfm;
  Sim3d truth, initial;
};

// The model: the buildings (walls from their footprints), and a ground lifted from the points as
// the misaligned alignment placed them (so it carries the error); with `plaza`, the plaza east of
// it at the terrain default (the truth) too, else no surface there.
Case MakeCase(const Scene& s, const Sim3d& error, bool plaza) {
  Case c;
  c.truth.scale = 2.5;
  c.truth.rotation =
      Eigen::AngleAxisd(1.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  c.truth.translation = Eigen::Vector3d(10, -20, 5);
  for (const auto& p : s.points_map) c.points_sfm.push_back(c.truth.Inverse() * p);
  c.initial = error * c.truth;
  c.model.meshes = s.buildings;
  c.model.meshes.push_back(Ground(100, 0, error, "points p50"));
  if (plaza) c.model.meshes.push_back(Ground(15, 0, Sim3d(), "terrain default", {115, 0}));
  return c;
}

TEST(IcpTargets, IcpAgainstTheIndependentSurfacesFindsTheTruthWhereEverySurfaceKeepsTheError) {
  const Scene s = MakeScene();
  const Case c = MakeCase(s, SmallError(0.0), /*plaza=*/false);
  const double before_m = WorstError(s, c.initial, c.truth);
  EXPECT_GT(before_m, 1.0);

  const IcpTargets targets =
      SelectIcpTargets(c.model, "campus", std::vector<std::string>{"campus"});
  EXPECT_EQ(targets.left_out.at("ground"), 2);
  const IcpResult selected = RefineByIcp(c.model, targets.weights, c.points_sfm, c.initial);
  const IcpResult every = RefineByIcp(c.model, c.points_sfm, c.initial);
  const double selected_m = WorstError(s, selected.map_from_sfm, c.truth);
  const double every_m = WorstError(s, every.map_from_sfm, c.truth);
  std::cout << "initial " << before_m << " m; ICP against the selection " << selected_m
            << " m, against every surface " << every_m << " m\n";
  EXPECT_TRUE(selected.converged);
  EXPECT_FALSE(selected.vertical_constrained) << "walls alone";
  EXPECT_EQ(selected.used_per_kind.count("ground"), 0u);
  EXPECT_GT(selected.used_per_kind.at("wall"), 1500);
  EXPECT_LT(selected_m, 0.02) << "before " << before_m << " m";
  EXPECT_GT(every_m, 5 * selected_m)
      << "against the ground lifted from its own points, ICP confirms part of its error";
  const double angle_deg =
      Eigen::AngleAxisd(selected.map_from_sfm.rotation * c.truth.rotation.transpose()).angle() *
      180 / M_PI;
  EXPECT_LT(angle_deg, 0.005);
  EXPECT_NEAR(selected.map_from_sfm.scale / c.truth.scale, 1.0, 1e-4);
}

TEST(IcpTargets, TheVerticalOffsetComesFromIndependentGroundOrIsKept) {
  const Scene s = MakeScene();
  // 0.3 m too high: walls alone cannot see it, and keep the ground's mean height where it was.
  const Case walls_only = MakeCase(s, SmallError(0.3), /*plaza=*/false);
  const IcpTargets t1 =
      SelectIcpTargets(walls_only.model, "campus", std::vector<std::string>{"campus"});
  const IcpResult kept =
      RefineByIcp(walls_only.model, t1.weights, walls_only.points_sfm, walls_only.initial);
  EXPECT_FALSE(kept.vertical_constrained);
  double mean_dz_initial = 0, mean_dz_kept = 0;
  int ground = 0;
  for (size_t i = 0; i < s.points_map.size(); ++i) {
    if (!s.on_ground[i]) continue;
    ++ground;
    mean_dz_initial += (walls_only.initial * walls_only.points_sfm[i]).z() - s.points_map[i].z();
    mean_dz_kept += (kept.map_from_sfm * walls_only.points_sfm[i]).z() - s.points_map[i].z();
  }
  mean_dz_initial /= ground;
  mean_dz_kept /= ground;
  EXPECT_NEAR(mean_dz_kept, mean_dz_initial, 0.01);
  EXPECT_NEAR(mean_dz_kept, 0.3, 0.02);

  // A plaza at the terrain default, which is where the ground is: the offset is found.
  const Case with_plaza = MakeCase(s, SmallError(0.3), /*plaza=*/true);
  const IcpTargets t2 =
      SelectIcpTargets(with_plaza.model, "campus", std::vector<std::string>{"campus"});
  EXPECT_EQ(t2.used.at("ground"), 2);
  const IcpResult found =
      RefineByIcp(with_plaza.model, t2.weights, with_plaza.points_sfm, with_plaza.initial);
  EXPECT_TRUE(found.vertical_constrained);
  EXPECT_GT(found.used_per_kind.at("ground"), 30);
  EXPECT_LT(WorstError(s, found.map_from_sfm, with_plaza.truth), 0.02);
}

}  // namespace
}  // namespace geolift::lift
