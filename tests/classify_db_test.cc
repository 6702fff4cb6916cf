// `geolift classify` against PostGIS: the real Delft map and AHN3 lidar reclassified and compared
// with AHN3's own ground / non-ground classes (the acceptance target of issue 12: at least 95%),
// the source's classes kept, a cloud with classes left alone without --reclassify, errors that
// leave the database as it was, and `geolift align` classifying SfM points in the map frame.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::SharedDataDir;
using testing::TempDir;
using testing::TestDatabase;

void IngestDelft(const TestDatabase& db, int k) {
  const fs::path delft = SharedDataDir() / "delft";
  std::vector<std::string> gis = {"ingest", "gis"};
  for (const auto& e : fs::directory_iterator(delft / "bgt_sqlite")) {
    if (e.path().extension() == ".sqlite") gis.push_back(e.path().string());
  }
  RunOk(db, gis);
  RunOk(db, {"ingest", "sfm", (delft / fmt::format("ahn3_las/ahn3_cropped_{}.las", k)).string(),
             "--name", "ahn3", "--crs", "EPSG:7415"});
}

// Points per class of reconstruction ahn3, through the sfm_points view.
std::map<int, int64_t> ClassCounts(const TestDatabase& db, const std::string& column) {
  sql::Connection conn = db.Connect();
  sql::Result r =
      conn.Exec("SELECT " + column +
                ", count(*) FROM geolift.sfm_points p JOIN geolift.reconstructions r ON "
                "r.id = p.recon_id WHERE r.name = 'ahn3' GROUP BY 1 ORDER BY 1");
  std::map<int, int64_t> out;
  for (int i = 0; i < r.Rows(); ++i) out[r.IsNull(i, 0) ? -1 : r.Int(i, 0)] = r.Int(i, 1);
  return out;
}

class ClassifyDelft : public ::testing::TestWithParam<int> {};

TEST_P(ClassifyDelft, ReclassifiedAhn3AgreesWithItsOwnGroundOnAtLeast95Percent) {
  const int k = GetParam();
  GEOLIFT_REQUIRE_SHARED_DATA(fmt::format("delft/ahn3_las/ahn3_cropped_{}.las", k));
  TestDatabase db;
  IngestDelft(db, k);
  const std::map<int, int64_t> ahn3 = ClassCounts(db, "classification");
  ASSERT_TRUE(ahn3.count(2) && ahn3.count(6)) << "AHN3 comes with ground and building classes";
  int64_t total = 0;
  for (const auto& [c, n] : ahn3) total += n;

  // Without --reclassify the lidar's own classes stay, untouched.
  const std::string before = db.Fingerprint();
  const nlohmann::json kept = Json(RunGeolift(db, {"classify", "ahn3", "--json"}));
  EXPECT_EQ(kept["classified"], false);
  EXPECT_EQ(kept["kept"], "source");
  EXPECT_EQ(kept["points"], total);
  EXPECT_EQ(kept["classes"]["ground"], ahn3.at(2));
  EXPECT_EQ(db.Fingerprint(), before);

  const nlohmann::json r = Json(RunGeolift(db, {"classify", "ahn3", "--reclassify", "--json"}));
  EXPECT_EQ(r["classified"], true);
  EXPECT_EQ(r["points"], total);
  EXPECT_EQ(r["agreement_points"], total);
  EXPECT_GE(r["agreement_with_source"].get<double>(), 0.95);
  EXPECT_EQ(r["source_saved"], true);
  EXPECT_GT(r["classes"]["ground"].get<int64_t>(), 0);
  EXPECT_GT(r["classes"]["building"].get<int64_t>(), 0);
  EXPECT_EQ(r["source_classes"]["ground"], ahn3.at(2));
  // What the database holds is what the report says, and the source's classes are kept.
  const std::map<int, int64_t> ours = ClassCounts(db, "classification");
  int64_t sum = 0;
  for (const auto& [c, n] : ours) {
    EXPECT_EQ(r["classes"][c == 2   ? "ground"
                           : c == 6 ? "building"
                           : c == 1 ? "unclassified"
                           : c == 9 ? "water"
                           : c == 5 ? "high_vegetation"
                                    : "class_" + std::to_string(c)],
              n)
        << c;
    sum += n;
  }
  EXPECT_EQ(sum, total);
  EXPECT_EQ(ClassCounts(db, "source_classification"), ahn3);
  // The agreement, recomputed by SQL from the two columns.
  const int64_t agreeing = db.Count(
      "SELECT 1 FROM geolift.sfm_points WHERE (classification = 2) = (source_classification = 2)");
  EXPECT_NEAR(static_cast<double>(agreeing) / total, r["agreement_with_source"].get<double>(),
              1e-12);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.point_classifications WHERE is_current AND "
                     "method = 'smrf-map' AND source_saved"),
            1);
  // The patches stay in their storage order (patch order, as ingested: the lift reads them so).
  EXPECT_EQ(db.Count("SELECT 1 FROM (SELECT patch, row_number() OVER (ORDER BY ctid) - 1 AS k FROM "
                     "geolift.point_patches) s WHERE patch <> k"),
            0);

  // Again: the source's classes stay the source's (not the first run's), the result is the same.
  const nlohmann::json again = Json(RunGeolift(db, {"classify", "ahn3", "--reclassify", "--json"}));
  EXPECT_EQ(again["agreement_with_source"], r["agreement_with_source"]);
  EXPECT_EQ(again["source_saved"], false);
  EXPECT_EQ(ClassCounts(db, "source_classification"), ahn3);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.point_classifications"), 2);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.point_classifications WHERE is_current"), 1);
  // Without --reclassify now: geolift's own classes are kept.
  const nlohmann::json kept_ours = Json(RunGeolift(db, {"classify", "ahn3", "--json"}));
  EXPECT_EQ(kept_ours["kept"], "geolift");
}

INSTANTIATE_TEST_SUITE_P(Ahn3, ClassifyDelft, ::testing::Values(1, 2));

TEST(ClassifyDb, UnknownNameAndBadOptionsLeaveTheDatabaseAsItWas) {
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  const std::string before = db.Fingerprint();
  const testing::CliResult unknown = RunGeolift(db, {"classify", "nosuch"});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_NE(unknown.err.find("no reconstruction named 'nosuch'"), std::string::npos) << unknown.err;
  const testing::CliResult bad = RunGeolift(db, {"classify", "nosuch", "--cell", "0"});
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
  EXPECT_EQ(db.Fingerprint(), before);
  const testing::CliResult help = RunGeolift(db, {"classify", "--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--reclassify"), std::string::npos);
  EXPECT_NE(help.out.find("source_classification"), std::string::npos);
}

TEST(ClassifyDb, AlignClassifiesSfmPointsInTheMapFrame) {
  TempDir dir;
  synth::SynthOptions o;
  o.seed = 5;
  o.buildings = 6;
  o.cameras = 8;
  o.points_per_building = 300;
  o.ground_points = 800;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir.path(), "test");
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  // Before alignment the points are in their own frame: nothing to classify against yet.
  const testing::CliResult early = RunGeolift(db, {"classify", "campus"});
  EXPECT_EQ(early.exit_code, 1);
  EXPECT_NE(early.err.find("align it first"), std::string::npos) << early.err;

  const nlohmann::json aligned =
      Json(RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string(), "--json"}));
  EXPECT_EQ(aligned["classification"]["classified"], true);
  const int64_t points = db.Count("SELECT 1 FROM geolift.sfm_point_rows");
  EXPECT_EQ(aligned["classification"]["points"], points);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_point_rows WHERE classification IS NULL"), 0);
  // The generator's ground is at z = 0 and its buildings stand on it: the points the filter calls
  // ground lie there, and the points it calls building are above it.
  EXPECT_GT(db.Count("SELECT 1 FROM geolift.sfm_points WHERE classification = 2"), 0);
  EXPECT_GT(db.Count("SELECT 1 FROM geolift.sfm_points WHERE classification = 6"), 0);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE classification = 2 AND "
                     "abs(ST_Z(geom)) > 0.6"),
            0);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE classification = 6 AND "
                     "ST_Z(geom) < 0.4"),
            0);
  // Classified by geolift: kept without --reclassify, no source classes to compare with.
  const nlohmann::json kept = Json(RunGeolift(db, {"classify", "campus", "--json"}));
  EXPECT_EQ(kept["kept"], "geolift");
  const nlohmann::json again =
      Json(RunGeolift(db, {"classify", "campus", "--reclassify", "--json"}));
  EXPECT_EQ(again["classified"], true);
  EXPECT_FALSE(again.contains("agreement_with_source"));
  EXPECT_EQ(again["classes"], aligned["classification"]["classes"]);
}

}  // namespace
}  // namespace geolift
