// Points in the database as GIS tools see them (issue 13, item 15): every cloud readable as typed
// PointZ geometry with the project SRID, through geometry_columns and through GDAL's PostgreSQL
// driver (`ogrinfo PG:...`, what QGIS uses), for lidar stored in patches and for aligned SfM
// points stored as rows.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "core/process.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::RunOk;
using testing::SourceDir;
using testing::TempDir;
using testing::TestDatabase;

// "type srid coord_dimension" of a view's geometry column in geometry_columns.
std::string GeometryColumn(const TestDatabase& db, const std::string& view) {
  return db.Scalar(
      "SELECT type || ' ' || srid || ' ' || coord_dimension FROM geometry_columns WHERE "
      "f_table_schema = 'geolift' AND f_table_name = '" +
      view + "' AND f_geometry_column = 'geom'");
}

// ogrinfo against the test database; its output (stderr included) and exit code.
RunResult Ogrinfo(const TestDatabase& db, const std::vector<std::string>& args) {
  // GDAL names a layer outside the public schema "schema.table".
  std::vector<std::string> argv = {"/usr/bin/ogrinfo", "-ro", "PG:" + db.url()};
  argv.insert(argv.end(), args.begin(), args.end());
  RunOptions options;
  options.timeout_s = 120;
  return RunProcess(argv, options);
}

void IngestLidar(const TestDatabase& db) {
  RunOk(db, {"ingest", "sfm", (SourceDir() / "examples/delft/ahn3_thinned_1.las").string(),
             "--name", "ahn3", "--crs", "EPSG:7415"});
}

TEST(PointGeometryDb, LidarPatchesAreTypedPointZWithTheProjectSrid) {
  ASSERT_TRUE(fs::exists("/usr/bin/ogrinfo")) << "gdal-bin is a dependency";
  TestDatabase db;
  IngestLidar(db);
  EXPECT_EQ(GeometryColumn(db, "sfm_points"), "POINT 28992 3");
  EXPECT_EQ(GeometryColumn(db, "point_patch_geometries"), "MULTIPOINT 28992 3");
  const int64_t points = db.Count("geolift.sfm_points");
  ASSERT_GT(points, 1000);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE geom IS NULL"), 0);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE ST_SRID(geom) <> 28992 OR "
                     "ST_X(geom) <> x OR ST_Y(geom) <> y OR ST_Z(geom) <> z"),
            0);
  EXPECT_EQ(db.Scalar("SELECT sum(ST_NumGeometries(geom)) FROM geolift.point_patch_geometries"),
            std::to_string(points));

  const RunResult summary = Ogrinfo(db, {"-so", "geolift.sfm_points"});
  ASSERT_EQ(summary.exit_code, 0) << summary.output;
  EXPECT_NE(summary.output.find("Geometry: 3D Point"), std::string::npos) << summary.output;
  EXPECT_NE(summary.output.find(fmt::format("Feature Count: {}", points)), std::string::npos)
      << summary.output;
  EXPECT_NE(summary.output.find("ID[\"EPSG\",28992]"), std::string::npos) << summary.output;

  // One point as GDAL reads it: the coordinates the database holds.
  const std::string xyz =
      db.Scalar("SELECT x || ' ' || y || ' ' || z FROM geolift.sfm_points WHERE point_id = 17");
  const RunResult feature = Ogrinfo(db, {"-where", "point_id = 17", "geolift.sfm_points"});
  ASSERT_EQ(feature.exit_code, 0) << feature.output;
  EXPECT_NE(feature.output.find("POINT Z (" + xyz + ")"), std::string::npos)
      << "want POINT Z (" << xyz << ") in\n"
      << feature.output;

  const RunResult patches = Ogrinfo(db, {"-so", "geolift.point_patch_geometries"});
  ASSERT_EQ(patches.exit_code, 0) << patches.output;
  EXPECT_NE(patches.output.find("Geometry: 3D Multi Point"), std::string::npos) << patches.output;
}

TEST(PointGeometryDb, AlignedSfmPointsAreTypedPointZAndUnalignedOnesHaveNoGeometry) {
  TempDir dir;
  synth::SynthOptions o;
  o.seed = 11;
  o.buildings = 8;
  o.cameras = 10;
  o.points_per_building = 300;
  o.ground_points = 600;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir.path(), "test");
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  const int64_t points = db.Count("geolift.sfm_points");
  ASSERT_GT(points, 100);
  // In its own frame until aligned: no map position to show.
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE geom IS NOT NULL"), 0);
  RunOk(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string()});
  EXPECT_EQ(GeometryColumn(db, "sfm_points"), "POINT 28992 3");
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE geom IS NULL OR ST_SRID(geom) <> "
                     "28992 OR ST_NDims(geom) <> 3"),
            0);
  const RunResult summary = Ogrinfo(db, {"-so", "geolift.sfm_points"});
  ASSERT_EQ(summary.exit_code, 0) << summary.output;
  EXPECT_NE(summary.output.find("Geometry: 3D Point"), std::string::npos) << summary.output;
  EXPECT_NE(summary.output.find(fmt::format("Feature Count: {}", points)), std::string::npos)
      << summary.output;
}

}  // namespace
}  // namespace geolift
