// The SQL API of migration 0008 (issue 14) against PostGIS, on a map whose answers are known
// exactly: two buildings (A: 20 x 20 m, 10 m high; B: 20 m high) on a lawn, lifted by the default
// rules, and one camera 1.5 m above the ground 50 m south of the lawn, looking north (PINHOLE,
// 640 x 480, f = 500 px).
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/error.h"
#include "sql/connection.h"
#include "tests/support/pg_test.h"
#include "tests/support/query_scene.h"

namespace geolift {
namespace {

using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

void MakeScene(const TestDatabase& db, const TempDir& dir) {
  for (const auto& command : testing::WriteQueryScene(dir.path())) RunOk(db, command);
}

class QuerySql : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    db_ = new TestDatabase;
    MakeScene(*db_, *dir_);
  }
  static void TearDownTestSuite() {
    delete db_;
    delete dir_;
  }
  static std::string Q(const std::string& sql) { return db_->Scalar(sql); }
  // The source ids of features_in(args), in feature order.
  static std::string In(const std::string& args) {
    return Q(
        "SELECT coalesce(string_agg(source_id || ':' || label, ' ' ORDER BY feature_id), '') "
        "FROM geolift.features_in(" +
        args + ")");
  }
  static std::string ErrorOf(const std::string& sql) {
    try {
      db_->Scalar(sql);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  }
  static TempDir* dir_;
  static TestDatabase* db_;
};
TempDir* QuerySql::dir_ = nullptr;
TestDatabase* QuerySql::db_ = nullptr;

const char* kInsideA = "ST_MakeEnvelope(85005, 447005, 85010, 447010, 28992)";

TEST_F(QuerySql, FeaturesInA2dRegionAreThoseWhoseFootprintMeetsIt) {
  EXPECT_EQ(In(kInsideA), "A:building L:plants");
  EXPECT_EQ(In(std::string(kInsideA) + ", ARRAY['building']"), "A:building");
  EXPECT_EQ(In("ST_MakeEnvelope(85021, 447001, 85039, 447019, 28992)"), "L:plants");
  EXPECT_EQ(In("ST_MakeEnvelope(0, 0, 1, 1, 28992)"), "");
  // Any SRID: WGS 84 degrees, or 0 for the project's.
  EXPECT_EQ(In(std::string("ST_Transform(") + kInsideA + ", 4326)"), "A:building L:plants");
  EXPECT_EQ(In("ST_MakeEnvelope(85005, 447005, 85010, 447010)"), "A:building L:plants");
  EXPECT_NE(ErrorOf(std::string("SELECT count(*) FROM geolift.features_in(") + kInsideA +
                    ", ARRAY['bilding'])")
                .find("unknown label(s): bilding"),
            std::string::npos);
}

TEST_F(QuerySql, FeaturesInA3dRegionAreThoseWhoseMeshMeetsIt) {
  // A square 5 m up inside A's solid, above its roof, and across B's wall.
  EXPECT_EQ(In(std::string("ST_Translate(ST_Force3D(") + kInsideA + "), 0, 0, 5)"), "A:building");
  EXPECT_EQ(In(std::string("ST_Translate(ST_Force3D(") + kInsideA + "), 0, 0, 15)"), "");
  EXPECT_EQ(In("ST_Translate(ST_Force3D(ST_MakeEnvelope(85035, 447005, 85045, 447010, 28992)), "
               "0, 0, 5)"),
            "B:building");
  // The lawn's surface, crossed by a vertical square.
  EXPECT_EQ(In("ST_GeomFromText('POLYGON Z ((85030 446990 -1, 85031 446990 -1, 85031 446990 1, "
               "85030 446990 1, 85030 446990 -1))', 28992)"),
            "L:plants");
}

TEST_F(QuerySql, RegionQueriesUseTheSpatialIndexes) {
  sql::Connection conn = db_->Connect();
  conn.Exec("SET enable_seqscan = off");
  auto plan = [&](const std::string& region) {
    sql::Result r = conn.Exec("EXPLAIN SELECT * FROM geolift.features_in(" + region + ")");
    std::string text;
    for (int i = 0; i < r.Rows(); ++i) text += std::string(r.Text(i, 0)) + "\n";
    return text;
  };
  EXPECT_NE(plan(kInsideA).find("features_geom_idx"), std::string::npos) << plan(kInsideA);
  const std::string three_d = std::string("ST_Force3D(") + kInsideA + ")";
  EXPECT_NE(plan(three_d).find("meshes_geom_idx"), std::string::npos) << plan(three_d);
}

TEST_F(QuerySql, SurfaceAtGivesTheTopSurfacesHeightLabelAndFeature) {
  const std::string a = Q("SELECT id FROM geolift.features WHERE source_id = 'A'");
  const std::string l = Q("SELECT id FROM geolift.features WHERE source_id = 'L'");
  EXPECT_EQ(Q("SELECT height_m || ' ' || label || ' ' || feature_id FROM "
              "geolift.surface_at(85010, 447010)"),
            "10 building " + a);
  EXPECT_EQ(Q("SELECT height_m || ' ' || label || ' ' || feature_id FROM "
              "geolift.surface_at(85030, 447010)"),
            "0 plants " + l);
  EXPECT_EQ(Q("SELECT count(*) FROM geolift.surface_at(90000, 400000)"), "0");
  // In WGS 84: the same place.
  EXPECT_EQ(Q("SELECT round(s.height_m::numeric, 6) || ' ' || s.label FROM (SELECT ST_Transform("
              "ST_SetSRID(ST_MakePoint(85010, 447010), 28992), 4326) AS p) q, "
              "geolift.surface_at(ST_X(q.p), ST_Y(q.p), 4326) s"),
            "10.000000 building");
}

TEST_F(QuerySql, FrustumIsTheViewVolumeToTheFarPlane) {
  // Apex at the centre; the far face 100 m north, +-64 m wide (320 / 500 * 100) and +-48 m high.
  const std::string f = "geolift.frustum('north', 100)";
  EXPECT_EQ(Q("SELECT GeometryType(" + f + ") || ' ' || ST_NumGeometries(" + f + ") || ' ' || " +
              "ST_SRID(" + f + ")"),
            "POLYHEDRALSURFACE 5 28992");
  EXPECT_EQ(Q("SELECT concat_ws(' ', round(ST_XMin(g)::numeric, 6), round(ST_XMax(g)::numeric, 6),"
              " round(ST_YMin(g)::numeric, 6), round(ST_YMax(g)::numeric, 6), "
              "round(ST_ZMin(g)::numeric, 6), round(ST_ZMax(g)::numeric, 6)) FROM (SELECT " +
              f + " AS g) q"),
            "84966.000000 85094.000000 446950.000000 447050.000000 -46.500000 49.500000");
  EXPECT_NE(ErrorOf("SELECT geolift.frustum('nope', 100)").find("no posed image named nope"),
            std::string::npos);
  EXPECT_NE(ErrorOf("SELECT geolift.frustum('north', -1)").find("far_m must be a positive"),
            std::string::npos);
}

TEST_F(QuerySql, ImagesViewingAreThoseWhoseFrustumMeetsTheRegion) {
  auto viewing = [&](const std::string& args) {
    return Q(
        "SELECT coalesce(string_agg(source || '/' || image || ' ' || round(distance_m::numeric,"
        " 2), ', '), '') FROM geolift.images_viewing(" +
        args + ")");
  };
  EXPECT_EQ(viewing(kInsideA), "manual/north 58.52");      // hypot(20, 55)
  EXPECT_EQ(viewing(std::string(kInsideA) + ", 40"), "");  // farther than far_m
  EXPECT_EQ(viewing("ST_MakeEnvelope(85005, 446900, 85010, 446940, 28992)"), "");  // behind
  // 3D: a small square in front at eye height, and the same 200 m up (above the view).
  EXPECT_EQ(viewing("ST_Translate(ST_Force3D(ST_MakeEnvelope(85029, 447000, 85031, 447001, "
                    "28992)), 0, 0, 1.5)"),
            "manual/north 50.00");
  EXPECT_EQ(viewing("ST_Translate(ST_Force3D(ST_MakeEnvelope(85029, 447000, 85031, 447001, "
                    "28992)), 0, 0, 200)"),
            "");
}

TEST_F(QuerySql, NamedViewsCarryTypedGeometryColumns) {
  EXPECT_EQ(
      Q("SELECT string_agg(f_table_name || '.' || f_geometry_column || ' ' || type || ' ' || "
        "coord_dimension || ' ' || srid, ', ' ORDER BY f_table_name) FROM geometry_columns "
        "WHERE f_table_schema = 'geolift' AND f_table_name LIKE '%named'"),
      "features_named.geom MULTIPOLYGON 2 28992, meshes_named.geom POLYHEDRALSURFACE 3 28992, "
      "posed_images_named.center POINT 3 28992");
  EXPECT_EQ(Q("SELECT string_agg(source_id || ':' || label || ':' || layer, ' ' ORDER BY "
              "feature_id) FROM geolift.features_named"),
            "A:building:map B:building:map L:plants:map");
  EXPECT_EQ(Q("SELECT string_agg(source_id || ':' || round(roof_height_m::numeric, 3), ' ' ORDER "
              "BY feature_id) FROM geolift.meshes_named WHERE label = 'building'"),
            "A:10.000 B:20.000");
  EXPECT_EQ(Q("SELECT name || ' ' || source || ' ' || ST_AsText(center, 6) FROM "
              "geolift.posed_images_named"),
            "north manual POINT Z (85030 446950 1.5)");
}

TEST_F(QuerySql, FeaturesInViewAreTheMeshesInTheFrustumNearestFirst) {
  // The lawn starts 30 m ahead; both buildings stand 50 m ahead, inside the view.
  EXPECT_EQ(Q("SELECT string_agg(source_id || ' ' || round(distance_m::numeric, 2), ', ' ORDER BY "
              "distance_m, feature_id) FROM geolift.features_in_view('north', 100)"),
            "L 30.04, A 50.99, B 50.99");
  EXPECT_EQ(Q("SELECT string_agg(source_id, ' ') FROM geolift.features_in_view('north', 40)"), "L");
}

TEST_F(QuerySql, TheQueryCommandAnswersInEveryFormat) {
  const nlohmann::json rows = Json(RunGeolift(
      *db_, {"query", "region", "--bbox", "85005,447005,85010,447010", "--format", "json"}));
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0]["source_id"], "A");
  EXPECT_EQ(rows[0]["label"], "building");
  EXPECT_EQ(rows[0]["geom"]["type"], "MultiPolygon");
  EXPECT_EQ(rows[1]["source_id"], "L");
  const CliResult csv = RunGeolift(*db_, {"query", "region", "--bbox", "85005,447005,85010,447010",
                                          "--labels", "building", "--format", "csv"});
  EXPECT_EQ(csv.exit_code, 0) << csv.err;
  EXPECT_EQ(csv.out.substr(0, csv.out.find('\n')), "feature_id,label,layer,source_id,geom\r");
  const nlohmann::json fc = Json(RunGeolift(
      *db_, {"query", "region", "--bbox", "85005,447005,85010,447010", "--format", "geojson"}));
  EXPECT_EQ(fc["type"], "FeatureCollection");
  EXPECT_EQ(fc["features"].size(), 2u);
  EXPECT_EQ(fc["features"][0]["properties"]["source_id"], "A");
  const nlohmann::json images =
      Json(RunGeolift(*db_, {"query", "region", "--bbox", "85005,447005,85010,447010", "--images",
                             "--format", "json"}));
  ASSERT_EQ(images.size(), 1u);
  EXPECT_EQ(images[0]["image"], "north");
  const nlohmann::json at =
      Json(RunGeolift(*db_, {"query", "at", "85010", "447010", "--format", "json"}));
  ASSERT_EQ(at.size(), 1u);
  EXPECT_EQ(at[0]["height_m"], 10);
  EXPECT_EQ(at[0]["label"], "building");
  const nlohmann::json image =
      Json(RunGeolift(*db_, {"query", "image", "north", "--far-m", "100", "--format", "json"}));
  ASSERT_EQ(image.size(), 1u);
  EXPECT_EQ(image[0]["features_in_view"].size(), 3u);
  const nlohmann::json counted =
      Json(RunGeolift(*db_, {"query", "sql",
                             "SELECT label, count(*) AS n FROM geolift.features_named GROUP BY 1 "
                             "ORDER BY 1;",
                             "--format", "json"}));
  EXPECT_EQ(counted.dump(), R"([{"label":"building","n":2},{"label":"plants","n":1}])");
}

TEST_F(QuerySql, TheQueryCommandChangesNothingAndSaysWhatIsWrong) {
  const std::string before = db_->Fingerprint();
  const CliResult del = RunGeolift(*db_, {"query", "sql", "DELETE FROM geolift.features"});
  EXPECT_EQ(del.exit_code, 2);
  EXPECT_NE(del.err.find("never DELETE"), std::string::npos) << del.err;
  const CliResult cte = RunGeolift(
      *db_,
      {"query", "sql", "WITH d AS (DELETE FROM geolift.features RETURNING 1) SELECT * FROM d"});
  EXPECT_EQ(cte.exit_code, 1) << cte.err;
  const CliResult slow =
      RunGeolift(*db_, {"query", "sql", "SELECT pg_sleep(5)", "--timeout-s", "0.2"});
  EXPECT_EQ(slow.exit_code, 1);
  EXPECT_NE(slow.err.find("statement timeout"), std::string::npos) << slow.err;
  const CliResult nope = RunGeolift(*db_, {"query", "image", "nope"});
  EXPECT_EQ(nope.exit_code, 1);
  EXPECT_NE(nope.err.find("no posed image named nope"), std::string::npos) << nope.err;
  const CliResult bbox = RunGeolift(*db_, {"query", "region", "--bbox", "1,2,3"});
  EXPECT_EQ(bbox.exit_code, 2);
  const CliResult label =
      RunGeolift(*db_, {"query", "region", "--bbox", "0,0,1,1", "--labels", "bilding"});
  EXPECT_EQ(label.exit_code, 1);
  EXPECT_NE(label.err.find("unknown label(s): bilding"), std::string::npos) << label.err;
  EXPECT_EQ(db_->Fingerprint(), before);
}

TEST_F(QuerySql, VisibilityFromIndexOrContextIsServedOnlyForTheCurrentModel) {
  const std::string a = Q("SELECT id FROM geolift.features WHERE source_id = 'A'");
  EXPECT_NE(ErrorOf("SELECT * FROM geolift.features_seen_by('north')").find("geolift index"),
            std::string::npos);
  EXPECT_TRUE(
      Json(RunGeolift(*db_, {"query", "image", "north", "--format", "json"}))[0]["features_seen"]
          .is_null());
  const nlohmann::json indexed = Json(RunGeolift(*db_, {"index", "--all", "--json"}));
  EXPECT_EQ(
      Json(RunGeolift(*db_, {"query", "image", "north", "--format", "json"}))[0]["features_seen"]
          .size(),
      3u);
  EXPECT_EQ(indexed["images"], 1);
  EXPECT_EQ(indexed["sightings"], 3);
  // A and B show their fronts 50 m ahead (z-depth exactly 50) and a side wall each; the lawn
  // begins 30 m ahead, where the first pixel row to reach it (v = 264, its centre 24.5 px below
  // the principal point) meets the ground at 1.5 m x 500 / 24.5 = 30.6 m. Shares are pixels of the
  // 640 x 480 image.
  EXPECT_EQ(Q("SELECT string_agg(source_id || ' ' || round(nearest_depth_m::numeric, 1), ', ' "
              "ORDER BY source_id) FROM geolift.features_seen_by('north')"),
            "A 50.0, B 50.0, L 30.6");
  EXPECT_EQ(Q("SELECT bool_and(abs(share - pixels / 307200.0) < 1e-12 AND median_depth_m >= "
              "nearest_depth_m) FROM geolift.features_seen_by('north')"),
            "t");
  EXPECT_EQ(
      Q("SELECT string_agg(source || '/' || image, ' ') FROM geolift.images_seeing(" + a + ")"),
      "manual/north");
  EXPECT_EQ(Q("SELECT count(*) FROM geolift.images_seeing(" + a + ", 1000000)"), "0");
  // A new lift: the rows are stale and not served until they are made again.
  RunOk(*db_, {"lift"});
  EXPECT_EQ(Q("SELECT count(*) FROM geolift.images_seeing(" + a + ")"), "0");
  EXPECT_NE(ErrorOf("SELECT * FROM geolift.features_seen_by('north')").find("no visibility"),
            std::string::npos);
  // geolift context records them from its own rays.
  RunOk(*db_, {"context", "--all", "--out", (*dir_ / "ctx").string(), "--outputs", "labels"});
  EXPECT_EQ(Q("SELECT count(*) FROM geolift.features_seen_by('north')"), "3");
  EXPECT_EQ(
      Q("SELECT string_agg(source || '/' || image, ' ') FROM geolift.images_seeing(" + a + ")"),
      "manual/north");
}

}  // namespace
}  // namespace geolift

namespace geolift {
namespace {

// Migration 0012: geolift_reader, the role geolift serve works as, reads every table, view and
// function of the API and can change nothing, not even with its transactions left writable.
TEST_F(QuerySql, TheReaderRoleReadsEverythingAndChangesNothing) {
  sql::Connection conn = db_->Connect();
  conn.Exec("SET ROLE geolift_reader");
  EXPECT_EQ(conn.Exec("SELECT current_user").Text(0, 0), "geolift_reader");
  EXPECT_EQ(conn.Exec(std::string("SELECT count(*) FROM features_in(") + kInsideA + ")").Int(0, 0),
            2);  // building A and the lawn
  EXPECT_EQ(conn.Exec("SELECT count(*) FROM meshes_named").Int(0, 0), 3);
  EXPECT_EQ(conn.Exec("SELECT count(*) FROM posed_images_named").Int(0, 0), 1);
  EXPECT_EQ(conn.Exec("SELECT round(height_m) FROM surface_at(85050, 447010)").Int(0, 0), 20);
  for (const char* write : {"UPDATE features SET height_m = 1", "DELETE FROM meshes",
                            "INSERT INTO layers (name) VALUES ('x')", "DROP TABLE meshes",
                            "CREATE TABLE geolift.mine (a int)"}) {
    try {
      conn.Exec(write);
      ADD_FAILURE() << write << " succeeded as geolift_reader";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_TRUE(what.find("permission denied") != std::string::npos ||
                  what.find("must be owner") != std::string::npos)
          << write << ": " << what;
    }
  }
  EXPECT_EQ(Q("SELECT count(*) FROM geolift.meshes"), "3");
}

}  // namespace
}  // namespace geolift
