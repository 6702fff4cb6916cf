// `geolift align NAME --icp`: a first alignment that is off by more than a metre and two degrees
// (GCPs clicked on a shifted, turned map) is refined against the lifted model until it matches the
// generator's exact similarity, and re-lifting with the refined alignment makes the heights that
// came from the points right again.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/geometry.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

Sim3d FromJson(const nlohmann::json& j) {
  Sim3d s;
  s.scale = j["scale"];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) s.rotation(r, c) = j["rotation"][r][c];
    s.translation[r] = j["translation"][r];
  }
  return s;
}

// The largest distance between where `map_from_sfm` puts the scene's points and where they are.
// The points are the exact ones (before the generator's point noise) in the SfM frame.
double WorstPointError(const synth::SynthScene& scene, const Sim3d& map_from_sfm) {
  double worst = 0;
  for (const auto& p : scene.points) {
    worst =
        std::max(worst, (map_from_sfm * scene.sfm_from_map.Apply(p.xyz_map) - p.xyz_map).norm());
  }
  return worst;
}

// gcp.csv with every map coordinate moved by `error` (a similarity in the map frame).
void WritePerturbedGcps(const fs::path& in, const fs::path& out, const Sim3d& error) {
  std::ifstream is(in);
  std::ofstream os(out);
  std::string line;
  std::getline(is, line);
  os << line << "\n";
  while (std::getline(is, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 6u) << line;
    const Eigen::Vector3d map = error * Eigen::Vector3d(v[3], v[4], v[5]);
    os << fmt::format("{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n", v[0], v[1], v[2],
                      map.x(), map.y(), map.z());
  }
}

// Turned by `angle_deg` about a mostly vertical axis through the site's centre, then shifted.
Sim3d SiteError(const synth::SynthScene& scene, double angle_deg, const Eigen::Vector3d& shift_m) {
  const Eigen::Vector2d c2 = 0.5 * (scene.site_min_map + scene.site_max_map);
  const Eigen::Vector3d centre(c2.x(), c2.y(), 0);
  Sim3d e;
  e.rotation =
      Eigen::AngleAxisd(angle_deg * M_PI / 180, Eigen::Vector3d(0.35, -0.25, 0.9).normalized())
          .toRotationMatrix();
  e.translation = centre - e.rotation * centre + shift_m;
  return e;
}

// Buildings' heights from their points only: the top of the roof and facade points (aerial views
// see roofs).
constexpr const char* kPointRules = R"(
rules:
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof: [{points: {cloud: unclassified, percentile: 98, buffer_m: 0.5, min_points: 10}}, {default_m: 10}]
    base: [{default_m: 0}]
  - name: ground
    match: {}
    lift: ground
    height: [{attribute: base_height_m}, {default_m: 0}]
)";

TEST(Icp, RefinesAnAlignmentOffByMetresAndDegreesAndReliftingImprovesPointHeights) {
  TempDir dir;
  synth::SynthOptions o;
  o.seed = 5;
  o.buildings = 8;
  o.cameras = 14;
  o.aerial_cameras = 24;
  o.points_per_building = 600;
  o.roof_point_fraction = 0.4;
  o.ground_points = 900;
  o.raised_plaza = false;
  o.point_noise_sigma_m = 0.02;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir.path(), "test");
  std::ofstream(dir / "rules.yaml") << kPointRules;

  const Sim3d error = SiteError(scene, 2.5, {1.2, -0.9, 0.7});
  WritePerturbedGcps(dir / "gcp.csv", dir / "gcp_off.csv", error);

  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  const nlohmann::json first =
      Json(RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp_off.csv").string(), "--json"}));
  const double before_m = WorstPointError(scene, FromJson(first));
  EXPECT_GT(before_m, 3.0) << "the first alignment is well off";

  // Heights from the misaligned points.
  RunOk(db, {"lift", "--rules", (dir / "rules.yaml").string()});
  // Roof errors of the buildings whose height came from their points and whose roofs the aerial
  // views saw (the others' points stop where the views of their facades did), by polygon id.
  auto roof_errors = [&] {
    std::map<int, double> e;
    for (const auto& p : scene.polygons) {
      if (!p.height_m) continue;
      const auto roof_points =
          std::count_if(scene.points.begin(), scene.points.end(), [&](const synth::SynthPoint& q) {
            return q.polygon_id == p.id && q.surface == synth::Surface::kRoof;
          });
      if (roof_points < 20) continue;
      sql::Connection conn = db.Connect();
      sql::Result row =
          conn.Exec(fmt::format("SELECT roof_height_m, height_source FROM geolift.meshes m JOIN "
                                "geolift.features f ON f.id = m.feature_id "
                                "WHERE f.attributes->>'id' = '{}'",
                                p.id));
      EXPECT_EQ(row.Rows(), 1);
      if (row.Rows() != 1 || row.Text(0, 1).find("points") == std::string::npos) continue;
      e[p.id] = std::abs(row.Double(0, 0) - (p.base_height_m + *p.height_m));
    }
    return e;
  };
  const std::map<int, double> roof_before = roof_errors();

  // ICP against that model, twice with a re-lift between (the loop a user runs).
  const nlohmann::json icp = Json(RunGeolift(db, {"align", "campus", "--icp", "--json"}));
  EXPECT_EQ(icp["method"], "icp");
  const nlohmann::json& d = icp["details"];
  EXPECT_TRUE(d["converged"].get<bool>()) << d.dump();
  EXPECT_GT(d["used_share"].get<double>(), 0.5) << d.dump();
  EXPECT_LT(d["median_distance_after_m"].get<double>(),
            d["median_distance_before_m"].get<double>());
  EXPECT_LT(d["median_distance_after_m"].get<double>(), 0.05) << d.dump();
  const double after_first_m = WorstPointError(scene, FromJson(icp));
  RunOk(db, {"lift", "--rules", (dir / "rules.yaml").string()});
  const nlohmann::json icp2 = Json(RunGeolift(db, {"align", "campus", "--icp", "--json"}));
  const double after_m = WorstPointError(scene, FromJson(icp2));
  EXPECT_LT(after_m, 0.1) << "before " << before_m << " m, after one pass " << after_first_m
                          << " m";
  const Sim3d est = FromJson(icp2);
  const double angle_deg =
      Eigen::AngleAxisd(est.rotation * scene.map_from_sfm.rotation.transpose()).angle() * 180 /
      M_PI;
  EXPECT_LT(angle_deg, 0.03);
  EXPECT_NEAR(est.scale / scene.map_from_sfm.scale, 1.0, 1e-3);

  RunOk(db, {"lift", "--rules", (dir / "rules.yaml").string()});
  const std::map<int, double> roof_after = roof_errors();
  double worst_before = 0, worst_after = 0, sum_before = 0, sum_after = 0;
  int compared = 0;
  for (const auto& [id, after] : roof_after) {
    if (!roof_before.count(id)) continue;
    ++compared;
    worst_before = std::max(worst_before, roof_before.at(id));
    worst_after = std::max(worst_after, after);
    sum_before += roof_before.at(id);
    sum_after += after;
  }
  EXPECT_GE(compared, 2) << "buildings with roofs from points in both lifts";
  EXPECT_GT(worst_before, 1.0) << "misaligned points give wrong roofs";
  EXPECT_LT(worst_after, 0.1) << "worst roof error before " << worst_before << " m";
  EXPECT_LT(sum_after, 0.25 * sum_before) << "sum before " << sum_before << " m";
}

TEST(Icp, RefusesWithoutALiftedModelOrAnAlignment) {
  TempDir dir;
  synth::SynthOptions o;
  o.seed = 3;
  o.buildings = 4;
  o.cameras = 6;
  o.points_per_building = 200;
  o.ground_points = 300;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir.path(), "test");
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  const std::string before = db.Fingerprint();
  CliResult r = RunGeolift(db, {"align", "campus", "--icp"});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("align"), std::string::npos) << r.err;
  EXPECT_EQ(db.Fingerprint(), before);
  RunOk(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string()});
  const std::string aligned = db.Fingerprint();
  r = RunGeolift(db, {"align", "campus", "--icp"});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("lift"), std::string::npos) << r.err;
  EXPECT_EQ(db.Fingerprint(), aligned);
  r = RunGeolift(db, {"align", "campus", "--icp", "--gcp", (dir / "gcp.csv").string()});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(db.Fingerprint(), aligned);
}

}  // namespace
}  // namespace geolift
