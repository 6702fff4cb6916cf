// `geolift build`: the Delft files to CityJSON in one command, against the same job done command by
// command; the lidar's patches against the LAS files; bad input that leaves nothing behind.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "bench/delft_metrics.h"
#include "lift/writers/validate.h"
#include "tests/support/pg_test.h"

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

std::vector<std::string> BgtFiles() {
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(SharedDataDir() / "delft" / "bgt_sqlite")) {
    if (e.path().extension() == ".sqlite") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

fs::path Las(int k) {
  return SharedDataDir() / "delft" / "ahn3_las" / fmt::format("ahn3_cropped_{}.las", k);
}

std::vector<std::string> BuildArgs(const fs::path& out) {
  std::vector<std::string> args = {"build", out.string(), "--crs", "EPSG:28992", "--gis"};
  for (const std::string& f : BgtFiles()) args.push_back(f);
  args.insert(args.end(), {"--points", Las(1).string(), Las(2).string(), "--points-crs",
                           "EPSG:7415", "--json"});
  return args;
}

std::string MeshesDigest(const TestDatabase& db) {
  sql::Connection conn = db.Connect();
  return std::string(conn.Exec("SELECT count(*) || ':' || md5(string_agg(ST_AsEWKB(geom)::text || "
                               "triangle_kinds::text || coalesce(roof_height_m::text, '') || "
                               "coalesce(base_height_m::text, '') || height_source, ',' ORDER BY "
                               "feature_id)) FROM geolift.meshes")
                         .Text(0, 0));
}

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(BuildDb, DelftInOneCommandIsTheCommandsOneByOne) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/ahn3_las/ahn3_cropped_1.las");
  TempDir dir;
  // Command by command, the clouds named as build names them (their file names).
  TestDatabase steps;
  RunOk(steps, {"init", "--crs", "EPSG:28992"});
  std::vector<std::string> gis = {"ingest", "gis"};
  for (const std::string& f : BgtFiles()) gis.push_back(f);
  RunOk(steps, gis);
  for (int k : {1, 2}) {
    RunOk(steps, {"ingest", "sfm", Las(k).string(), "--name", fmt::format("ahn3_cropped_{}", k),
                  "--crs", "EPSG:7415"});
  }
  RunOk(steps, {"lift"});
  const fs::path by_steps = dir / "steps.city.json";
  RunOk(steps, {"export", "cityjson", by_steps.string()});

  // One command.
  TestDatabase db;
  const fs::path out = dir / "delft.city.json";
  const nlohmann::json r = Json(RunGeolift(db, BuildArgs(out)));
  EXPECT_EQ(r["crs"], "EPSG:28992");
  EXPECT_EQ(r["layers"], 12);
  EXPECT_EQ(r["features"], 582);
  ASSERT_EQ(r["clouds"].size(), 2u);
  EXPECT_EQ(r["clouds"][0]["points"], 640510);
  EXPECT_EQ(r["clouds"][1]["points"], 208432);
  EXPECT_EQ(r["lift"]["points"], 848942);
  EXPECT_EQ(r["lift"]["open_solids"], 0);
  EXPECT_EQ(r["lift"]["crack_edges"], 0);
  EXPECT_EQ(r["lift"]["closed_solids"], r["lift"]["buildings"]);
  for (const char* step : {"connect", "init", "gis", "points", "lift", "export", "commit", "total"})
    EXPECT_TRUE(r["seconds"].contains(step)) << step;

  // The same model in the database and the same file as the commands one by one.
  EXPECT_EQ(MeshesDigest(db), MeshesDigest(steps));
  ASSERT_TRUE(fs::exists(out));
  EXPECT_TRUE(ReadFile(out) == ReadFile(by_steps)) << "the CityJSON files differ";
  const auto problems = lift::CheckCityJson(nlohmann::json::parse(ReadFile(out)));
  EXPECT_TRUE(problems.empty()) << problems.front();

  // The lidar is stored in patches, and the view gives back every point of the LAS files.
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.reconstructions WHERE point_storage = 'patches'"), 2);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_point_rows"), 0);
  EXPECT_EQ(db.Scalar("SELECT sum(point_count) FROM geolift.point_patches"), "848942");
  EXPECT_EQ(db.Scalar("SELECT max(point_count) FROM geolift.point_patches"), "200");
  for (int k : {1, 2}) {
    // Ids run 0 .. n-1 without a gap or a repeat.
    const std::string per_cloud = db.Scalar(fmt::format(
        "SELECT count(*) || ' ' || count(DISTINCT point_id) || ' ' || min(point_id) || ' ' || "
        "max(point_id) FROM geolift.sfm_points p JOIN geolift.reconstructions r ON r.id = "
        "p.recon_id WHERE r.name = 'ahn3_cropped_{}'",
        k));
    const int64_t n = k == 1 ? 640510 : 208432;
    EXPECT_EQ(per_cloud, fmt::format("{} {} 0 {}", n, n, n - 1));
  }
  // Classes, positions: the view's points of classes 2, 6 and 9 are the LAS reader's.
  const auto las = bench::ReadLasPoints({Las(1), Las(2)}, {2, 6, 9}, nullptr);
  double sum_x = 0, sum_y = 0, sum_z = 0;
  for (const auto& p : las) {
    sum_x += p.x_m;
    sum_y += p.y_m;
    sum_z += p.z_m;
  }
  sql::Connection conn = db.Connect();
  sql::Result sums = conn.Exec(
      "SELECT count(*), sum(x), sum(y), sum(z) FROM geolift.sfm_points WHERE classification IN "
      "(2, 6, 9)");
  EXPECT_EQ(sums.Int(0, 0), static_cast<int64_t>(las.size()));
  EXPECT_NEAR(sums.Double(0, 1), sum_x, 1e-6 * las.size());
  EXPECT_NEAR(sums.Double(0, 2), sum_y, 1e-6 * las.size());
  EXPECT_NEAR(sums.Double(0, 3), sum_z, 1e-6 * las.size());
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.sfm_points WHERE intensity IS NULL OR rgb IS NOT NULL"),
            0)
      << "AHN3 point format 1 has intensity and no colour";

  // Twice is harmless: the layers and clouds are swapped for the same ones, the model is the same.
  const nlohmann::json again = Json(RunGeolift(db, BuildArgs(out)));
  EXPECT_EQ(again["features"], 582);
  EXPECT_EQ(db.Count("geolift.layers"), 12);
  EXPECT_EQ(db.Count("geolift.reconstructions"), 2);
  EXPECT_EQ(MeshesDigest(db), MeshesDigest(steps));
}

TEST(BuildDb, BadInputLeavesTheDatabaseAndTheDiskAsTheyWere) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/ahn3_las/ahn3_cropped_2.las");
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", BgtFiles().front()});
  const std::string before = db.Fingerprint();
  // A LAS file cut off in the middle of its points.
  const fs::path cut = dir / "cut.las";
  {
    const std::string whole = ReadFile(Las(2));
    std::ofstream(cut, std::ios::binary).write(whole.data(), whole.size() / 2);
  }
  const fs::path out = dir / "model.city.json";
  std::ofstream(out) << "an earlier model";  // stays as it was
  std::vector<std::string> args = {"build", out.string(), "--gis"};
  for (const std::string& f : BgtFiles()) args.push_back(f);
  args.insert(args.end(), {"--points", Las(1).string(), cut.string(), "--points-crs", "EPSG:7415"});
  const CliResult r = RunGeolift(db, args);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("cut.las"), std::string::npos) << "the error names the file: " << r.err;
  EXPECT_EQ(db.Fingerprint(), before) << "a failed build must leave the database as it was";
  EXPECT_EQ(ReadFile(out), "an earlier model");
  for (const auto& e : fs::directory_iterator(dir.path())) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(name == "model.city.json" || name == "cut.las") << "left behind: " << e.path();
  }
}

TEST(BuildDb, UsageErrorsExitWithTwo) {
  TempDir dir;
  TestDatabase db;
  const std::string before = db.Fingerprint();
  const std::string map = (SharedDataDir() / "tudcampus" / "tudcampus.geojson").string();
  // Points without their CRS: build takes clouds in map coordinates only.
  const CliResult no_crs =
      RunGeolift(db, {"build", (dir / "m.json").string(), "--gis", map, "--points", map});
  EXPECT_EQ(no_crs.exit_code, 2);
  EXPECT_NE(no_crs.err.find("--points-crs"), std::string::npos) << no_crs.err;
  // No map; the same file twice.
  EXPECT_EQ(RunGeolift(db, {"build", (dir / "m.json").string()}).exit_code, 2);
  const CliResult twice = RunGeolift(db, {"build", (dir / "m.json").string(), "--gis", map, map});
  EXPECT_EQ(twice.exit_code, 2);
  EXPECT_NE(twice.err.find("twice"), std::string::npos) << twice.err;
  // A project CRS that is not projected in metres.
  const CliResult geographic =
      RunGeolift(db, {"build", (dir / "m.json").string(), "--gis", map, "--crs", "EPSG:4326"});
  EXPECT_EQ(geographic.exit_code, 2) << geographic.err;
  EXPECT_EQ(db.Fingerprint(), before);
  // The help says what it is the same as.
  const CliResult help = RunGeolift(db, {"build", "--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("geolift ingest gis"), std::string::npos) << help.out;
}

}  // namespace
}  // namespace geolift
