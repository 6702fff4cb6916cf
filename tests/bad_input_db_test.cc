// Bad input through the real CLI against the real database (issue 13, items 6, 7 and 10): each is
// refused with an error naming the file (or flag) and the reason, exit 1 (2 for usage), and the
// database is left exactly as it was (its fingerprint); or, where stated, it is a warning.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::RunGeolift;
using testing::RunOk;
using testing::SharedDataDir;
using testing::TempDir;
using testing::TestDatabase;

void WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

std::string Square(double x0, double y0, double size, const std::string& properties = "{}") {
  return fmt::format(
      R"({{"type": "Feature", "properties": {4}, "geometry": {{"type": "Polygon", "coordinates": [[[{0}, {1}], [{2}, {1}], [{2}, {3}], [{0}, {3}], [{0}, {1}]]]}}}})",
      x0, y0, x0 + size, y0 + size, properties);
}

std::string GeoJson(const std::string& features) {
  return R"({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}}, "features": [)" +
         features + "]}";
}

// Runs a command that must be refused: its exit code, a text its stderr must hold, and the
// database unchanged.
void ExpectRefused(const TestDatabase& db, const std::vector<std::string>& args, int exit_code,
                   const std::vector<std::string>& expect, int timeout_s = 300) {
  const std::string before = db.Fingerprint();
  const CliResult r = RunGeolift(db, args, {}, timeout_s);
  std::string command;
  for (const auto& a : args) command += a + " ";
  EXPECT_EQ(r.exit_code, exit_code) << command << "\n" << r.err;
  for (const std::string& text : expect)
    EXPECT_NE(r.err.find(text), std::string::npos) << command << ": no '" << text << "' in\n"
                                                   << r.err;
  EXPECT_EQ(r.err.find("internal error"), std::string::npos) << r.err;
  EXPECT_EQ(db.Fingerprint(), before) << command << " changed the database";
}

nlohmann::json Camera(int width, int height) {
  return {{"name", "big.jpg"},
          {"width", width},
          {"height", height},
          {"model", "PINHOLE"},
          {"params", {1000, 1000, width / 2.0, height / 2.0}},
          {"qvec", {1, 0, 0, 0}},
          {"tvec", {-90000, -450000, 0}},
          {"crs", "EPSG:28992"}};
}

// --- Item 6: absurd sizes -------------------------------------------------------------------

TEST(BadInputDb, AnAbsurdCameraSizeIsRefusedAtTheDoor) {
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  WriteFile(dir / "big.json", Camera(100000, 100000).dump());
  ExpectRefused(db, {"image", "add", (dir / "big.json").string()}, 1,
                {"big.json", "\"width\" = 100000 is not a usable image size (1 to 65535 pixels)"});
  WriteFile(dir / "many.json", Camera(30000, 30000).dump());
  ExpectRefused(db, {"image", "add", (dir / "many.json").string()}, 1,
                {"many.json", "900000000 pixels, past the limit of 268435456"});
}

synth::SynthScene LiftedScene(const TestDatabase& db, const fs::path& dir) {
  synth::SynthOptions o;
  o.seed = 3;
  o.buildings = 3;
  o.cameras = 3;
  o.points_per_building = 300;
  o.ground_points = 300;
  o.image_width_px = 160;
  o.image_height_px = 120;
  o.focal_length_px = 140;
  synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir, "test");
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  RunOk(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string()});
  RunOk(db, {"lift"});
  return scene;
}

// A database written before the limit may hold an absurd image: the batch says which and renders
// the others (it used to abort with "internal error: std::bad_alloc").
TEST(BadInputDb, AContextBatchReportsABadImageAndRendersTheOthers) {
  TempDir dir;
  TestDatabase db;
  const synth::SynthScene scene = LiftedScene(db, dir.path());
  ASSERT_EQ(scene.cameras.size(), 3u);
  const std::string bad = scene.cameras[1].name;
  db.Connect().Query(
      "UPDATE geolift.posed_images SET width = 100000, height = 100000 WHERE name = $1", bad);
  const fs::path out = dir / "ctx";
  const CliResult r = RunGeolift(db, {"context", "--all", "--out", out.string(), "--json"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("image " + bad + ": camera size 100000 x 100000 is past the limit"),
            std::string::npos)
      << r.err;
  const nlohmann::json report = nlohmann::json::parse(r.out);
  EXPECT_EQ(report["rendered"], 2);
  ASSERT_EQ(report["failed"].size(), 1u);
  EXPECT_EQ(report["failed"][0]["name"], bad);
  for (const auto& camera : scene.cameras) {
    EXPECT_EQ(fs::exists(out / camera.name / "context.json"), camera.name != bad) << camera.name;
  }
}

// --- Item 7: exceptions that escaped, special files -------------------------------------------

TEST(BadInputDb, OverflowingNumbersAndSpecialFilesAreErrorsNotCrashesOrHangs) {
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  std::string camera = Camera(100, 100).dump();
  camera.replace(camera.find("[1,0,0,0]"), 9, "[1e999,0,0,0]");
  WriteFile(dir / "inf.json", camera);
  ExpectRefused(db, {"image", "add", (dir / "inf.json").string()}, 1,
                {"inf.json: not usable JSON", "1e999"});

  WriteFile(dir / "map.geojson", GeoJson(Square(90000, 450000, 10)));
  ExpectRefused(db,
                {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "x",
                 "--label-map", "/proc/self/mem"},
                1, {"/proc/self/mem: read error"});

  // A FIFO with no writer used to block ingest forever; the timeout makes a hang a failure.
  ASSERT_EQ(mkfifo((dir / "pipe.geojson").c_str(), 0600), 0);
  ExpectRefused(db, {"ingest", "gis", (dir / "pipe.geojson").string()}, 1,
                {"pipe.geojson: is a FIFO"}, 30);
  ASSERT_EQ(mkfifo((dir / "pipe.ply").c_str(), 0600), 0);
  ExpectRefused(db, {"ingest", "sfm", (dir / "pipe.ply").string(), "--name", "p"}, 1,
                {"pipe.ply: is a FIFO"}, 30);
  ExpectRefused(db, {"image", "add", (dir / "pipe.ply").string()}, 1, {"is a FIFO"}, 30);
  ExpectRefused(db, {"lift", "--rules", (dir / "pipe.ply").string()}, 1, {"is a FIFO"}, 30);
}

// --- Item 10: silently accepted or changed --------------------------------------------------

TEST(BadInputDb, EmptyFlagValuesAreUsageErrors) {
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  WriteFile(dir / "map.geojson", GeoJson(Square(90000, 450000, 10)));
  const std::string map = (dir / "map.geojson").string();
  ExpectRefused(db, {"ingest", "gis", map, "--label", ""}, 2, {"--label", "empty"});
  ExpectRefused(db, {"ingest", "gis", map, "--label-field", ""}, 2, {"--label-field", "empty"});
  ExpectRefused(db, {"ingest", "gis", map, "--crs", ""}, 2, {"--crs", "empty"});
  ExpectRefused(db, {"lift", "--label", ""}, 2, {"--label", "empty"});
}

// A shapefile whose .cpg says UTF-8 but whose .dbf holds Latin-1 ("M\xe9xico"): the real file
// from the mbostock corpus, with that .cpg added.
TEST(BadInputDb, TextThatIsNotUtf8IsRefusedNamingTheFile) {
  const fs::path corpus = SharedDataDir() / "bad_inputs/mbostock_shapefile/test";
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/mbostock_shapefile/test/latin1-property.dbf");
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  for (const char* ext : {".shp", ".shx", ".dbf", ".prj"})
    fs::copy_file(corpus / (std::string("latin1-property") + ext), dir / (std::string("l") + ext));
  WriteFile(dir / "l.cpg", "UTF-8");
  ExpectRefused(db, {"ingest", "gis", (dir / "l.shp").string(), "--crs", "EPSG:28992"}, 1,
                {"l.shp", "the value of field 'name' is not valid UTF-8"});

  // A GeoJSON string with a NUL (\u0000) used to be cut short there.
  WriteFile(dir / "nul.geojson", GeoJson(Square(90000, 450000, 10, R"({"name": "a\u0000b"})")));
  ExpectRefused(db, {"ingest", "gis", (dir / "nul.geojson").string()}, 1,
                {"nul.geojson:1: a string holds a NUL character"});
}

TEST(BadInputDb, ALabelMapMayOnlyUseDeclaredOrKnownLabels) {
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  WriteFile(dir / "map.geojson", GeoJson(Square(90000, 450000, 10, R"({"kind": "shed"})")));
  WriteFile(dir / "typo.yaml", "shed: buidling\n");
  ExpectRefused(db,
                {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "kind",
                 "--label-map", (dir / "typo.yaml").string()},
                1, {"typo.yaml", "'buidling'", "labels:"});
  // Declared, it is added; a known label needs no declaration.
  WriteFile(dir / "declared.yaml", "labels:\n  shed: [10, 20, 30]\nmap:\n  shed: shed\n");
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "kind",
             "--label-map", (dir / "declared.yaml").string()});
  EXPECT_EQ(db.Scalar("SELECT count(*) FROM geolift.labels WHERE name = 'shed'"), "1");
  WriteFile(dir / "known.yaml", "shed: building\n");
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "kind",
             "--label-map", (dir / "known.yaml").string(), "--replace"});
}

TEST(BadInputDb, LiftRefusesUnknownNamesAndAbsurdHeights) {
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  WriteFile(dir / "map.geojson", GeoJson(Square(90000, 450000, 10)));
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label", "building"});
  ExpectRefused(db, {"lift", "--label", "buildings"}, 1,
                {"--label: the label 'buildings' is not in the project", "building"});
  ExpectRefused(db, {"lift", "--layer", "nope"}, 1, {"--layer: the layer 'nope'", "map"});
  WriteFile(dir / "rules.yaml",
            "point_sources: [lidar]\nrules:\n  - name: all\n    match: {}\n    lift: ground\n"
            "    height: [{default_m: 0}]\n");
  ExpectRefused(db, {"lift", "--rules", (dir / "rules.yaml").string()}, 1,
                {"rules.yaml: point_sources: the reconstruction 'lidar' is not in the project"});
  ExpectRefused(db, {"lift", "set", "1", "--height", "1e308"}, 2,
                {"--height 1e+308 is not a usable height"});
  ExpectRefused(db, {"lift", "set", "1", "--base", "-20000"}, 2, {"--base -20000"});
}

// Points only (the real mbostock file): nothing stored, so the project must stay without a CRS.
TEST(BadInputDb, AFirstIngestThatStoresNoPolygonDoesNotFixTheCrs) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/mbostock_shapefile/test/points.shp");
  TestDatabase db;
  const fs::path points = SharedDataDir() / "bad_inputs/mbostock_shapefile/test/points.shp";
  ExpectRefused(db, {"ingest", "gis", points.string(), "--crs", "EPSG:28992"}, 1,
                {"points.shp holds no polygon", "geolift init --crs"});
  EXPECT_EQ(db.Count("geolift.project"), 0);
}

TEST(BadInputDb, PolygonsFarFromTheProjectAreAcceptedWithAWarning) {
  TempDir dir;
  TestDatabase db;
  WriteFile(dir / "near.geojson", GeoJson(Square(90000, 450000, 10)));
  RunOk(db, {"ingest", "gis", (dir / "near.geojson").string(), "--label", "building"});
  // 10,000 km north: as a swapped or wrong CRS would put it.
  WriteFile(dir / "far.geojson", GeoJson(Square(90000, 10450000, 10)));
  const CliResult r =
      RunGeolift(db, {"ingest", "gis", (dir / "far.geojson").string(), "--label", "building"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("far.geojson layer far: its polygons reach 10000 km from the project"),
            std::string::npos)
      << r.err;
  const CliResult near = RunGeolift(
      db, {"ingest", "gis", (dir / "near.geojson").string(), "--label", "building", "--replace"});
  EXPECT_EQ(near.err.find("km from the project"), std::string::npos) << near.err;
}

TEST(BadInputDb, GcpFilesMirroredOrWrongAreRefusedNamingTheFileAndABomIsSkipped) {
  TempDir dir;
  TestDatabase db;
  synth::SynthOptions o;
  o.seed = 5;
  o.buildings = 3;
  o.cameras = 3;
  o.points_per_building = 200;
  o.ground_points = 200;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir.path(), "test");
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  const std::string csv = synth::GcpCsv(scene);
  // map_x and map_y swapped in the header: a reflection of the map.
  std::string mirrored = csv;
  mirrored.replace(mirrored.find("map_x,map_y"), 11, "map_y,map_x");
  WriteFile(dir / "mirrored.csv", mirrored);
  ExpectRefused(db, {"align", "campus", "--gcp", (dir / "mirrored.csv").string()}, 1,
                {"mirrored.csv: ", "mirror image"});
  // A duplicated row: the message names the file, not only the lines.
  const size_t first_row = csv.find('\n') + 1;
  const std::string row = csv.substr(first_row, csv.find('\n', first_row) + 1 - first_row);
  WriteFile(dir / "twice.csv", csv + row);
  ExpectRefused(db, {"align", "campus", "--gcp", (dir / "twice.csv").string()}, 1,
                {"twice.csv: the GCPs on lines", "duplicated row"});
  // A byte order mark (as spreadsheet programs write) is skipped.
  WriteFile(dir / "bom.csv", "\xEF\xBB\xBF" + csv);
  RunOk(db, {"align", "campus", "--gcp", (dir / "bom.csv").string()});
}

TEST(BadInputDb, AnImageNameThatIsNotUtf8IsRefused) {
  TempDir dir;
  TestDatabase db;
  synth::SynthOptions o;
  o.seed = 6;
  o.buildings = 2;
  o.cameras = 2;
  o.points_per_building = 100;
  o.ground_points = 100;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(o);
  synth::WriteScene(scene, dir.path(), "test");
  const fs::path images = dir / "sfm" / "images.txt";
  std::ifstream in(images);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string name = scene.cameras[0].name;
  text.replace(text.find(name), name.size(), "caf\xE9.jpg");
  WriteFile(images, text);
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  ExpectRefused(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"}, 1,
                {"sfm: image", "its name is not valid UTF-8"});
}

}  // namespace
}  // namespace geolift
