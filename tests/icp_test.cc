// `geolift align NAME --icp`: a first alignment that is off by more than a metre and two degrees
// (GCPs clicked on a shifted, turned map) is refined against the lifted model until it matches the
// generator's exact similarity, and re-lifting with the refined alignment makes the heights that
// came from the points right again.
#include "lift/icp.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "core/geometry.h"
#include "lift/lift_db.h"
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

// Buildings' heights from their points only: the top of the roof and facade points of any class
// (aerial views see roofs).
constexpr const char* kPointRules = R"(
rules:
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof: [{points: {cloud: any, percentile: 98, buffer_m: 0.5, min_points: 10}}, {default_m: 10}]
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

// The largest distance between where `map_from_sfm` and the truth put the corners of the site
// (at the ground, and with `top_m`, also at that height).
double EdgeError(const synth::SynthScene& scene, const Sim3d& map_from_sfm, double top_m = 0) {
  double worst = 0;
  for (double z : {0.0, top_m}) {
    for (double x : {scene.site_min_map.x(), scene.site_max_map.x()}) {
      for (double y : {scene.site_min_map.y(), scene.site_max_map.y()}) {
        const Eigen::Vector3d corner(x, y, z);
        worst = std::max(worst, (map_from_sfm * scene.sfm_from_map.Apply(corner) - corner).norm());
      }
    }
  }
  return worst;
}

double AngleToTruthDeg(const synth::SynthScene& scene, const Sim3d& map_from_sfm) {
  return Eigen::AngleAxisd(map_from_sfm.rotation * scene.map_from_sfm.rotation.transpose())
             .angle() *
         180 / M_PI;
}

// Five ground-level building corners spread over the site (the one nearest each site corner and
// the one nearest the centre), clicked on a 2D map with an independent error of sigma_m per
// horizontal coordinate (a seeded normal): sfm_x,sfm_y,sfm_z,map_x,map_y and map_z empty.
void WriteClickedGcps(const synth::SynthScene& scene, double sigma_m, uint64_t seed,
                      const fs::path& out) {
  std::vector<Eigen::Vector2d> feet;
  for (const auto& p : scene.polygons) {
    if (!p.IsBuilding() || p.base_height_m != 0) continue;
    for (const auto& c : p.exterior) feet.push_back(c);
  }
  const Eigen::Vector2d lo = scene.site_min_map, hi = scene.site_max_map;
  std::vector<Eigen::Vector2d> picked;
  for (const Eigen::Vector2d& target :
       {lo, Eigen::Vector2d(hi.x(), lo.y()), hi, Eigen::Vector2d(lo.x(), hi.y()),
        Eigen::Vector2d(0.5 * (lo + hi))}) {
    const auto best = std::min_element(feet.begin(), feet.end(), [&](const auto& a, const auto& b) {
      return (a - target).norm() < (b - target).norm();
    });
    if (std::find(picked.begin(), picked.end(), *best) == picked.end()) picked.push_back(*best);
  }
  ASSERT_EQ(picked.size(), 5u);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> click(0.0, sigma_m);
  std::ofstream os(out);
  os << "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n";
  for (const Eigen::Vector2d& c : picked) {
    const Eigen::Vector3d sfm = scene.sfm_from_map.Apply(Eigen::Vector3d(c.x(), c.y(), 0));
    const double dx = click(rng), dy = click(rng);
    os << fmt::format("{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},\n", sfm.x(), sfm.y(), sfm.z(),
                      c.x() + dx, c.y() + dy);
  }
}

// Every third building without a height attribute (neither height_m nor levels).
int StripHeights(const fs::path& geojson) {
  nlohmann::json map;
  std::ifstream(geojson) >> map;
  int building = 0, stripped = 0;
  for (auto& f : map["features"]) {
    auto& props = f["properties"];
    if (props.value("class", "") != "building") continue;
    if (building++ % 3 != 0) continue;
    props.erase("height_m");
    props.erase("levels");
    ++stripped;
  }
  std::ofstream(geojson) << map.dump();
  return stripped;
}

// Defect 3 of issue 12: GCPs clicked with 1 m error, the model lifted from the misaligned points
// (the ground, and the roofs of the buildings without a height attribute, come from them), then
// `align --icp`. The SfM points lie on facades and the ground only. ICP against the surfaces that
// do not come from these points (the walls), alternating with re-lifts, ends within 5 cm at the
// site's corners and 0.05 degrees of the truth; a second run stays there.
TEST(Icp, LoopAgainstSurfacesNotLiftedFromThePointsRemovesTheGcpError) {
  TempDir dir;
  synth::SynthOptions o;
  o.seed = 11;
  o.buildings = 10;
  o.cameras = 30;
  o.aerial_cameras = 0;  // ground-level views: facades and the ground, no roof
  o.points_per_building = 3000;
  o.ground_points = 3000;
  o.raised_plaza = false;
  o.point_noise_sigma_m = 0.02;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir.path(), "test");
  const int stripped = StripHeights(dir / "map.geojson");
  EXPECT_GE(stripped, 3);
  WriteClickedGcps(scene, 1.0, 12, dir / "gcp_clicked.csv");
  double top_m = 0;
  for (const auto& p : scene.polygons) {
    if (p.height_m) top_m = std::max(top_m, p.base_height_m + *p.height_m);
  }

  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  // The clicks' accuracy given: the studentised test keeps all five (issue 12's defect 2).
  const nlohmann::json gcp =
      Json(RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp_clicked.csv").string(),
                           "--gcp-sigma", "1", "--json"}));
  EXPECT_TRUE(gcp["dropped_line"].is_null()) << gcp.dump();
  const double gcp_edge_m = EdgeError(scene, FromJson(gcp));
  const double gcp_deg = AngleToTruthDeg(scene, FromJson(gcp));
  {
    const Eigen::Vector3d c(0.5 * (scene.site_min_map.x() + scene.site_max_map.x()),
                            0.5 * (scene.site_min_map.y() + scene.site_max_map.y()), 0);
    const Eigen::Vector3d e = FromJson(gcp) * scene.sfm_from_map.Apply(c) - c;
    std::cout << fmt::format("  GCP error at the site's centre: [{:.4f}, {:.4f}, {:.4f}] m\n",
                             e.x(), e.y(), e.z());
  }
  EXPECT_GT(gcp_edge_m, 0.3) << "the clicked GCPs leave the alignment well off";

  RunOk(db, {"lift"});
  {
    sql::Connection conn = db.Connect();
    sql::Result r = conn.Exec(
        "SELECT count(*) FILTER (WHERE (m.height_source LIKE 'points%' OR m.height_source LIKE "
        "'facade top%' OR m.height_source LIKE 'roof points%') AND m.solid) FROM geolift.meshes m");
    EXPECT_GE(r.Int(0, 0), 3) << "roofs from the misaligned points";
  }

  // One refine by the library on the model the lift stored: with every surface a target (the ICP
  // of before: the ground and the point roofs were lifted from these misaligned points), and with
  // the selection.
  double every_edge_m = 0, every_deg = 0, selected_edge_m = 0;
  {
    sql::Connection conn = db.Connect();
    conn.Exec("SET search_path = geolift, public");
    const lift::LiftedModel model = lift::LoadModel(conn);
    sql::Result r = conn.Exec(
        "SELECT x, y, z FROM sfm_point_rows p JOIN reconstructions r ON r.id = p.recon_id "
        "WHERE r.name = 'campus'");
    std::vector<Eigen::Vector3d> points_sfm;
    for (int i = 0; i < r.Rows(); ++i)
      points_sfm.emplace_back(r.Double(i, 0), r.Double(i, 1), r.Double(i, 2));
    const lift::IcpResult every = lift::RefineByIcp(model, points_sfm, FromJson(gcp));
    const lift::IcpTargets targets =
        lift::SelectIcpTargets(model, "campus", std::vector<std::string>{"campus"});
    const lift::IcpResult selected =
        lift::RefineByIcp(model, targets.weights, points_sfm, FromJson(gcp));
    every_edge_m = EdgeError(scene, every.map_from_sfm);
    every_deg = AngleToTruthDeg(scene, every.map_from_sfm);
    selected_edge_m = EdgeError(scene, selected.map_from_sfm);
    std::cout << fmt::format(
        "one refine against every surface: {:.3f} m, {:.4f} deg ({} iterations{}); against the "
        "selection: {:.4f} m, {:.5f} deg\n",
        every_edge_m, every_deg, every.iterations, every.converged ? "" : ", not converged",
        selected_edge_m, AngleToTruthDeg(scene, selected.map_from_sfm));
  }
  // Since the lift takes the ground from ground points only (issue 12), every surface as a target
  // no longer confirms the GCPs' error as it did (2.0 m); the selection must still remove it.
  EXPECT_LT(selected_edge_m, 0.05);
  EXPECT_LT(every_edge_m, 0.5 * gcp_edge_m);

  const nlohmann::json icp = Json(RunGeolift(db, {"align", "campus", "--icp", "--json"}));
  EXPECT_EQ(icp["method"], "icp");
  const nlohmann::json& d = icp["details"];
  for (const char* key :
       {"refined_from", "iterations", "converged", "points", "used", "used_share",
        "median_distance_before_m", "median_distance_after_m", "rms_before_m", "rms_after_m"}) {
    EXPECT_TRUE(d.contains(key)) << key;
  }
  EXPECT_EQ(d["refined_from"].get<std::string>().rfind("gcp", 0), 0u) << d.dump();
  ASSERT_TRUE(d["rounds"].is_array());
  ASSERT_GE(d["rounds"].size(), 2u) << "the first round moves the alignment: another follows";
  EXPECT_TRUE(d["loop_converged"].get<bool>()) << d.dump();
  EXPECT_LT(d["rounds"].back()["change_m"].get<double>(), d["tolerance_m"].get<double>());
  for (const auto& r : d["rounds"]) {
    for (const char* key :
         {"iterations", "converged", "median_distance_before_m", "median_distance_after_m",
          "rms_before_m", "rms_after_m", "change_m", "change_deg"}) {
      EXPECT_TRUE(r.contains(key)) << key << " in " << r.dump();
    }
  }
  // Targets: the walls and the roofs from attributes; the ground and the point roofs left out.
  EXPECT_GT(d["target_triangles"].value("wall", 0), 0) << d.dump();
  EXPECT_GT(d["target_triangles"].value("roof", 0), 0) << d.dump();
  EXPECT_GT(d["left_out_triangles"].value("ground", 0), 0) << d.dump();
  EXPECT_GT(d["left_out_triangles"].value("roof", 0), 0) << d.dump();
  EXPECT_EQ(d["lift_point_sources"], nlohmann::json::array({"campus"}));

  const Sim3d est = FromJson(icp);
  const double icp_edge_m = EdgeError(scene, est);
  const double icp_top_m = EdgeError(scene, est, top_m);
  const double icp_deg = AngleToTruthDeg(scene, est);
  std::cout << fmt::format(
      "GCPs: {:.3f} m at the site's corners, {:.4f} deg; ICP loop ({} rounds): {:.4f} m "
      "({:.4f} m up to {:.0f} m), {:.5f} deg\n",
      gcp_edge_m, gcp_deg, d["rounds"].size(), icp_edge_m, icp_top_m, top_m, icp_deg);
  {
    const Eigen::Vector3d c(0.5 * (scene.site_min_map.x() + scene.site_max_map.x()),
                            0.5 * (scene.site_min_map.y() + scene.site_max_map.y()), 0);
    const Eigen::Vector3d e = est * scene.sfm_from_map.Apply(c) - c;
    auto tilt_deg = [&](const Sim3d& s) {
      const Eigen::Vector3d up = s.rotation.transpose() * Eigen::Vector3d::UnitZ();
      const Eigen::Vector3d up_true =
          scene.map_from_sfm.rotation.transpose() * Eigen::Vector3d::UnitZ();
      return std::acos(std::clamp(up.dot(up_true), -1.0, 1.0)) * 180 / M_PI;
    };
    std::cout << fmt::format(
        "  error at the site's centre: [{:.4f}, {:.4f}, {:.4f}] m; tilt {:.5f} deg (GCPs {:.5f})\n",
        e.x(), e.y(), e.z(), tilt_deg(est), tilt_deg(FromJson(gcp)));
  }
  EXPECT_LT(icp_edge_m, 0.05) << "from " << gcp_edge_m << " m";
  EXPECT_LT(icp_deg, 0.05) << "from " << gcp_deg << " deg";
  EXPECT_NEAR(est.scale / scene.map_from_sfm.scale, 1.0, 2e-4);

  // The stored state is the last round's: the current alignment is the one printed, and the
  // meshes were lifted from the points it positioned (a fresh lift changes no mesh).
  {
    sql::Connection conn = db.Connect();
    sql::Result cur =
        conn.Exec("SELECT a.id, a.method FROM geolift.alignments a WHERE a.is_current");
    ASSERT_EQ(cur.Rows(), 1);
    EXPECT_EQ(cur.Int(0, 0), icp["alignment_id"].get<int64_t>());
  }
  auto meshes = [&] {
    sql::Connection conn = db.Connect();
    return std::string(conn.Exec("SELECT md5(string_agg(m.feature_id::text || ':' || "
                                 "m.height_source || ':' || ST_AsEWKB(m.geom)::text, ',' ORDER BY "
                                 "m.feature_id)) FROM geolift.meshes m")
                           .Text(0, 0));
  };
  const std::string after_loop = meshes();
  RunOk(db, {"lift"});
  EXPECT_EQ(meshes(), after_loop) << "the meshes were lifted with the final alignment";

  // A second run starts where the first ended and stays there (it does not just confirm an
  // error: it had none left to confirm).
  const nlohmann::json again = Json(RunGeolift(db, {"align", "campus", "--icp", "--json"}));
  const Sim3d est2 = FromJson(again);
  EXPECT_LT(EdgeError(scene, est2), 0.05);
  EXPECT_LT(AngleToTruthDeg(scene, est2), 0.05);
  EXPECT_LT(again["details"]["rounds"][0]["change_m"].get<double>(), 0.02);

  // The text report: a line per round and the targets.
  const CliResult text = RunGeolift(db, {"align", "campus", "--icp", "--icp-rounds", "2"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  std::cout << text.out;
  EXPECT_NE(text.out.find("targets (triangles): "), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("left out: "), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("re-lifted"), std::string::npos) << text.out;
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
