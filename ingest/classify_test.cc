// The ground filter and the map's classes on synthetic terrain with exact truth: a sloped, rolling
// ground with a canal, mapped buildings (one wider than the filter's largest window, one with a
// passage at ground level inside its footprint), an unmapped building, and trees; sampled once as
// airborne lidar would (roofs, crowns, ground between) and once as a ground-level SfM cloud would
// (mostly facades, a few ground points, some facades seen only from 2 m up), and a building whose
// facades are seen only from 4 m up with no ground near it, which only its footprint tells apart.
#include "ingest/classify.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"

namespace geolift::ingest {
namespace {

enum class Truth { kGround, kWater, kBuilding, kUnmappedBuilding, kTree };

struct Box {
  double x0, y0, x1, y1, height_m;
  bool mapped = true;
  bool contains(double x, double y) const { return x >= x0 && x <= x1 && y >= y0 && y <= y1; }
  MapPolygon polygon() const { return {{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}}; }
};

double GroundZ(double x, double y) { return 0.03 * x + 0.02 * y + 0.8 * std::sin(x / 30.0); }

struct Scene {
  std::vector<Box> buildings = {
      {20, 20, 45, 35, 12},
      {60, 20, 80, 60, 20},
      {100, 100, 170, 170, 15},      // 70 m wide: more than twice the largest window (18 m)
      {30, 120, 42, 132, 9, false},  // not on the map
  };
  // A passage through the first building, at ground level but inside its footprint.
  Box passage = {30, 20, 34, 35, 0};
  // A canal along y in [75, 85], 1.5 m below the ground, mapped as water.
  double canal_y0 = 75, canal_y1 = 85, canal_depth_m = 1.5;
  std::vector<Eigen::Vector2d> trees = {{10, 60}, {50, 90}, {90, 80}, {180, 40}, {15, 180}};
  double tree_radius_m = 3, tree_centre_m = 6;

  bool InCanal(double y) const { return y >= canal_y0 && y <= canal_y1; }
  double TerrainZ(double x, double y) const {
    return GroundZ(x, y) - (InCanal(y) ? canal_depth_m : 0.0);
  }
  const Box* BuildingAt(double x, double y) const {
    for (const Box& b : buildings)
      if (b.contains(x, y) && !(&b == &buildings[0] && passage.contains(x, y))) return &b;
    return nullptr;
  }
  double RoofZ(const Box& b) const {
    return GroundZ((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2) + b.height_m;
  }
  ClassifyInput Map() const {
    ClassifyInput in;
    for (const Box& b : buildings)
      if (b.mapped) in.buildings.push_back(b.polygon());
    in.water.push_back({{{-10, canal_y0}, {210, canal_y0}, {210, canal_y1}, {-10, canal_y1}}});
    return in;
  }
};

struct Cloud {
  ClassifyInput input;
  std::vector<Truth> truth;
  std::vector<double> height_m;  // above the terrain
  void Add(const Eigen::Vector3d& p, Truth t, double terrain_z) {
    input.xyz.push_back(p);
    truth.push_back(t);
    height_m.push_back(p.z() - terrain_z);
  }
};

// Airborne lidar: 4 points per m^2 from above; roofs for buildings, crowns for trees (a third of
// the shots through a crown reach the ground).
Cloud LidarCloud(const Scene& s, uint32_t seed) {
  Cloud c;
  c.input = s.Map();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.03);
  for (int k = 0; k < 200 * 200 * 4; ++k) {
    const double x = 200 * u(rng), y = 200 * u(rng);
    const double ground = s.TerrainZ(x, y);
    if (const Box* b = s.BuildingAt(x, y)) {
      c.Add({x, y, s.RoofZ(*b) + noise(rng)},
            b->mapped ? Truth::kBuilding : Truth::kUnmappedBuilding, ground);
      continue;
    }
    bool crown = false;
    for (const Eigen::Vector2d& t : s.trees) {
      const double d2 = (Eigen::Vector2d(x, y) - t).squaredNorm();
      if (d2 < s.tree_radius_m * s.tree_radius_m && u(rng) > 0.33) {
        const double top = std::sqrt(s.tree_radius_m * s.tree_radius_m - d2);
        c.Add({x, y, GroundZ(t.x(), t.y()) + s.tree_centre_m + top * u(rng)}, Truth::kTree, ground);
        crown = true;
        break;
      }
    }
    if (crown) continue;
    c.Add({x, y, ground + noise(rng)}, s.InCanal(y) ? Truth::kWater : Truth::kGround, ground);
  }
  return c;
}

// A ground-level SfM cloud: dense facade points (5 cm off the wall line), a few ground points
// (0.1 per m^2), some crown points; two facades seen only from 2 m up.
Cloud SfmCloud(const Scene& s, uint32_t seed) {
  Cloud c;
  c.input = s.Map();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.05);
  for (size_t bi = 0; bi < s.buildings.size(); ++bi) {
    const Box& b = s.buildings[bi];
    if (!b.mapped) continue;
    const Eigen::Vector2d corners[4] = {{b.x0, b.y0}, {b.x1, b.y0}, {b.x1, b.y1}, {b.x0, b.y1}};
    for (int e = 0; e < 4; ++e) {
      const Eigen::Vector2d a = corners[e], d = corners[(e + 1) % 4] - a;
      const double bottom = (bi == 1 && e < 2) ? 2.0 : 0.0;  // occluded at the base
      const int n = static_cast<int>(d.norm() * b.height_m * 3);
      for (int k = 0; k < n; ++k) {
        const Eigen::Vector2d p = a + d * u(rng) + Eigen::Vector2d(noise(rng), noise(rng));
        if (bi == 0 && s.passage.contains(p.x(), p.y())) continue;
        const double ground = GroundZ(p.x(), p.y());
        const double top = s.RoofZ(b);
        const double z = ground + bottom + (top - ground - bottom) * u(rng);
        c.Add({p.x(), p.y(), z}, Truth::kBuilding, ground);
      }
    }
  }
  for (int k = 0; k < static_cast<int>(200 * 200 * 0.1); ++k) {
    const double x = 200 * u(rng), y = 200 * u(rng);
    if (s.BuildingAt(x, y)) continue;
    const double ground = s.TerrainZ(x, y);
    c.Add({x, y, ground + noise(rng)}, s.InCanal(y) ? Truth::kWater : Truth::kGround, ground);
  }
  for (const Eigen::Vector2d& t : s.trees) {
    for (int k = 0; k < 200; ++k) {
      const double a = 2 * M_PI * u(rng), r = s.tree_radius_m * std::sqrt(u(rng));
      const double x = t.x() + r * std::cos(a), y = t.y() + r * std::sin(a);
      c.Add({x, y, GroundZ(t.x(), t.y()) + s.tree_centre_m + (2 * u(rng) - 1) * 2.5}, Truth::kTree,
            s.TerrainZ(x, y));
    }
  }
  return c;
}

struct Tally {
  int64_t n = 0, hit = 0;
  void Add(bool ok) { ++n, hit += ok; }
  double share() const { return n ? static_cast<double>(hit) / n : 0; }
};

TEST(ClassifyPoints, LidarOverSlopedGroundWithMappedAndUnmappedBuildingsAndTrees) {
  const Scene scene;
  const Cloud cloud = LidarCloud(scene, 7);
  const ClassifyResult r = ClassifyPoints(cloud.input, GroundFilterOptions{});
  ASSERT_EQ(r.classification.size(), cloud.input.xyz.size());
  ASSERT_TRUE(r.has_ground);
  Tally ground, water, building, unmapped, tree, overall;
  for (size_t i = 0; i < cloud.truth.size(); ++i) {
    const uint8_t c = r.classification[i];
    switch (cloud.truth[i]) {
      case Truth::kGround:
        ground.Add(c == kGround);
        break;
      case Truth::kWater:
        water.Add(c == kWater);
        break;
      case Truth::kBuilding:
        building.Add(c == kBuilding);
        break;
      case Truth::kUnmappedBuilding:
        unmapped.Add(c != kGround && c != kWater);
        break;
      case Truth::kTree:
        tree.Add(c == kUnclassified);
        break;
    }
    overall.Add((c == kGround) == (cloud.truth[i] == Truth::kGround));
  }
  EXPECT_GE(ground.share(), 0.99) << ground.n;
  EXPECT_GE(water.share(), 0.99) << water.n;
  EXPECT_GE(building.share(), 0.99) << building.n;  // the 70 m wide roof included
  EXPECT_GE(unmapped.share(), 0.99) << unmapped.n;  // found by the opening, without the map
  EXPECT_GE(tree.share(), 0.99) << tree.n;
  EXPECT_GE(overall.share(), 0.99);
  // The passage inside the first footprint is ground: at the footprint's ground level.
  Tally passage;
  for (size_t i = 0; i < cloud.truth.size(); ++i) {
    const Eigen::Vector3d& p = cloud.input.xyz[i];
    if (scene.passage.contains(p.x(), p.y()) && cloud.truth[i] == Truth::kGround)
      passage.Add(r.classification[i] == kGround);
  }
  EXPECT_GT(passage.n, 100);
  EXPECT_GE(passage.share(), 0.99);
}

TEST(ClassifyPoints, WithoutTheMapAWideRoofPassesForGround) {
  // What the footprints are for: a roof more than twice the largest window is a plateau the
  // opening cannot remove.
  const Scene scene;
  Cloud cloud = LidarCloud(scene, 7);
  cloud.input.buildings.clear();
  const ClassifyResult r = ClassifyPoints(cloud.input, GroundFilterOptions{});
  Tally wide_roof_ground;
  for (size_t i = 0; i < cloud.truth.size(); ++i) {
    const Eigen::Vector3d& p = cloud.input.xyz[i];
    if (cloud.truth[i] == Truth::kBuilding && scene.buildings[2].contains(p.x(), p.y()))
      wide_roof_ground.Add(r.classification[i] == kGround);
  }
  EXPECT_GT(wide_roof_ground.share(), 0.5);
}

TEST(ClassifyPoints, GroundLevelSfmWithMostlyFacadePoints) {
  const Scene scene;
  const Cloud cloud = SfmCloud(scene, 11);
  int64_t facade = 0;
  for (Truth t : cloud.truth) facade += t == Truth::kBuilding;
  ASSERT_GT(facade, static_cast<int64_t>(0.7 * cloud.truth.size())) << "mostly facades";
  const ClassifyResult r = ClassifyPoints(cloud.input, GroundFilterOptions{});
  ASSERT_TRUE(r.has_ground);
  Tally ground, facade_above, facade_low_not_unclassified, tree, overall;
  for (size_t i = 0; i < cloud.truth.size(); ++i) {
    const uint8_t c = r.classification[i];
    const double h = cloud.height_m[i];
    switch (cloud.truth[i]) {
      case Truth::kGround:
        ground.Add(c == kGround);
        break;
      case Truth::kWater:
        ground.Add(c == kWater);
        break;
      case Truth::kBuilding:
        // The lowest half metre of a facade is within the ground's threshold: ground or building.
        if (h > 0.75)
          facade_above.Add(c == kBuilding);
        else
          facade_low_not_unclassified.Add(c == kGround || c == kBuilding);
        break;
      case Truth::kTree:
        tree.Add(c == kUnclassified);
        break;
      default:
        break;
    }
    if (cloud.truth[i] != Truth::kBuilding || h > 0.75)
      overall.Add((c == kGround || c == kWater) ==
                  (cloud.truth[i] == Truth::kGround || cloud.truth[i] == Truth::kWater));
  }
  EXPECT_GE(ground.share(), 0.98) << ground.n;
  EXPECT_GE(facade_above.share(), 0.99) << facade_above.n;
  EXPECT_GE(facade_low_not_unclassified.share(), 0.95) << facade_low_not_unclassified.n;
  EXPECT_GE(tree.share(), 0.98) << tree.n;
  EXPECT_GE(overall.share(), 0.99);
}

TEST(ClassifyPoints, FootprintsKeepFacadesSeenFromAboveTheirBaseOutOfTheGround) {
  // A 20 m building whose facades are seen only from 4 m up (parked cars, hedges), and ground
  // points only beyond 25 m of it (more than the largest window): the opening alone cannot tell
  // the facades' lowest points from terrain, the footprint can.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.05);
  ClassifyInput in;
  const double x0 = 90, y0 = 90, side = 20, height_m = 15;
  in.buildings.push_back({{{x0, y0}, {x0 + side, y0}, {x0 + side, y0 + side}, {x0, y0 + side}}});
  std::vector<bool> facade;
  for (int k = 0; k < 20000; ++k) {
    const double t = 4 * side * u(rng);
    const int e = static_cast<int>(t / side);
    const double s = t - e * side;
    const double x = e == 0 ? x0 + s : e == 1 ? x0 + side : e == 2 ? x0 + side - s : x0;
    const double y = e == 0 ? y0 : e == 1 ? y0 + s : e == 2 ? y0 + side : y0 + side - s;
    in.xyz.emplace_back(x + noise(rng), y + noise(rng),
                        GroundZ(x, y) + 4 + (height_m - 4) * u(rng));
    facade.push_back(true);
  }
  for (int k = 0; k < 4000; ++k) {
    const double x = 200 * u(rng), y = 200 * u(rng);
    if (std::abs(x - (x0 + side / 2)) < side / 2 + 25 &&
        std::abs(y - (y0 + side / 2)) < side / 2 + 25)
      continue;
    in.xyz.emplace_back(x, y, GroundZ(x, y) + noise(rng));
    facade.push_back(false);
  }
  auto facade_ground_share = [&](const ClassifyResult& r) {
    int64_t n = 0, ground = 0;
    for (size_t i = 0; i < facade.size(); ++i) {
      if (!facade[i]) continue;
      ++n;
      ground += r.classification[i] == kGround;
    }
    return static_cast<double>(ground) / n;
  };
  const ClassifyResult with_map = ClassifyPoints(in, GroundFilterOptions{});
  EXPECT_EQ(facade_ground_share(with_map), 0.0);
  int64_t building = 0, ground_ok = 0, ground_n = 0;
  for (size_t i = 0; i < facade.size(); ++i) {
    if (facade[i]) {
      building += with_map.classification[i] == kBuilding;
    } else {
      ++ground_n;
      ground_ok += with_map.classification[i] == kGround;
    }
  }
  EXPECT_EQ(building, 20000);
  EXPECT_GE(ground_ok, 0.99 * ground_n);
  ClassifyInput no_map = in;
  no_map.buildings.clear();
  EXPECT_GT(facade_ground_share(ClassifyPoints(no_map, GroundFilterOptions{})), 0.02)
      << "without the footprint the facades' lowest points pass for terrain";
}

// A street-level SfM walk past a 40 m x 20 m building of 15 m: lower-facade points (2-15 m up)
// whose depth errors put them up to 3 m outside the footprint, a few points at the wall's foot,
// and ground points only beyond 20 m of it (the walk's side of the street) on the sloped terrain.
struct FacadeWalk {
  ClassifyInput input;
  std::vector<bool> pushed_out;  // a facade point 2 m or more up, outside the footprint
  std::vector<bool> ground;      // a true ground point (the foot's included)
};

FacadeWalk PushedOutFacades(bool ground_points) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.05);
  FacadeWalk w;
  const double x0 = 80, y0 = 90, sx = 40, sy = 20;
  w.input.buildings.push_back({{{x0, y0}, {x0 + sx, y0}, {x0 + sx, y0 + sy}, {x0, y0 + sy}}});
  auto add = [&](const Eigen::Vector3d& p, bool pushed, bool ground) {
    w.input.xyz.push_back(p);
    w.pushed_out.push_back(pushed);
    w.ground.push_back(ground);
  };
  // Along the south and north walls, pushed out (towards the street) by up to 3 m.
  for (int k = 0; k < 4000; ++k) {
    const bool south = k % 2 == 0;
    const double x = x0 + sx * u(rng), out = 3 * u(rng) * u(rng) + noise(rng);
    const double y = south ? y0 - out : y0 + sy + out;
    const double z = GroundZ(x, south ? y0 : y0 + sy) + 2 + 13 * u(rng);
    add({x, y, z}, out > 0, false);
  }
  // The foot of the walls: points at the ground on the wall line.
  for (int k = 0; k < 100; ++k) {
    const bool south = k % 2 == 0;
    const double x = x0 + sx * u(rng), y = south ? y0 + noise(rng) : y0 + sy + noise(rng);
    add({x, y, GroundZ(x, y) + 0.3 * u(rng)}, false, true);
  }
  if (ground_points) {
    for (int k = 0; k < 1500; ++k) {
      const double x = 200 * u(rng), y = 200 * u(rng);
      if (std::abs(x - (x0 + sx / 2)) < sx / 2 + 20 && std::abs(y - (y0 + sy / 2)) < sy / 2 + 20)
        continue;
      add({x, y, GroundZ(x, y) + noise(rng)}, false, true);
    }
  }
  return w;
}

// Of the points `which` picks, the share classified as `code`.
double ShareOf(const FacadeWalk& w, const ClassifyResult& r, const std::vector<bool>& which,
               uint8_t code) {
  int64_t n = 0, hit = 0;
  for (size_t i = 0; i < which.size(); ++i) {
    if (!which[i]) continue;
    ++n;
    hit += r.classification[i] == code;
  }
  return n ? static_cast<double>(hit) / n : 0.0;
}

TEST(ClassifyPoints, FacadePointsPushedOutOfTheirFootprintDoNotSeedTheGround) {
  const FacadeWalk w = PushedOutFacades(true);
  const ClassifyResult r = ClassifyPoints(w.input, GroundFilterOptions{});
  ASSERT_TRUE(r.has_ground);
  EXPECT_EQ(ShareOf(w, r, w.pushed_out, kGround), 0.0);
  EXPECT_GE(ShareOf(w, r, w.ground, kGround), 0.99);
  // The points 2 m and more up within a metre of the wall are building.
  std::vector<bool> near_wall(w.ground.size());
  for (size_t i = 0; i < near_wall.size(); ++i) {
    const double y = w.input.xyz[i].y();
    near_wall[i] = w.pushed_out[i] && std::max(90 - y, y - 110) <= 0.9;
  }
  EXPECT_GE(ShareOf(w, r, near_wall, kBuilding), 0.99);
  // The filter without the facade band: the opening keeps the lowest of the pushed-out points
  // as terrain (the nearest ground is 20 m off, a rise the slope allows).
  GroundFilterOptions no_band;
  no_band.facade_band_m = 0;
  EXPECT_GT(ShareOf(w, ClassifyPoints(w.input, no_band), w.pushed_out, kGround), 0.01);
}

TEST(ClassifyPoints, LidarGroundBesideTheFacadesStillSeeds) {
  // Dense ground up to the walls (lidar, or SfM that sees the pavement): the band's points stand
  // on the ground found beyond it and seed it; the facade's points above them do not.
  const Scene scene;
  const Cloud cloud = LidarCloud(scene, 7);
  GroundFilterOptions no_band;
  no_band.facade_band_m = 0;
  const ClassifyResult band = ClassifyPoints(cloud.input, GroundFilterOptions{});
  const ClassifyResult plain = ClassifyPoints(cloud.input, no_band);
  EXPECT_GT(band.band_points, 1000);
  int64_t same = 0;
  for (size_t i = 0; i < band.classification.size(); ++i)
    same += band.classification[i] == plain.classification[i];
  EXPECT_GE(same, static_cast<int64_t>(0.999 * band.classification.size()));
}

TEST(ClassifyPoints, GroundLevelCamerasAreGroundSamples) {
  // No ground points at all but the walls' feet (which never seed): the walk's cameras, 1.6 m
  // above the streets on either side, give the ground; an aerial camera (50 m up) and one inside
  // the footprint give none.
  FacadeWalk w = PushedOutFacades(false);
  for (int k = 0; k < 20; ++k) {
    const double x = 75 + 5 * (k % 10), y = k < 10 ? 70 : 130;
    w.input.cameras.emplace_back(x, y, GroundZ(x, y) + 1.6);
  }
  w.input.cameras.emplace_back(100, 60, 50.0);
  w.input.cameras.emplace_back(100, 100, GroundZ(100, 100) + 1.6);
  const ClassifyResult r = ClassifyPoints(w.input, GroundFilterOptions{});
  ASSERT_TRUE(r.has_ground);
  EXPECT_EQ(r.ground_cameras, 20);
  EXPECT_EQ(ShareOf(w, r, w.pushed_out, kGround), 0.0);
  EXPECT_GE(ShareOf(w, r, w.ground, kGround), 0.95);
  GroundFilterOptions no_cameras;
  no_cameras.camera_eye_height_m = 0;
  const ClassifyResult without = ClassifyPoints(w.input, no_cameras);
  EXPECT_EQ(without.ground_cameras, 0);
  EXPECT_GT(ShareOf(w, without, w.pushed_out, kGround), 0.01)
      << "without the cameras the lowest facade points are all there is to seed the ground";
}

TEST(ClassifyPoints, StrayPointsFarOffDoNotBlowUpTheGrid) {
  // An SfM model with a few points 1,000 km off: the site is classified as without them, and they
  // stay unclassified.
  const Scene scene;
  Cloud cloud = LidarCloud(scene, 7);
  const ClassifyResult plain = ClassifyPoints(cloud.input, GroundFilterOptions{});
  const size_t n = cloud.input.xyz.size();
  for (int k = 0; k < 10; ++k) cloud.input.xyz.emplace_back(1e6 + k, -1e6, 0.0);
  const ClassifyResult r = ClassifyPoints(cloud.input, GroundFilterOptions{});
  ASSERT_EQ(r.classification.size(), n + 10);
  int64_t same = 0;
  for (size_t i = 0; i < n; ++i) same += r.classification[i] == plain.classification[i];
  EXPECT_GE(same, static_cast<int64_t>(0.99 * n));
  for (size_t i = n; i < n + 10; ++i) EXPECT_EQ(r.classification[i], kUnclassified);
}

TEST(ClassifyPoints, NoGroundAnywhere) {
  // Only roof points inside a footprint: nothing can seed the ground, nothing is called ground.
  ClassifyInput in;
  in.buildings.push_back({{{0, 0}, {10, 0}, {10, 10}, {0, 10}}});
  for (int i = 0; i < 100; ++i) in.xyz.emplace_back(0.5 + i % 10, 0.5 + i / 10, 12.0);
  const ClassifyResult r = ClassifyPoints(in, GroundFilterOptions{});
  EXPECT_FALSE(r.has_ground);
  for (uint8_t c : r.classification) EXPECT_EQ(c, kUnclassified);
}

TEST(ClassifyPoints, OptionsAreChecked) {
  GroundFilterOptions o;
  o.cell_m = 0;
  EXPECT_THROW(o.Check(), UsageError);
  o = {};
  o.max_window_m = 0.5;
  EXPECT_THROW(o.Check(), UsageError);
  o = {};
  o.elevation_threshold_m = -1;
  EXPECT_THROW(o.Check(), UsageError);
  o = {};
  o.facade_band_rise_m = -0.5;
  EXPECT_THROW(o.Check(), UsageError);
  o = {};
  o.camera_search_m = 0;
  EXPECT_THROW(o.Check(), UsageError);
  EXPECT_NO_THROW(GroundFilterOptions{}.Check());
}

TEST(CompareGround, CountsGroundDecisionsOverPointsWithASourceClass) {
  const std::vector<uint8_t> ours = {2, 2, 6, 1, 9, 2};
  const std::vector<int16_t> source = {2, 6, 6, 2, 9, -1};
  const GroundAgreement a = CompareGround(ours, source);
  EXPECT_EQ(a.compared, 5);
  EXPECT_EQ(a.agreeing, 3);  // 2/2, 6/6 and 9/9 agree; 2/6 and 1/2 do not
}

}  // namespace
}  // namespace geolift::ingest
