// The libpq layer and the schema against a real PostGIS server.
#include <gtest/gtest.h>

#include "core/error.h"
#include "sql/connection.h"
#include "sql/migrate.h"
#include "sql/prepared.h"
#include "sql/wkb.h"
#include "tests/support/pg_test.h"

namespace geolift {
namespace {

using testing::TestDatabase;

TEST(Sql, MigrationsAreAppliedAndRecorded) {
  TestDatabase db;
  EXPECT_EQ(db.Scalar("SELECT max(version) FROM geolift.schema_version"),
            std::to_string(sql::LatestSchemaVersion()));
  sql::Connection conn = db.Connect();
  EXPECT_EQ(sql::Migrate(conn), 0) << "a second run has nothing to do";
  EXPECT_EQ(db.Scalar("SELECT extversion IS NOT NULL FROM pg_extension WHERE extname = 'postgis'"),
            "t");
  for (const char* table : {"project", "labels", "layers", "features", "reconstructions",
                            "sfm_cameras", "sfm_images", "sfm_points", "sfm_observations"}) {
    EXPECT_EQ(db.Scalar(std::string("SELECT to_regclass('geolift.") + table + "') IS NOT NULL"),
              "t")
        << table;
  }
  EXPECT_EQ(db.Count("labels"), 6);
  EXPECT_EQ(
      db.Scalar(
          "SELECT indexdef LIKE '%gist%' FROM pg_indexes WHERE indexname = 'features_geom_idx'"),
      "t");
}

TEST(Sql, NewerSchemaIsRefused) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  conn.Query("INSERT INTO geolift.schema_version (version, name) VALUES ($1, 'future')",
             sql::LatestSchemaVersion() + 1);
  EXPECT_THROW(sql::Migrate(conn), Error);
}

TEST(Sql, ParametersCarryHostileTextVerbatim) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  const std::string hostile = "x'); DROP TABLE geolift.features; --\n\"é\\";
  sql::Result r = conn.Query("SELECT $1::text, length($1::text)", hostile);
  EXPECT_EQ(r.Text(0, 0), hostile);
  EXPECT_EQ(db.Scalar("SELECT to_regclass('geolift.features') IS NOT NULL"), "t");
  const std::string ident = conn.QuoteIdentifier("we\"ird name");
  EXPECT_EQ(ident, "\"we\"\"ird name\"");
  conn.Exec("CREATE TABLE " + ident + " (a int)");
  EXPECT_EQ(db.Scalar("SELECT count(*) FROM pg_tables WHERE tablename = 'we\"ird name'"), "1");
}

TEST(Sql, NonFiniteNumbersAreRefused) {
  EXPECT_THROW(sql::ToParam(std::numeric_limits<double>::quiet_NaN()), Error);
  EXPECT_THROW(sql::ToParam(std::numeric_limits<double>::infinity()), Error);
  EXPECT_EQ(*sql::ToParam(0.1), "0.1");
  EXPECT_EQ(std::stod(*sql::ToParam(1.0 / 3.0)), 1.0 / 3.0) << "doubles round-trip";
}

TEST(Sql, TransactionRollsBackUnlessCommitted) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  conn.Exec("CREATE TABLE t (a int)");
  {
    sql::Transaction tx(conn);
    conn.Exec("INSERT INTO t VALUES (1)");
  }
  EXPECT_EQ(db.Count("t"), 0);
  {
    sql::Transaction tx(conn);
    conn.Exec("INSERT INTO t VALUES (2)");
    tx.Commit();
  }
  EXPECT_EQ(db.Count("t"), 1);
}

TEST(Sql, PreparedStatementsArePreparedOnceAConnectionAndWorkInTransactions) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  const std::string text = "SELECT $1::int * 2";
  auto prepared = [&] {
    return conn.Exec("SELECT count(*) FROM pg_prepared_statements WHERE name = 'double_it'")
        .Int(0, 0);
  };
  EXPECT_EQ(prepared(), 0);
  EXPECT_EQ(sql::ExecPrepared(conn, "double_it", text, {sql::ToParam(21)}).Int(0, 0), 42);
  EXPECT_EQ(prepared(), 1);
  EXPECT_EQ(sql::ExecPrepared(conn, "double_it", text, {sql::ToParam(5)}).Int(0, 0), 10);
  EXPECT_EQ(prepared(), 1);
  // Inside a transaction a statement is prepared without aborting it.
  {
    sql::Transaction tx(conn);
    EXPECT_EQ(sql::ExecPrepared(conn, "add_one", "SELECT $1::int + 1", {sql::ToParam(1)}).Int(0, 0),
              2);
    EXPECT_EQ(conn.Exec("SELECT 7").Int(0, 0), 7);
    tx.Commit();
  }
  // The server's errors come through, with what failed.
  try {
    sql::ExecPrepared(conn, "bad", "SELECT 1 / $1::int", {sql::ToParam(0)});
    ADD_FAILURE() << "division by zero passed";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("division by zero"), std::string::npos) << e.what();
  }
  EXPECT_THROW(sql::ExecPrepared(conn, "broken", "SELEC 1", {}), Error);
}

TEST(Sql, BinaryCopyRoundTripsEveryType) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  conn.Exec(
      "CREATE TABLE c (a int2, b int4, c int8, d real, e float8, f text, g jsonb, h float8[], i "
      "float8[], j geometry, k int4)");
  {
    sql::BinaryCopyWriter copy(conn, "COPY c FROM STDIN (FORMAT binary)");
    for (int row = 0; row < 3; ++row) {
      copy.BeginRow(11);
      copy.Int16(-7);
      copy.Int32(123456789);
      copy.Int64(-1234567890123LL + row);
      copy.Float4(1.5f);
      copy.Float8(1.0 / 3.0);
      copy.Text("grüße 'x'");
      copy.Jsonb(R"({"k": [1, 2.5, null]})");
      copy.Float8Array({1.25, -2.0, 1e300});
      copy.Float8Array({});
      // EWKB POINT(1 2) SRID 4326, little endian.
      const unsigned char ewkb[] = {1, 1, 0,    0,    0x20, 0xE6, 0x10, 0, 0, 0, 0, 0,   0,
                                    0, 0, 0xF0, 0x3F, 0,    0,    0,    0, 0, 0, 0, 0x40};
      copy.Bytes(ewkb, sizeof(ewkb));
      copy.Null();
    }
    copy.Finish();
  }
  EXPECT_EQ(db.Count("c"), 3);
  EXPECT_EQ(db.Scalar("SELECT a || ' ' || b || ' ' || c FROM c ORDER BY c LIMIT 1"),
            "-7 123456789 -1234567890123");
  EXPECT_EQ(db.Scalar("SELECT e = 1.0/3.0 AND d = 1.5 FROM c LIMIT 1"), "t");
  EXPECT_EQ(db.Scalar("SELECT f FROM c LIMIT 1"), "grüße 'x'");
  EXPECT_EQ(db.Scalar("SELECT g->>'k' FROM c LIMIT 1"), "[1, 2.5, null]");
  EXPECT_EQ(db.Scalar("SELECT h::text || cardinality(i) FROM c LIMIT 1"), "{1.25,-2,1e+300}0");
  EXPECT_EQ(db.Scalar("SELECT ST_AsEWKT(j) FROM c LIMIT 1"), "SRID=4326;POINT(1 2)");
  EXPECT_EQ(db.Scalar("SELECT count(*) FROM c WHERE k IS NULL"), "3");
}

// PostGIS's own WKB of polygons (ISO and EWKB, 2D and Z, with holes, multi) reads back as their
// rings without the closing point, shifted; anything else, or cut short, is an error.
TEST(Sql, PolygonWkbFromPostgisReadsBackAsRings) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  auto wkb = [&](const std::string& sql) {
    return sql::BytesFromByteaText(conn.Exec("SELECT " + sql).Text(0, 0));
  };
  const Eigen::Vector2d origin(100, 200);
  using Rings = std::vector<sql::WkbRing>;
  auto rings_of = [&](const std::vector<uint8_t>& b) {
    return sql::PolygonsFromWkb(b.data(), b.size(), origin);
  };
  const Rings square_with_hole = {
      {{0, 0}, {10, 0}, {10, 10}, {0, 10}},
      {{2, 2}, {2, 4}, {4, 4}, {4, 2}},
  };
  const Rings triangle = {{{20, 0}, {30, 0}, {25, 5}}};
  for (const std::string function : {"ST_AsBinary", "ST_AsEWKB"}) {
    SCOPED_TRACE(function);
    const std::string g =
        "ST_SetSRID('MULTIPOLYGON(((100 200,110 200,110 210,100 210,100 200),(102 202,102 204,104 "
        "204,104 202,102 202)),((120 200,130 200,125 205,120 200)))'::geometry, 28992)";
    const auto multi = rings_of(wkb(function + "(" + g + ", 'NDR')"));
    ASSERT_EQ(multi.size(), 2u);
    EXPECT_EQ(multi[0], square_with_hole);
    EXPECT_EQ(multi[1], triangle);
    const std::string gz = "ST_Force3D(ST_GeometryN(" + g + ", 2), 7.5)";
    const auto z = rings_of(wkb(function + "(" + gz + ", 'NDR')"));
    ASSERT_EQ(z.size(), 1u);
    EXPECT_EQ(z[0], triangle);
  }
  const std::vector<uint8_t> line = wkb("ST_AsBinary('LINESTRING(0 0,1 1)'::geometry, 'NDR')");
  EXPECT_THROW(rings_of(line), Error);
  const std::vector<uint8_t> xdr =
      wkb("ST_AsBinary('POLYGON((0 0,1 0,1 1,0 0))'::geometry, 'XDR')");
  EXPECT_THROW(rings_of(xdr), Error);
  std::vector<uint8_t> cut = wkb("ST_AsBinary('POLYGON((0 0,1 0,1 1,0 0))'::geometry, 'NDR')");
  for (size_t n : {cut.size() - 1, size_t{13}, size_t{3}, size_t{0}}) {
    EXPECT_THROW(sql::PolygonsFromWkb(cut.data(), n, origin), Error) << n << " bytes";
  }
}

TEST(Sql, CopyErrorNamesTheProblemAndLeavesNothing) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  conn.Exec("CREATE TABLE n (a int4 NOT NULL)");
  try {
    sql::Transaction tx(conn);
    sql::BinaryCopyWriter copy(conn, "COPY n FROM STDIN (FORMAT binary)");
    copy.BeginRow(1);
    copy.Int32(1);
    copy.BeginRow(1);
    copy.Null();
    copy.Finish();
    tx.Commit();
    FAIL() << "COPY of a NULL into a NOT NULL column succeeded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("null value"), std::string::npos) << e.what();
  }
  EXPECT_EQ(db.Count("n"), 0);
}

TEST(Sql, BadUrlGivesAClearError) {
  try {
    sql::Connection::Open("postgresql://nobody@/nodb?host=/nonexistent-dir&connect_timeout=2");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot connect"), std::string::npos);
  }
}

// Migration 0007 moves geolift's classes of a patched cloud out of point_patches: a cloud that
// geolift had classified under schema 6 keeps its classes (now in point_patch_classes) and gets
// the source's back in point_patches; the view shows the same as before; a cloud geolift never
// classified is left alone.
TEST(Sql, Migration7KeepsBothClassesOfAPatchedCloud) {
  TestDatabase db;
  sql::Connection conn = db.Connect();
  conn.Exec("DROP SCHEMA geolift CASCADE");
  ASSERT_EQ(sql::MigrateTo(conn, 6), 6);
  conn.Exec(
      "INSERT INTO geolift.reconstructions (id, name, format, source_path, content_hash, crs, "
      "point_storage) VALUES (1, 'ours', 'las', 'a.las', 'h1', 'EPSG:7415', 'patches'), "
      "(2, 'theirs', 'las', 'b.las', 'h2', 'EPSG:7415', 'patches');"
      "CREATE TABLE geolift.point_patches_1 PARTITION OF geolift.point_patches FOR VALUES IN (1);"
      "CREATE TABLE geolift.point_patches_2 PARTITION OF geolift.point_patches FOR VALUES IN (2);"
      "INSERT INTO geolift.point_patches (recon_id, patch, first_point_id, point_count, min_x, "
      "min_y, max_x, max_y, xyz, classification, source_classification) VALUES "
      "(1, 0, 0, 2, 0, 0, 1, 1, ST_AsBinary(ST_GeomFromText('MULTIPOINT Z (0 0 1, 1 1 2)'), "
      "'NDR'), '\\x0609', '\\x0201'),"
      "(2, 0, 0, 2, 0, 0, 1, 1, ST_AsBinary(ST_GeomFromText('MULTIPOINT Z (0 0 1, 1 1 2)'), "
      "'NDR'), '\\x0206', NULL);"
      "INSERT INTO geolift.point_classifications (recon_id, method, source_saved) VALUES "
      "(1, 'smrf-map', true)");
  ASSERT_EQ(sql::Migrate(conn), sql::LatestSchemaVersion() - 6);
  EXPECT_EQ(db.Scalar("SELECT string_agg(classification || '/' || coalesce(source_classification "
                      "|| '', '-'), ' ' ORDER BY recon_id, point_id) FROM geolift.sfm_points"),
            "6/2 9/1 2/- 6/-");
  EXPECT_EQ(db.Scalar("SELECT encode(classification, 'hex') FROM geolift.point_patches_1"), "0201");
  EXPECT_EQ(db.Scalar("SELECT string_agg(recon_id || ':' || encode(classification, 'hex'), ' ') "
                      "FROM geolift.point_patch_classes"),
            "1:0609");
  // Deleting the reconstruction drops its classes' partition too.
  conn.Exec("DELETE FROM geolift.reconstructions WHERE id = 1");
  EXPECT_EQ(db.Scalar("SELECT to_regclass('geolift.point_patch_classes_1') IS NULL"), "t");
}

}  // namespace
}  // namespace geolift
