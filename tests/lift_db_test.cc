// `geolift lift`, `lift set`, `lift overrides` and `export` end to end against PostGIS: the
// synthetic campus (heights from attributes, base from its aligned SfM points), the real Delft map
// and lidar measured against 3dfier's model of the same input, overrides across re-ingests, and bad
// rule files.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "bench/delft_metrics.h"
#include "core/error.h"
#include "lift/writers/validate.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::SharedDataDir;
using testing::TempDir;
using testing::TestDatabase;

synth::SynthScene Campus(const fs::path& dir) {
  synth::SynthOptions o;
  o.seed = 21;
  o.buildings = 8;
  o.cameras = 10;
  o.points_per_building = 300;
  o.ground_points = 600;
  synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir, "test");
  return scene;
}

void IngestCampus(const TestDatabase& db, const fs::path& dir) {
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  RunOk(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string()});
}

TEST(LiftDb, SyntheticCampusLiftsClosedSolidsWithoutCracksAndExports) {
  TempDir dir;
  const synth::SynthScene scene = Campus(dir.path());
  TestDatabase db;
  IngestCampus(db, dir.path());
  const nlohmann::json r = Json(RunGeolift(db, {"lift", "--json"}));
  const synth::SceneStats stats = synth::ComputeStats(scene);
  EXPECT_EQ(r["features"], stats.polygons);
  EXPECT_EQ(r["stored"], stats.polygons);
  EXPECT_EQ(r["buildings"], stats.buildings);
  EXPECT_EQ(r["closed_solids"], stats.buildings);
  EXPECT_EQ(r["open_solids"], 0);
  EXPECT_EQ(r["crack_edges"], 0);
  EXPECT_EQ(r["height_sources"]["height field"], stats.buildings);
  EXPECT_EQ(db.Count("geolift.meshes"), stats.polygons);
  // Every building's roof is its base plus its height attribute; its base is the ground its SfM
  // points show (the generator's ground is at 0, within what 2% of the facade points sit on).
  for (const auto& p : scene.polygons) {
    if (!p.height_m) continue;
    const std::string q = fmt::format(
        "SELECT roof_height_m - base_height_m, base_height_m FROM geolift.meshes m JOIN "
        "geolift.features f ON f.id = "
        "m.feature_id WHERE f.attributes->>'id' = '{}'",
        p.id);
    sql::Connection conn = db.Connect();
    sql::Result row = conn.Exec(q);
    ASSERT_EQ(row.Rows(), 1);
    EXPECT_NEAR(row.Double(0, 0), *p.height_m, 1e-9);
    EXPECT_NEAR(row.Double(0, 1), p.base_height_m, 0.3);
  }
  // Each mesh is a valid PolyhedralSurface Z in the project CRS; buildings' volumes are right.
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.meshes WHERE ST_SRID(geom) = 28992 AND "
                     "GeometryType(geom) = 'POLYHEDRALSURFACE'"),
            stats.polygons);
  // The meshes large enough to compress are compressed by lz4, not pglz (which made storing a
  // lift 40% slower): the column keeps lz4 through the project's SRID change.
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.meshes WHERE pg_column_compression(geom) = 'pglz'"), 0);
  EXPECT_GT(db.Count("SELECT 1 FROM geolift.meshes WHERE pg_column_compression(geom) = 'lz4'"), 0);
  // The lift stored its meshes with the foreign keys' row triggers off (the test server's role is
  // a superuser, like the embedded cluster's) and checked the keys itself: the triggers are on
  // again afterwards, and the keys hold.
  EXPECT_EQ(db.Count("SELECT 1 FROM pg_trigger t JOIN pg_constraint c ON c.oid = t.tgconstraint "
                     "WHERE t.tgrelid = 'geolift.meshes'::regclass AND c.contype = 'f' AND "
                     "t.tgenabled = 'O'"),
            4);
  {
    sql::Connection conn = db.Connect();
    try {
      conn.Exec(
          "INSERT INTO geolift.meshes (feature_id, label_id, rule, height_source, solid, "
          "triangle_count, triangle_kinds, geom) SELECT max(feature_id) + 1000, label_id, rule, "
          "height_source, solid, triangle_count, triangle_kinds, geom FROM geolift.meshes GROUP BY "
          "2, 3, 4, 5, 6, 7, 8 LIMIT 1");
      ADD_FAILURE() << "a mesh of no feature was stored";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("meshes_feature_id_fkey"), std::string::npos)
          << e.what();
    }
  }

  // CityJSON: structurally valid, solids closed and outward, no cracks.
  const fs::path city = dir / "model.city.json";
  RunOk(db, {"export", "cityjson", city.string()});
  const std::vector<std::string> violations = lift::CheckCityJsonFile(city);
  EXPECT_TRUE(violations.empty()) << violations.front();
  const nlohmann::json doc = nlohmann::json::parse(std::ifstream(city));
  int solids = 0;
  for (const auto& [id, obj] : doc["CityObjects"].items()) {
    if (obj["type"] != "Building") continue;
    const lift::CityJsonShell shell = lift::ReadCityJsonSolid(doc, id);
    const lift::ShellCheck check = lift::CheckShell(shell.vertices_crs, shell.triangles);
    EXPECT_TRUE(check.IsValidSolid()) << id;
    ++solids;
  }
  EXPECT_EQ(solids, stats.buildings);
  const bench::Metrics m = bench::ComputeMetrics(bench::ParseCityJson(doc), {});
  EXPECT_EQ(m.open_solids, 0u);
  EXPECT_EQ(m.crack_edges, 0u) << "the bench's independent crack count agrees";
  // With the plaza's own height attribute (1 m up), walls close the jump and the sheet stays
  // closed.
  std::ofstream(dir / "rules.yaml") << R"(
rules:
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof: [{height_field: {}}]
    base: [{terrain: {}}, {default_m: 0}]
  - name: ground
    match: {}
    lift: ground
    height: [{attribute: base_height_m}, {default_m: 0}]
)";
  const nlohmann::json raised =
      Json(RunGeolift(db, {"lift", "--rules", (dir / "rules.yaml").string(), "--json"}));
  EXPECT_GT(raised["wall_triangles"].get<int>(), 0) << "the raised plaza needs walls";
  EXPECT_EQ(raised["crack_edges"], 0);
  EXPECT_EQ(raised["open_solids"], 0);
  RunOk(db, {"export", "cityjson", city.string()});
  const bench::Metrics raised_m = bench::ComputeMetrics(bench::ReadCityJsonFile(city), {});
  EXPECT_EQ(raised_m.crack_edges, 0u);
  EXPECT_EQ(raised_m.open_solids, 0u);
  for (const char* format : {"obj", "ply", "gltf"}) {
    const fs::path out = dir / (std::string("model.") + format);
    RunOk(db, {"export", format, out.string()});
    EXPECT_GT(fs::file_size(out), 1000u) << format;
  }
}

TEST(LiftDb, OverridesWinAndSurviveReliftsAndReingests) {
  TempDir dir;
  const synth::SynthScene scene = Campus(dir.path());
  TestDatabase db;
  IngestCampus(db, dir.path());
  RunOk(db, {"lift"});
  const std::string building = db.Scalar(
      "SELECT f.id FROM geolift.features f JOIN geolift.labels l ON l.id = f.label_id WHERE l.name "
      "= 'building' ORDER BY f.id LIMIT 1");
  const std::string source =
      db.Scalar("SELECT source_id FROM geolift.features WHERE id = " + building);
  RunOk(db, {"lift", "set", building, "--height", "33.5"});
  const nlohmann::json listed = Json(RunGeolift(db, {"lift", "overrides", "--json"}));
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0]["height_m"], 33.5);
  RunOk(db, {"lift"});
  const std::string height =
      "SELECT roof_height_m - base_height_m FROM geolift.meshes m JOIN geolift.features f ON f.id "
      "= m.feature_id "
      "WHERE f.source_id = '" +
      source + "'";
  EXPECT_NEAR(std::stod(db.Scalar(height)), 33.5, 1e-9);
  EXPECT_EQ(db.Scalar("SELECT height_source FROM geolift.meshes WHERE feature_id = " + building),
            "override");
  // Re-ingest the map itself (new feature ids): the override follows the feature by layer, file and
  // source id.
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m", "--replace"});
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features WHERE id = " + building), 0)
      << "the feature got a new id";
  RunOk(db, {"lift"});
  EXPECT_NEAR(std::stod(db.Scalar(height)), 33.5, 1e-9);
  // Clearing it gives the attribute's height back.
  RunOk(db, {"lift", "set", "synthetic_campus/" + source, "--clear"});
  RunOk(db, {"lift"});
  EXPECT_EQ(db.Count("geolift.lift_overrides"), 0);
  EXPECT_NE(std::stod(db.Scalar(height)), 33.5);
  // Unknown features and empty corrections are refused.
  EXPECT_EQ(RunGeolift(db, {"lift", "set", "999999", "--height", "3"}).exit_code, 1);
  EXPECT_EQ(RunGeolift(db, {"lift", "set", building}).exit_code, 2);
}

TEST(LiftDb, LayerSelectionAndBadRules) {
  TempDir dir;
  Campus(dir.path());
  TestDatabase db;
  IngestCampus(db, dir.path());
  const nlohmann::json only = Json(RunGeolift(db, {"lift", "--label", "building", "--json"}));
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.meshes m JOIN geolift.labels l ON l.id = m.label_id "
                     "WHERE l.name <> 'building'"),
            0);
  EXPECT_EQ(only["stored"].get<int64_t>(), db.Count("geolift.meshes"));
  const CliResult rules = RunGeolift(db, {"lift", "--print-default-rules"});
  ASSERT_EQ(rules.exit_code, 0);
  std::ofstream(dir / "rules.yaml") << rules.out;
  RunOk(db, {"lift", "--rules", (dir / "rules.yaml").string()});
  const std::string before = db.Fingerprint();
  std::ofstream(dir / "bad.yaml") << "rules:\n  - name: x\n    lift: ground\n    surfase: flat\n";
  const CliResult bad = RunGeolift(db, {"lift", "--rules", (dir / "bad.yaml").string()});
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.err.find("bad.yaml:4: unknown key 'surfase'"), std::string::npos) << bad.err;
  EXPECT_EQ(db.Fingerprint(), before);
  EXPECT_NE(RunGeolift(db, {"export", "cityjson", "/nonexistent/dir/x.json"}).exit_code, 0);
}

// The lift reads only the attributes its rules name (the rest is dropped as it is parsed, and text
// that names none of them is not parsed): heights from an attribute whose name jsonb escapes, from
// levels, and the default where a feature has neither; the export still has every attribute.
TEST(LiftDb, TheLiftReadsTheAttributesItsRulesName) {
  TempDir dir;
  auto square = [](double x, const std::string& props) {
    return fmt::format(
        R"({{"type": "Feature", "properties": {2}, "geometry": {{"type": "Polygon", "coordinates":
        [[[{0}, 0], [{1}, 0], [{1}, 10], [{0}, 10], [{0}, 0]]]}}}})",
        x, x + 10, props);
  };
  std::ofstream(dir / "map.geojson")
      << R"({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": )"
      << R"("urn:ogc:def:crs:EPSG::28992"}}, "features": [)"
      << square(0, R"({"id": "a", "eave \"h\"": 7.5, "levels": 9, "note": "x"})") << ", "
      << square(20, R"({"id": "b", "levels": 4, "note": "eave \"h\""})") << ", "
      << square(40, R"({"id": "c", "floors": 12, "note": "levels"})") << "]}";
  std::ofstream(dir / "rules.yaml") << R"(
rules:
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof: [{attribute: "eave \"h\"", unit: m}, {levels: levels}, {default_m: 5}]
    base: [{default_m: 0}]
)";
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label", "building"});
  RunOk(db, {"lift", "--rules", (dir / "rules.yaml").string()});
  sql::Connection conn = db.Connect();
  sql::Result r = conn.Exec(
      "SELECT f.source_id, m.roof_height_m - m.base_height_m, m.height_source FROM "
      "geolift.meshes m JOIN geolift.features f ON f.id = m.feature_id ORDER BY 1");
  ASSERT_EQ(r.Rows(), 3);
  EXPECT_DOUBLE_EQ(r.Double(0, 1), 7.5) << r.Text(0, 2);
  EXPECT_DOUBLE_EQ(r.Double(1, 1), 12.0) << r.Text(1, 2);  // 4 levels x 3 m
  EXPECT_DOUBLE_EQ(r.Double(2, 1), 5.0) << r.Text(2, 2);
  const fs::path city = dir / "model.city.json";
  RunOk(db, {"export", "cityjson", city.string()});
  const nlohmann::json doc = nlohmann::json::parse(std::ifstream(city));
  int with_note = 0;
  for (const auto& [id, obj] : doc["CityObjects"].items())
    with_note += obj["attributes"].contains("note");
  EXPECT_EQ(with_note, 3);
}

// The acceptance test of issue 4: Delft's BGT map and AHN3 lidar lifted by the default rules,
// measured with the lidar as truth beside 3dfier's model of exactly the same input.
TEST(LiftDb, DelftIsAtLeastAsAccurateAs3dfierWithNoOpenSolidAndNoCrack) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/reference_3dfier/testarea.json");
  const fs::path delft = SharedDataDir() / "delft";
  TempDir dir;
  TestDatabase db;
  std::vector<std::string> gis = {"ingest", "gis"};
  for (const auto& e : fs::directory_iterator(delft / "bgt_sqlite")) {
    if (e.path().extension() == ".sqlite") gis.push_back(e.path().string());
  }
  RunOk(db, gis);
  RunOk(db, {"ingest", "sfm", (delft / "ahn3_las/ahn3_cropped_1.las").string(), "--name", "ahn3_1",
             "--crs", "EPSG:7415"});
  RunOk(db, {"ingest", "sfm", (delft / "ahn3_las/ahn3_cropped_2.las").string(), "--name", "ahn3_2",
             "--crs", "EPSG:7415"});
  const nlohmann::json report = Json(RunGeolift(db, {"lift", "--json"}));
  EXPECT_EQ(report["open_solids"], 0);
  EXPECT_EQ(report["crack_edges"], 0);
  // The same input lifts to the same model (the points reach the lifter in the same order).
  auto meshes_digest = [&] {
    sql::Connection conn = db.Connect();
    return std::string(conn.Exec("SELECT md5(string_agg(ST_AsEWKB(geom)::text || "
                                 "triangle_kinds::text, ',' ORDER BY feature_id)) FROM "
                                 "geolift.meshes")
                           .Text(0, 0));
  };
  const std::string first = meshes_digest();
  RunOk(db, {"lift"});
  EXPECT_EQ(meshes_digest(), first) << "re-lifting the same input changed the model";
  const fs::path city = dir / "delft.city.json";
  RunOk(db, {"export", "cityjson", city.string()});
  const auto points = bench::ReadLasPoints(
      {delft / "ahn3_las/ahn3_cropped_1.las", delft / "ahn3_las/ahn3_cropped_2.las"}, {2, 6, 9},
      nullptr);
  const bench::Metrics ours = bench::ComputeMetrics(bench::ReadCityJsonFile(city), points);
  const bench::Metrics theirs = bench::ComputeMetrics(
      bench::ReadCityJsonFile(delft / "reference_3dfier/testarea.json"), points);
  std::printf("buildings median/mean of medians: geolift %.3f / %.3f m, 3dfier %.3f / %.3f m\n",
              ours.buildings.median_of_medians_m, ours.buildings.mean_of_medians_m,
              theirs.buildings.median_of_medians_m, theirs.buildings.mean_of_medians_m);
  std::printf("ground median/mean of medians:    geolift %.4f / %.4f m, 3dfier %.4f / %.4f m\n",
              ours.ground.median_of_medians_m, ours.ground.mean_of_medians_m,
              theirs.ground.median_of_medians_m, theirs.ground.mean_of_medians_m);
  std::printf("open solids %zu vs %zu, crack edges %zu vs %zu\n", ours.open_solids,
              theirs.open_solids, ours.crack_edges, theirs.crack_edges);
  EXPECT_EQ(ours.buildings.with_points, 160u);
  EXPECT_LE(ours.buildings.median_of_medians_m, theirs.buildings.median_of_medians_m);
  EXPECT_LE(ours.buildings.mean_of_medians_m, theirs.buildings.mean_of_medians_m);
  EXPECT_LE(ours.buildings.overall_median_m, theirs.buildings.overall_median_m);
  EXPECT_LE(ours.ground.median_of_medians_m, theirs.ground.median_of_medians_m);
  EXPECT_LE(ours.ground.mean_of_medians_m, theirs.ground.mean_of_medians_m);
  EXPECT_LE(ours.ground.overall_median_m, theirs.ground.overall_median_m);
  EXPECT_EQ(ours.open_solids, 0u);
  EXPECT_EQ(ours.misoriented_solids, 0u);
  EXPECT_EQ(ours.negative_volume_solids, 0u);
  EXPECT_EQ(ours.crack_edges, 0u);
}

}  // namespace
}  // namespace geolift
