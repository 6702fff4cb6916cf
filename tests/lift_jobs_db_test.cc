// Issue 17, "tiles lift independently and still meet exactly": a sharded lift (`geolift jobs
// submit lift --tile-m M`, two `geolift worker` processes) stores, for every feature, the mesh a
// one-process `geolift lift` of the same input stores, byte for byte (the EWKB and every other
// column), on maps where that answer is known: Delft's BGT map and AHN3 lidar (real overlaps,
// stitched ground with walls, stairs, terrain-based buildings) with a lawn layer added that runs
// under buildings and across tile edges and corners, at tile sizes from smaller than many
// features to larger than the map; the TU Delft campus footprints; and a job whose worker is
// killed in the middle of a tile, which the other worker redoes. After the last unit,
// `geolift lift check --job` finds the model closed and crack-free, as the one-process lift did.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <thread>

#include "tests/support/child_process.h"
#include "tests/support/jobs_scene.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift::testing {
namespace {

// Every stored column of every mesh, as a digest per feature id.
std::map<int64_t, std::string> MeshDigests(const TestDatabase& db) {
  sql::Connection conn = db.Connect();
  const sql::Result r = conn.Exec(
      "SELECT feature_id, md5(ST_AsEWKB(geom)::text || triangle_kinds::text || rule || '|' || "
      "height_source || '|' || coalesce(height_points::text, '-') || '|' || "
      "coalesce(roof_height_m::text, '-') || '|' || coalesce(base_height_m::text, '-') || '|' || "
      "solid::text || elevated::text || label_id::text || '|' || triangle_count::text) FROM "
      "geolift.meshes ORDER BY feature_id");
  std::map<int64_t, std::string> out;
  for (int i = 0; i < r.Rows(); ++i) out[r.Int(i, 0)] = std::string(r.Text(i, 1));
  return out;
}

// The ids whose meshes differ (or exist on one side only), the first few.
std::string Differences(const std::map<int64_t, std::string>& a,
                        const std::map<int64_t, std::string>& b) {
  std::string out;
  int n = 0;
  for (const auto& [id, digest] : a) {
    const auto it = b.find(id);
    if (it != b.end() && it->second == digest) continue;
    if (++n <= 10) out += fmt::format(" {}{}", id, it == b.end() ? " (missing)" : "");
  }
  for (const auto& [id, digest] : b) {
    if (!a.count(id) && ++n <= 10) out += fmt::format(" {} (extra)", id);
  }
  return n == 0 ? "" : fmt::format("{} meshes differ:{}", n, out);
}

void IngestDelft(const TestDatabase& db) {
  const fs::path delft = SharedDataDir() / "delft";
  std::vector<std::string> gis = {"ingest", "gis"};
  for (const auto& e : fs::directory_iterator(delft / "bgt_sqlite")) {
    if (e.path().extension() == ".sqlite") gis.push_back(e.path().string());
  }
  std::sort(gis.begin() + 2, gis.end());
  RunOk(db, gis);
  for (const char* las : {"ahn3_cropped_1", "ahn3_cropped_2"}) {
    RunOk(db, {"ingest", "sfm", (delft / "ahn3_las" / (std::string(las) + ".las")).string(),
               "--name", las, "--crs", "EPSG:7415"});
  }
}

// A lawn layer (EPSG:28992): one lawn over the middle of the map, which runs under buildings and
// roads (the overlay cuts it) and is larger than the small tiles; and a field just beyond the
// lidar's east edge, with no points of its own, whose surface follows the ground interpolated
// from the lidar's 2 m cells up to 100 m away.
void AddLawn(const TestDatabase& db, const TempDir& dir) {
  sql::Connection conn = db.Connect();
  const sql::Result e = conn.Exec(
      "SELECT (ST_XMin(x) + ST_XMax(x)) / 2, (ST_YMin(x) + ST_YMax(x)) / 2 FROM (SELECT "
      "ST_Extent(geom) AS x FROM geolift.features) s");
  const double cx = std::round(e.Double(0, 0)), cy = std::round(e.Double(0, 1));
  const double east = conn.Exec("SELECT max(max_x) FROM geolift.point_patches").Double(0, 0);
  auto square = [](double x0, double y0, double x1, double y1) {
    return fmt::format("[[[{0}, {1}], [{2}, {1}], [{2}, {3}], [{0}, {3}], [{0}, {1}]]]", x0, y0, x1,
                       y1);
  };
  const fs::path lawn = dir / "lawn.geojson";
  std::ofstream(lawn) << fmt::format(
      R"({{"type": "FeatureCollection",
  "crs": {{"type": "name", "properties": {{"name": "urn:ogc:def:crs:EPSG::28992"}}}},
  "features": [{{"type": "Feature", "properties": {{"id": "lawn", "class": "plants"}},
   "geometry": {{"type": "Polygon", "coordinates": {}}}}},
  {{"type": "Feature", "properties": {{"id": "field", "class": "plants"}},
   "geometry": {{"type": "Polygon", "coordinates": {}}}}}]}})",
      square(cx - 73.3, cy - 51.7, cx + 68.9, cy + 47.2),
      square(east + 12.1, cy - 31.3, east + 47.9, cy + 28.6));
  RunOk(db, {"ingest", "gis", lawn.string(), "--label-field", "class"});
}

struct Submitted {
  int64_t job = 0;
  int64_t units = 0;
};

Submitted SubmitLift(const TestDatabase& db, double tile_m,
                     const std::vector<std::string>& extra = {}) {
  std::vector<std::string> args = {"jobs",  "submit", "lift", "--tile-m", fmt::format("{}", tile_m),
                                   "--json"};
  args.insert(args.end(), extra.begin(), extra.end());
  const nlohmann::json j = Json(RunGeolift(db, args));
  return {j.value("job", int64_t{0}), j.value("units", int64_t{0})};
}

void ExpectEachUnitDoneOnce(const TestDatabase& db, const Submitted& s) {
  const std::string j = std::to_string(s.job);
  EXPECT_EQ(db.Count("SELECT 1 FROM job_units WHERE job_id = " + j + " AND state = 'done'"),
            s.units);
  EXPECT_EQ(db.Count("SELECT unit_id FROM job_unit_attempts a JOIN job_units u ON u.id = "
                     "a.unit_id WHERE u.job_id = " +
                     j + " AND outcome = 'done' GROUP BY unit_id HAVING count(*) = 1"),
            s.units);
}

// Runs a sharded lift of the whole map with two workers, from an empty meshes table.
Submitted ShardedLift(const TestDatabase& db, double tile_m,
                      const std::vector<std::string>& extra = {}) {
  db.Connect().Exec("DELETE FROM geolift.meshes");
  const Submitted s = SubmitLift(db, tile_m, extra);
  {
    auto a = StartWorker(db, s.job, {"--lease-s", "60"});
    auto b = StartWorker(db, s.job, {"--lease-s", "60"});
    EXPECT_EQ(a->Wait(600), 0) << a->Output() << a->Log();
    EXPECT_EQ(b->Wait(600), 0) << b->Output() << b->Log();
  }
  ExpectEachUnitDoneOnce(db, s);
  return s;
}

// `geolift lift check --job` on the whole model: as closed and crack-free as the one-process lift
// reported its own (Delft: every solid closed, no crack; the campus's real footprints give 3
// open solids to both).
void ExpectChecksLikeOneProcess(const TestDatabase& db, int64_t job, const nlohmann::json& one) {
  const nlohmann::json c =
      Json(RunGeolift(db, {"lift", "check", "--job", std::to_string(job), "--json"}));
  EXPECT_EQ(c["buildings"], one["buildings"]);
  EXPECT_EQ(c["closed_solids"], one["closed_solids"]);
  EXPECT_EQ(c["open_solids"], one["open_solids"]);
  EXPECT_EQ(c["crack_edges"], one["crack_edges"]);
  EXPECT_EQ(c["triangles"], one["triangles"]);
}

// How many features cross a line of the tile grid (their boxes, in the project's local frame),
// and how many cross a corner (both ways).
std::pair<int64_t, int64_t> FeaturesAcrossTiles(const TestDatabase& db, double tile_m) {
  const std::string t = fmt::format("{}", tile_m);
  const std::string x = "floor((ST_XMin(f.geom) - p.origin_x) / " + t +
                        ") <> floor((ST_XMax(f.geom) - p.origin_x) / " + t + ")";
  const std::string y = "floor((ST_YMin(f.geom) - p.origin_y) / " + t +
                        ") <> floor((ST_YMax(f.geom) - p.origin_y) / " + t + ")";
  const std::string from = " FROM geolift.features f, geolift.project p WHERE ";
  return {db.Count("SELECT 1" + from + "(" + x + ") OR (" + y + ")"),
          db.Count("SELECT 1" + from + "(" + x + ") AND (" + y + ")")};
}

TEST(LiftJobsDb, DelftWithALawnLiftedInTilesIsByteIdenticalToOneProcess) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/ahn3_las/ahn3_cropped_1.las");
  TempDir dir;
  TestDatabase db;
  IngestDelft(db);
  AddLawn(db, dir);
  // The lawn runs under buildings: the overlay cuts it. The field's surface is interpolated.
  EXPECT_GT(db.Count("SELECT 1 FROM geolift.features a JOIN geolift.features b ON "
                     "ST_Relate(a.geom, b.geom, '2********') JOIN geolift.labels lb ON lb.id = "
                     "b.label_id AND lb.name = 'building' WHERE a.id = (SELECT max(id) - 1 FROM "
                     "geolift.features)"),
            3);
  const nlohmann::json one = Json(RunGeolift(db, {"lift", "--json"}));
  ASSERT_EQ(one["crack_edges"], 0);
  ASSERT_EQ(one["open_solids"], 0);
  EXPECT_GT(one["overlaps"]["features_cut"].get<int>(), 0);
  EXPECT_GT(one["wall_triangles"].get<int>(), 0);  // stitched neighbours with height jumps
  EXPECT_EQ(db.Scalar("SELECT height_source FROM geolift.meshes WHERE feature_id = (SELECT "
                      "max(id) FROM geolift.features)"),
            "ground interpolated");
  const std::map<int64_t, std::string> whole = MeshDigests(db);
  ASSERT_GT(whole.size(), 500u);

  for (const double tile_m : {60.0, 175.0, 5000.0}) {
    SCOPED_TRACE(fmt::format("--tile-m {}", tile_m));
    const auto [across, corners] = FeaturesAcrossTiles(db, tile_m);
    if (tile_m < 1000) {
      EXPECT_GT(across, 20);
      EXPECT_GT(corners, 2);
    }
    const Submitted s = ShardedLift(db, tile_m);
    // The grid's lines run through the project origin, near the map's centre: a tile larger
    // than the map gives a unit per quadrant.
    if (tile_m < 1000) {
      EXPECT_GT(s.units, tile_m < 100 ? 15 : 3);
    } else {
      EXPECT_LE(s.units, 4);
    }
    EXPECT_EQ(Differences(whole, MeshDigests(db)), "");
    ExpectChecksLikeOneProcess(db, s.job, one);
  }
  // The check recorded the sharded run as geolift lift records its own: the rules and the points.
  EXPECT_EQ(db.Scalar("SELECT report->'point_sources' FROM geolift.lift_runs ORDER BY id DESC "
                      "LIMIT 1"),
            R"(["ahn3_cropped_1", "ahn3_cropped_2"])");
}

TEST(LiftJobsDb, TheCampusLiftedInTilesIsByteIdenticalToOneProcess) {
  GEOLIFT_REQUIRE_SHARED_DATA("tudcampus/tudcampus.geojson");
  TestDatabase db;
  RunOk(db, {"ingest", "gis", (SharedDataDir() / "tudcampus/tudcampus.geojson").string(), "--label",
             "building"});
  const nlohmann::json one = Json(RunGeolift(db, {"lift", "--json"}));
  const std::map<int64_t, std::string> whole = MeshDigests(db);
  ASSERT_GT(whole.size(), 1500u);
  const Submitted s = ShardedLift(db, 250);
  EXPECT_GT(s.units, 10);
  EXPECT_EQ(Differences(whole, MeshDigests(db)), "");
  ExpectChecksLikeOneProcess(db, s.job, one);
}

TEST(LiftJobsDb, AKilledWorkersTileIsRedoneAndTheModelIsTheOneProcessModel) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/ahn3_las/ahn3_cropped_1.las");
  TestDatabase db;
  IngestDelft(db);
  const nlohmann::json one = Json(RunGeolift(db, {"lift", "--json"}));
  const std::map<int64_t, std::string> whole = MeshDigests(db);
  db.Connect().Exec("DELETE FROM geolift.meshes");
  const Submitted s = SubmitLift(db, 150);
  ASSERT_GT(s.units, 2);
  auto victim = StartWorker(db, s.job, {"--lease-s", "3"});
  const int64_t unit = StopInTheMiddleOfAUnit(db, *victim);
  ASSERT_GT(unit, 0);
  victim->Signal(SIGKILL);
  EXPECT_EQ(victim->Wait(30), -SIGKILL);
  const std::string u = std::to_string(unit);
  EXPECT_EQ(db.Scalar("SELECT state FROM job_units WHERE id = " + u), "running");
  // A check before the job is whole refuses, naming why.
  const CliResult early = RunGeolift(db, {"lift", "check", "--job", std::to_string(s.job)});
  EXPECT_NE(early.exit_code, 0);
  EXPECT_THAT(early.err, ::testing::HasSubstr("not done"));

  auto other = StartWorker(db, s.job, {"--lease-s", "3"});
  const pid_t other_pid = other->pid();
  EXPECT_EQ(other->Wait(600), 0) << other->Log();
  ExpectEachUnitDoneOnce(db, s);
  EXPECT_EQ(
      db.Scalar("SELECT string_agg(attempt || ' ' || coalesce(outcome, 'open') || ' ' || "
                "(worker LIKE '%:" +
                std::to_string(other_pid) +
                "')::text, ', ' ORDER BY attempt) FROM job_unit_attempts WHERE unit_id = " + u),
      "1 lost false, 2 done true");
  EXPECT_EQ(Differences(whole, MeshDigests(db)), "");
  ExpectChecksLikeOneProcess(db, s.job, one);
}

TEST(LiftJobsDb, BadLiftJobsAreRefusedWithTheReason) {
  TestDatabase db;
  const CliResult empty = RunGeolift(db, {"jobs", "submit", "lift"});
  EXPECT_NE(empty.exit_code, 0);
  EXPECT_THAT(empty.err, ::testing::HasSubstr("ingest a map first"));
  TempDir dir;
  const fs::path map = dir / "map.geojson";
  std::ofstream(map) << R"({"type": "FeatureCollection",
  "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}},
  "features": [{"type": "Feature", "properties": {"class": "building"},
   "geometry": {"type": "Polygon", "coordinates": [[[85000, 447000], [85020, 447000],
     [85020, 447020], [85000, 447020], [85000, 447000]]]}}]})";
  RunOk(db, {"ingest", "gis", map.string(), "--label-field", "class"});
  const CliResult zero = RunGeolift(db, {"jobs", "submit", "lift", "--tile-m", "0"});
  EXPECT_NE(zero.exit_code, 0);
  EXPECT_THAT(zero.err, ::testing::HasSubstr("--tile-m 0"));
  // On Slurm: the array's tasks are workers of the lift job.
  const CliResult dry =
      RunGeolift(db, {"slurm", "submit", "lift", "--tile-m", "800", "--workers", "3", "--dry-run"});
  EXPECT_EQ(dry.exit_code, 0) << dry.err;
  EXPECT_THAT(dry.out, ::testing::HasSubstr("#SBATCH --array=0-2"));
  EXPECT_THAT(dry.out, ::testing::HasSubstr("worker --job JOB_ID"));
  const CliResult not_lift = RunGeolift(db, {"lift", "check", "--job", "7"});
  EXPECT_NE(not_lift.exit_code, 0);
  EXPECT_THAT(not_lift.err, ::testing::HasSubstr("no such job"));
}

}  // namespace
}  // namespace geolift::testing
