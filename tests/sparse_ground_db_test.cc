// The lifted ground of a sparse, noisy street-level SfM model (issue 15's "lawns in the air"),
// through the real CLI against PostGIS: the walk campus of synth::SparseWalkOptions (30 cameras
// round one block, few ground points, facade points metres outside their footprints, outliers)
// ingested, aligned by its GCPs (which classifies its points) and lifted; the lifted ground's
// vertices and the buildings' bases against the generator's exact ground (0, the plaza 1 m).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>

#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

// The distance from the true ground at p to z: the nearest of the true heights within 0.25 m of p
// (a vertex on the edge between the plaza and the lawn is right at either height, as the wall
// between them has both; one at a corner of the site is inside it diagonally).
double TruthError(const synth::SynthScene& scene, const Eigen::Vector2d& p, double z) {
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector2d d :
       {Eigen::Vector2d(0, 0), Eigen::Vector2d(0.25, 0), Eigen::Vector2d(-0.25, 0),
        Eigen::Vector2d(0, 0.25), Eigen::Vector2d(0, -0.25), Eigen::Vector2d(0.25, 0.25),
        Eigen::Vector2d(0.25, -0.25), Eigen::Vector2d(-0.25, 0.25),
        Eigen::Vector2d(-0.25, -0.25)}) {
    if (const std::optional<double> truth = synth::TrueGroundHeightAt(scene, p + d))
      best = std::min(best, std::abs(z - *truth));
  }
  return best;
}

struct Errors {
  std::vector<double> vertices;  // every vertex of the lifted ground surfaces
  std::vector<double> bases;     // every building's base
  double Max() const {
    double m = 0;
    for (double e : vertices) m = std::max(m, e);
    for (double e : bases) m = std::max(m, e);
    return m;
  }
  size_t Over(double limit_m) const {
    return std::count_if(vertices.begin(), vertices.end(), [&](double e) { return e > limit_m; }) +
           std::count_if(bases.begin(), bases.end(), [&](double e) { return e > limit_m; });
  }
};

Errors LiftedGroundErrors(const TestDatabase& db, const synth::SynthScene& scene) {
  sql::Connection conn = db.Connect();
  Errors out;
  sql::Result v = conn.Exec(
      "SELECT ST_X(d.geom), ST_Y(d.geom), ST_Z(d.geom) FROM geolift.meshes m JOIN "
      "geolift.labels l ON l.id = m.label_id, ST_DumpPoints(m.geom) d WHERE l.name <> "
      "'building'");
  for (int i = 0; i < v.Rows(); ++i)
    out.vertices.push_back(TruthError(scene, {v.Double(i, 0), v.Double(i, 1)}, v.Double(i, 2)));
  sql::Result b = conn.Exec(
      "SELECT m.base_height_m FROM geolift.meshes m JOIN geolift.labels l ON l.id = m.label_id "
      "WHERE l.name = 'building'");
  for (int i = 0; i < b.Rows(); ++i) out.bases.push_back(std::abs(b.Double(i, 0)));
  return out;
}

TEST(SparseGroundDb, TheLiftedGroundOfANoisyStreetLevelWalkIsWithin70CmOfTheTruthMostlyWithin30Cm) {
  TempDir dir;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(synth::SparseWalkOptions());
  synth::WriteScene(scene, dir.path(), "test");
  // The model is what makes the defect: few ground points, and facade points outside their
  // footprints, metres from the walls, standing metres above the ground.
  const synth::SceneStats stats = synth::ComputeStats(scene);
  ASSERT_LT(stats.points_per_surface.at("ground"), stats.points_per_surface.at("facade") / 4);
  int pushed_out = 0;
  for (const synth::SynthPoint& p : scene.points) {
    if (p.surface != synth::Surface::kFacade || p.xyz_map.z() < 2) continue;
    const Eigen::Vector3d sfm_in_map = scene.map_from_sfm.Apply(p.xyz_sfm);
    pushed_out +=
        !synth::TrueSurfacePolygonAt(scene, sfm_in_map.head<2>()) ||
        !scene.Polygon(*synth::TrueSurfacePolygonAt(scene, sfm_in_map.head<2>())).IsBuilding();
  }
  ASSERT_GT(pushed_out, 100);

  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "walk"});
  const nlohmann::json aligned =
      Json(RunGeolift(db, {"align", "walk", "--gcp", (dir / "gcp.csv").string(), "--json"}));
  const nlohmann::json& classes = aligned["classification"];
  ASSERT_EQ(classes["classified"], true);
  // The walk's cameras stand on the sidewalk: each is a ground sample.
  EXPECT_EQ(classes["grid"]["ground_cameras"], static_cast<int>(scene.cameras.size()));
  // No point the filter calls ground stands 1.5 m off the true ground (on main: 148 of them, the
  // facade points outside the footprints).
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE classification = 2 AND "
                     "abs(ST_Z(geom)) > 1.5"),
            0);
  const nlohmann::json lift = Json(RunGeolift(db, {"lift", "--json"}));
  EXPECT_EQ(lift["crack_edges"], 0);
  EXPECT_EQ(lift["open_solids"], 0);
  const Errors e = LiftedGroundErrors(db, scene);
  ASSERT_GT(e.vertices.size(), 100u);
  ASSERT_EQ(e.bases.size(), static_cast<size_t>(stats.buildings));
  // On main (the classes not read, facade points seeding the ground) the lawns stood 7 m up, up
  // to 25 m. Now: the worst place within 0.7 m (0.62 measured), most within 0.3 m. What is left:
  // lawns whose only ground points are the feet of facades (their lowest half metre passes for
  // ground) and the ground interpolated far from any point.
  const std::string what = fmt::format("of {} vertices and {} bases; the worst is {:.2f} m off",
                                       e.vertices.size(), e.bases.size(), e.Max());
  EXPECT_LE(e.Max(), 0.7) << what;
  EXPECT_LE(e.Over(0.3), (e.vertices.size() + e.bases.size()) / 4) << what;
  std::vector<double> sorted = e.vertices;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  EXPECT_LE(sorted[sorted.size() / 2], 0.05) << what;
}

}  // namespace
}  // namespace geolift
