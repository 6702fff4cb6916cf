// `geolift align`, `images` and `image add/export` end to end against PostGIS: synthetic campuses
// with exact ground truth, the real Berlin OpenSfM model and its ground control points, and the
// errors that must leave the database as it was.
#include "ingest/align_db.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <ogr_spatialref.h>

#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>

#include "core/camera_file.h"
#include "core/process.h"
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

synth::SynthScene WriteCampus(const fs::path& dir, uint64_t seed) {
  synth::SynthOptions o;
  o.seed = seed;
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
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
}

void ExpectTruth(const nlohmann::json& j, const synth::SynthScene& scene, double tolerance_m) {
  const synth::Similarity3& truth = scene.map_from_sfm;
  EXPECT_NEAR(j["scale"].get<double>(), truth.scale, 1e-9 * truth.scale + tolerance_m / 300);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(j["rotation"][r][c].get<double>(), truth.rotation(r, c),
                  1e-9 + tolerance_m / 300);
  }
  // The translation matters where the site is: compare where both put the scene's points.
  Sim3d est;
  est.scale = j["scale"];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) est.rotation(r, c) = j["rotation"][r][c];
    est.translation[r] = j["translation"][r];
  }
  double worst = 0;
  for (const auto& p : scene.points) worst = std::max(worst, (est * p.xyz_sfm - p.xyz_map).norm());
  EXPECT_LT(worst, tolerance_m);
}

TEST(AlignDb, GcpAlignmentPosesImagesAndPositionsPoints) {
  TempDir dir;
  const synth::SynthScene scene = WriteCampus(dir.path(), 11);
  TestDatabase db;
  IngestCampus(db, dir.path());
  const nlohmann::json j =
      Json(RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string(), "--json"}));
  EXPECT_EQ(j["method"], "gcp-3d");
  EXPECT_LT(j["rms_m"].get<double>(), 1e-6);
  std::ifstream gcp_file(dir / "gcp.csv");
  const auto rows = std::count(std::istreambuf_iterator<char>(gcp_file), {}, '\n') - 1;
  EXPECT_EQ(j["gcps"].size(), static_cast<size_t>(rows));
  EXPECT_GT(rows, 20);
  ExpectTruth(j, scene, 1e-6);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.alignments WHERE is_current"), 1);
  const nlohmann::json info = Json(RunGeolift(db, {"info", "--json"}));
  ASSERT_EQ(info["alignments"].size(), 1u);
  EXPECT_EQ(info["alignments"][0]["reconstruction"], "campus");
  EXPECT_EQ(info["alignments"][0]["method"], "gcp-3d");
  EXPECT_EQ(info["posed_images"]["by_source"]["sfm:campus"], scene.cameras.size());

  // Every camera is now a posed image equal to the generator's own camera file.
  const nlohmann::json images = Json(RunGeolift(db, {"images", "--json"}));
  ASSERT_EQ(images.size(), scene.cameras.size());
  for (const auto& cam : scene.cameras) {
    const PosedCamera truth = ReadCameraFile(dir / "cameras" / synth::CameraJsonFileName(cam));
    const CliResult exported = RunGeolift(db, {"image", "export", cam.name});
    ASSERT_EQ(exported.exit_code, 0) << exported.err;
    const PosedCamera got = ParseCameraJson(nlohmann::json::parse(exported.out), "export");
    EXPECT_EQ(got.name, truth.name);
    EXPECT_EQ(got.camera.model, truth.camera.model);
    EXPECT_EQ(got.camera.params, truth.camera.params);
    EXPECT_EQ(got.crs, "EPSG:28992");
    EXPECT_LT(got.cam_from_map.rotation.angularDistance(truth.cam_from_map.rotation), 1e-9);
    EXPECT_LT((got.cam_from_map.Origin() - truth.cam_from_map.Origin()).norm(), 1e-6) << cam.name;
  }
  // The points' map geometry is the generator's map position, and it is indexed.
  sql::Connection conn = db.Connect();
  sql::Result pts = conn.Exec(
      "SELECT point_id, ST_X(geom), ST_Y(geom), ST_Z(geom), ST_SRID(geom) FROM geolift.sfm_points "
      "ORDER BY point_id");
  ASSERT_EQ(pts.Rows(), static_cast<int>(scene.points.size()));
  double worst = 0;
  for (int i = 0; i < pts.Rows(); ++i) {
    const auto& p = scene.points[i];
    ASSERT_EQ(pts.Int(i, 0), p.point3d_id);
    EXPECT_EQ(pts.Int(i, 4), 28992);
    worst = std::max(
        worst,
        (Eigen::Vector3d(pts.Double(i, 1), pts.Double(i, 2), pts.Double(i, 3)) - p.xyz_map).norm());
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_EQ(db.Count("SELECT 1 FROM pg_indexes WHERE schemaname = 'geolift' AND indexdef LIKE "
                     "'%gist (geom)%' AND tablename LIKE 'sfm_points_%'"),
            1);
  // A selection by polygon works: the facade points of a building lie on its footprint's boundary.
  EXPECT_GT(db.Count("SELECT 1 FROM geolift.sfm_points p JOIN geolift.features f ON "
                     "ST_DWithin(f.geom, p.geom, 0.01) "
                     "WHERE f.label_id = 1"),
            100);

  // Aligning again keeps the earlier alignment as history and swaps the posed images.
  const nlohmann::json again =
      Json(RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string(), "--json"}));
  EXPECT_EQ(db.Count("geolift.alignments"), 2);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.alignments WHERE is_current"), 1);
  EXPECT_EQ(db.Scalar("SELECT id FROM geolift.alignments WHERE is_current"),
            std::to_string(again["alignment_id"].get<int>()));
  EXPECT_EQ(db.Count("geolift.posed_images"), static_cast<int64_t>(scene.cameras.size()));
  EXPECT_EQ(db.Count("geolift.sfm_points"), static_cast<int64_t>(scene.points.size()));
}

TEST(AlignDb, TwoDimensionalGcpsFromTheCommandLine) {
  TempDir dir;
  const synth::SynthScene scene = WriteCampus(dir.path(), 12);
  // gcp_2d.csv: the same GCPs without heights, as someone clicking corners on a 2D map gives them.
  TestDatabase db;
  IngestCampus(db, dir.path());
  const nlohmann::json j =
      Json(RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp_2d.csv").string(), "--json"}));
  EXPECT_EQ(j["method"], "gcp-2d-gravity");
  EXPECT_EQ(j["details"]["up_used"], "ground plane");
  ExpectTruth(j, scene, 1e-5);
  const CliResult text =
      RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp_2d.csv").string()});
  EXPECT_NE(text.out.find("gcp-2d-gravity"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("GCP residuals"), std::string::npos);
}

TEST(AlignDb, AnOutlierIsReportedOnTheCommandLine) {
  TempDir dir;
  WriteCampus(dir.path(), 13);
  std::ifstream in(dir / "gcp.csv");
  std::ofstream out(dir / "gcp_bad.csv");
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    if (line_number == 5) {  // shift map_x by 20 m: a mistyped corner
      const size_t a = line.find(',', line.find(',', line.find(',') + 1) + 1);
      const size_t b = line.find(',', a + 1);
      line = line.substr(0, a + 1) +
             fmt::format("{}", std::stod(line.substr(a + 1, b - a - 1)) + 20.0) + line.substr(b);
    }
    out << line << "\n";
  }
  out.close();
  TestDatabase db;
  IngestCampus(db, dir.path());
  const nlohmann::json j =
      Json(RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp_bad.csv").string(), "--json"}));
  EXPECT_EQ(j["dropped_line"], 5);
  EXPECT_LT(j["rms_m"].get<double>(), 1e-6);
  const CliResult text =
      RunGeolift(db, {"align", "campus", "--gcp", (dir / "gcp_bad.csv").string()});
  EXPECT_NE(text.out.find("dropped the GCP on line 5"), std::string::npos) << text.out;
}

// The GCP outlier test through the command line: --gcp-sigma, every GCP's normalised residual in
// --json, the text and the stored report, and the old --outlier-factor still accepted.
TEST(AlignDb, TheGcpTestIsReportedAndStored) {
  TempDir dir;
  WriteCampus(dir.path(), 16);
  // Eight GCPs spread over the campus, clicked with 5 cm error, the fourth one 2 m off.
  const std::vector<ingest::Gcp> all = ingest::ReadGcpCsv(dir / "gcp.csv");
  ASSERT_GT(all.size(), 16u);
  std::mt19937_64 rng(16);
  std::normal_distribution<double> click(0.0, 0.05);
  std::ofstream csv(dir / "gcp_noisy.csv");
  csv << "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n";
  for (int k = 0; k < 8; ++k) {
    const ingest::Gcp& g = all[k * (all.size() - 1) / 7];
    const double blunder_m = k == 3 ? 2.0 : 0.0;
    csv << fmt::format("{:.9g},{:.9g},{:.9g},{:.4f},{:.4f},{:.4f}\n", g.sfm.x(), g.sfm.y(),
                       g.sfm.z(), g.map_xy.x() + click(rng) + blunder_m, g.map_xy.y() + click(rng),
                       *g.map_z + click(rng));
  }
  csv.close();
  const int blunder_line = 5;  // the header is line 1
  TestDatabase db;
  IngestCampus(db, dir.path());
  const std::string file = (dir / "gcp_noisy.csv").string();
  const nlohmann::json j =
      Json(RunGeolift(db, {"align", "campus", "--gcp", file, "--gcp-sigma", "0.05", "--json"}));
  EXPECT_EQ(j["dropped_line"], blunder_line);
  const nlohmann::json& test = j["details"]["gcp_test"];
  EXPECT_EQ(test["sigma_source"], "given");
  EXPECT_DOUBLE_EQ(test["sigma_m"].get<double>(), 0.05);
  EXPECT_EQ(test["distribution"], "chi-square(3)");
  const double critical = test["critical_normalised_residual"];
  ASSERT_EQ(j["gcps"].size(), 8u);
  for (const auto& g : j["gcps"]) {
    ASSERT_TRUE(g["normalised_residual"].is_number()) << g.dump();
    if (g["line"] == blunder_line) {
      EXPECT_GT(g["normalised_residual"].get<double>(), critical);
      EXPECT_FALSE(g["used"].get<bool>());
    } else {
      EXPECT_LT(g["normalised_residual"].get<double>(), critical) << g.dump();
    }
    EXPECT_GT(g["leverage"].get<double>(), 0.0);
  }
  // The stored report keeps the same, next to the old keys.
  const nlohmann::json stored =
      nlohmann::json::parse(db.Scalar("SELECT report FROM geolift.alignments WHERE is_current"));
  EXPECT_EQ(stored["dropped_line"], blunder_line);
  EXPECT_EQ(stored["gcp_test"]["sigma_source"], "given");
  ASSERT_EQ(stored["gcps"].size(), 8u);
  for (const auto& g : stored["gcps"]) {
    for (const char* key :
         {"line", "residual_m", "error_m", "used", "leverage", "normalised_residual", "p_value"}) {
      EXPECT_TRUE(g.contains(key)) << key;
    }
  }
  // Without --gcp-sigma it is estimated; the text names the test and prints the column.
  const CliResult text = RunGeolift(db, {"align", "campus", "--gcp", file});
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("dropped the GCP on line 5"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("(estimated from the GCPs kept)"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("normalised"), std::string::npos) << text.out;
  // ... and the estimate from the seven kept is the clicks' accuracy, not the blunder's.
  const nlohmann::json estimated = nlohmann::json::parse(
      db.Scalar("SELECT report FROM geolift.alignments WHERE is_current"))["gcp_test"];
  EXPECT_EQ(estimated["sigma_source"], "estimated");
  EXPECT_NEAR(estimated["after_drop"]["sigma_m"].get<double>(), 0.05, 0.03);
  // Scripts that pass the old factor still run, with a warning.
  const CliResult old =
      RunGeolift(db, {"align", "campus", "--gcp", file, "--outlier-factor", "5", "--json"});
  ASSERT_EQ(old.exit_code, 0) << old.err;
  EXPECT_NE(old.err.find("--outlier-factor is deprecated"), std::string::npos) << old.err;
  EXPECT_EQ(Json(old)["dropped_line"], blunder_line);
  const CliResult bad = RunGeolift(db, {"align", "campus", "--gcp", file, "--gcp-sigma", "0"});
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
}

TEST(AlignDb, ErrorsLeaveTheDatabaseAsItWas) {
  TempDir dir;
  WriteCampus(dir.path(), 14);
  TestDatabase db;
  IngestCampus(db, dir.path());
  std::ofstream(dir / "two.csv")
      << "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n0,0,0,1,1,1\n1,0,0,2,1,1\n";
  std::ofstream(dir / "badrow.csv")
      << "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n0,0,0,1,1,1\n1,0,oops,2,1,1\n";
  const std::string before = db.Fingerprint();
  struct Case {
    std::vector<std::string> args;
    int exit_code;
    const char* message;
  } cases[] = {
      {{"align", "nope", "--gcp", (dir / "gcp.csv").string()}, 1, "no reconstruction named 'nope'"},
      {{"align", "campus", "--gcp", (dir / "two.csv").string()}, 1, "at least 3"},
      {{"align", "campus", "--gcp", (dir / "badrow.csv").string()},
       1,
       "badrow.csv:3: sfm_z 'oops' is not a number"},
      {{"align", "campus", "--gcp", (dir / "gcp.csv").string(), "--from-georef"},
       2,
       "exactly one of"},
      {{"align", "campus", "--from-georef"}, 1, "has no geographic reference"},
      {{"image", "export", "nope.jpg"}, 1, "no posed image named 'nope.jpg'"},
  };
  for (const Case& c : cases) {
    const CliResult r = RunGeolift(db, c.args);
    EXPECT_EQ(r.exit_code, c.exit_code) << fmt::format("{}", fmt::join(c.args, " "));
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
  }
  EXPECT_EQ(db.Fingerprint(), before);
  // A cloud in map coordinates needs no alignment.
  GEOLIFT_REQUIRE_SHARED_DATA("dtcc_minimal/pointcloud.las");
  TestDatabase db2;
  RunOk(db2, {"init", "--crs", "EPSG:3857"});
  RunOk(db2, {"ingest", "sfm", (SharedDataDir() / "dtcc_minimal/pointcloud.las").string(), "--name",
              "cloud", "--crs", "EPSG:3857"});
  const CliResult cloud = RunGeolift(db2, {"align", "cloud", "--gcp", (dir / "gcp.csv").string()});
  EXPECT_EQ(cloud.exit_code, 1);
  EXPECT_NE(cloud.err.find("needs no alignment"), std::string::npos) << cloud.err;
}

TEST(AlignDb, ManualImagesAndAmbiguousNames) {
  TempDir dir;
  const synth::SynthScene scene = WriteCampus(dir.path(), 15);
  TestDatabase db;
  IngestCampus(db, dir.path());
  RunOk(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string()});
  const fs::path camera = dir / "cameras" / synth::CameraJsonFileName(scene.cameras[0]);
  const CliResult added = RunGeolift(db, {"image", "add", camera.string()});
  ASSERT_EQ(added.exit_code, 0) << added.err;
  EXPECT_EQ(RunGeolift(db, {"image", "add", camera.string()}).exit_code, 1)
      << "a second add needs --replace";
  EXPECT_EQ(RunGeolift(db, {"image", "add", camera.string(), "--replace"}).exit_code, 0);
  const CliResult ambiguous = RunGeolift(db, {"image", "export", scene.cameras[0].name});
  EXPECT_EQ(ambiguous.exit_code, 1);
  EXPECT_NE(ambiguous.err.find("ambiguous"), std::string::npos) << ambiguous.err;
  EXPECT_NE(ambiguous.err.find("manual/" + scene.cameras[0].name), std::string::npos)
      << ambiguous.err;
  const CliResult manual = RunGeolift(db, {"image", "export", "manual/" + scene.cameras[0].name,
                                           "-o", (dir / "out.json").string()});
  ASSERT_EQ(manual.exit_code, 0) << manual.err;
  const PosedCamera a = ReadCameraFile(camera), b = ReadCameraFile(dir / "out.json");
  EXPECT_LT((a.cam_from_map.translation - b.cam_from_map.translation).norm(), 1e-6);
  EXPECT_LT(a.cam_from_map.rotation.angularDistance(b.cam_from_map.rotation), 1e-12);

  // Degenerate camera files: refused with the reason, nothing stored.
  const std::string before = db.Fingerprint();
  nlohmann::json good = nlohmann::json::parse(std::ifstream(camera));
  struct Case {
    const char* key;
    nlohmann::json value;
    const char* message;
  } cases[] = {{"width", 0, "not a usable image size"},
               {"qvec", {0.9, 0.1, 0.0, 0.0}, "not a unit quaternion"},
               {"tvec", {1.0, nullptr, 2.0}, "must be a number"},
               {"crs", "EPSG:4326", "the project in EPSG:28992"}};
  for (const Case& c : cases) {
    nlohmann::json bad = good;
    bad[c.key] = c.value;
    std::ofstream(dir / "bad.json") << bad.dump();
    const CliResult r = RunGeolift(db, {"image", "add", (dir / "bad.json").string()});
    EXPECT_EQ(r.exit_code, 1) << c.key;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("bad.json"), std::string::npos) << r.err;
  }
  std::ofstream(dir / "broken.json") << "{\"name\": ";
  EXPECT_NE(
      RunGeolift(db, {"image", "add", (dir / "broken.json").string()}).err.find("not valid JSON"),
      std::string::npos);
  EXPECT_EQ(db.Fingerprint(), before);
}

// Cameras with GPS and no other reference: a robust similarity of their centres to the GPS.
TEST(AlignDb, GpsTaggedCamerasWithNoiseAndAnOutlier) {
  TempDir dir;
  const synth::SynthScene scene = WriteCampus(dir.path(), 16);
  // GPS of each camera: its true centre, 2 m of noise per axis, and one receiver 60 m off.
  OGRSpatialReference rd, wgs;
  rd.importFromEPSG(28992);
  wgs.importFromEPSG(4979);
  rd.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  wgs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> to_wgs(OGRCreateCoordinateTransformation(&rd, &wgs));
  std::mt19937_64 rng(4);
  std::normal_distribution<double> noise(0.0, 2.0);
  std::ofstream gps(dir / "gps.csv");
  gps << "name,lat,lon,alt\n";
  for (size_t i = 0; i < scene.cameras.size(); ++i) {
    Eigen::Vector3d c =
        scene.cameras[i].center_map + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    if (i == 3) c += Eigen::Vector3d(60, -20, 0);
    double x = c.x(), y = c.y(), z = c.z();
    ASSERT_TRUE(to_wgs->Transform(1, &x, &y, &z));
    gps << fmt::format("{},{},{},{}\n", scene.cameras[i].name, y, x, c.z());
  }
  gps.close();
  TestDatabase db;
  IngestCampus(db, dir.path());
  const nlohmann::json j = Json(RunGeolift(
      db, {"align", "campus", "--from-georef", "--gps", (dir / "gps.csv").string(), "--json"}));
  EXPECT_EQ(j["method"], "georef-gps");
  ASSERT_EQ(j["cameras"].size(), scene.cameras.size());
  for (size_t i = 0; i < scene.cameras.size(); ++i) {
    EXPECT_EQ(j["cameras"][i]["used"].get<bool>(), i != 3) << scene.cameras[i].name;
  }
  EXPECT_GT(j["cameras"][3]["error_m"].get<double>(), 50.0);
  // 2 m of GPS noise on 9 cameras spread over ~200 m: ~0.7 m of translation and ~0.01 rad of
  // rotation; under 5 m anywhere on the site.
  ExpectTruth(j, scene, 5.0);
  EXPECT_LT(j["rms_m"].get<double>(), 2.0 * std::sqrt(3.0) * 1.5);
}

// OpenSfM's frame is east-north-up at reference_lla. The alignment is checked two ways: against
// PROJ's own topocentric conversion (independent of GeographicLib), and against the model's ground
// control points, whose two observations must meet where the posed cameras say.
TEST(AlignDb, BerlinFromItsGeographicReference) {
  GEOLIFT_REQUIRE_SHARED_DATA("berlin_opensfm/reconstruction_example.json");
  const fs::path berlin = SharedDataDir() / "berlin_opensfm";
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:25833"});
  RunOk(db,
        {"ingest", "sfm", (berlin / "reconstruction_example.json").string(), "--name", "berlin"});
  const nlohmann::json j = Json(RunGeolift(db, {"align", "berlin", "--from-georef", "--json"}));
  EXPECT_EQ(j["method"], "georef-lla");
  EXPECT_LT(j["rms_m"].get<double>(), 0.01)
      << "a similarity matches ENU -> UTM over a 100 m site to mm";
  EXPECT_NEAR(j["scale"].get<double>(), 0.99979, 2e-5) << "UTM 33's scale factor at 13.4 E";
  // The EXIF GPS of the photos reads as the Mapillary metadata beside it says (52.518918 N,
  // 13.400295 E, 27 m for 01.jpg; EXIF rounds the seconds to 0.1").
  const auto exif = ingest::ReadExifGps(berlin / "images" / "01.jpg");
  ASSERT_TRUE(exif.has_value());
  EXPECT_NEAR(exif->x(), 52.518918, 2e-5);
  EXPECT_NEAR(exif->y(), 13.400295, 2e-5);
  EXPECT_NEAR(exif->z(), 27.0, 1e-9);
  // The cameras' GPS (from the model, 5 m DOP) agrees within GPS accuracy.
  ASSERT_EQ(j["cameras"].size(), 3u);
  for (const auto& c : j["cameras"]) EXPECT_LT(c["error_m"].get<double>(), 15.0) << c["image"];

  // PROJ: ENU -> geocentric -> geographic -> ETRS89 / UTM 33N, through gdaltransform.
  const nlohmann::json images = Json(RunGeolift(db, {"images", "--json"}));
  sql::Connection conn = db.Connect();
  sql::Result shots =
      conn.Exec("SELECT name, qw, qx, qy, qz, tx, ty, tz FROM geolift.sfm_images ORDER BY name");
  ASSERT_EQ(shots.Rows(), 3);
  for (int i = 0; i < shots.Rows(); ++i) {
    Rigid3d cam_from_enu;
    cam_from_enu.rotation = Eigen::Quaterniond(shots.Double(i, 1), shots.Double(i, 2),
                                               shots.Double(i, 3), shots.Double(i, 4));
    cam_from_enu.translation = {shots.Double(i, 5), shots.Double(i, 6), shots.Double(i, 7)};
    const Eigen::Vector3d enu = cam_from_enu.Origin();
    const std::string pipeline =
        "+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 +lat_0=52.51896296296295 "
        "+lon_0=13.400376851851851 +h_0=0 +step +inv +proj=cart +ellps=WGS84 +step +proj=utm "
        "+zone=33 +ellps=GRS80";
    const TempDir tmp;
    std::ofstream(tmp / "pt.txt") << fmt::format("{} {} {}\n", enu.x(), enu.y(), enu.z());
    RunResult r = RunProcess(
        {"/bin/sh", "-c", "gdaltransform -ct '" + pipeline + "' < " + (tmp / "pt.txt").string()});
    ASSERT_EQ(r.exit_code, 0) << r.output;
    double e = 0, n = 0, h = 0;
    ASSERT_EQ(std::sscanf(r.output.c_str(), "%lf %lf %lf", &e, &n, &h), 3) << r.output;
    const std::string name(shots.Text(i, 0));
    for (const auto& im : images) {
      if (im["name"] != name) continue;
      EXPECT_NEAR(im["center"][0].get<double>(), e, 0.01) << name;
      EXPECT_NEAR(im["center"][1].get<double>(), n, 0.01) << name;
      EXPECT_NEAR(im["center"][2].get<double>(), h, 0.01) << name;
    }
  }

  // Ground control point 0 is observed in 02.jpg and 03.jpg (OpenSfM normalised coordinates): the
  // two rays through those pixels, from the posed cameras, must meet.
  std::map<std::string, PosedCamera> cams;
  for (const char* name : {"02.jpg", "03.jpg"}) {
    cams[name] =
        ParseCameraJson(nlohmann::json::parse(RunGeolift(db, {"image", "export", name}).out), name);
  }
  nlohmann::json gcps = nlohmann::json::parse(std::ifstream(berlin / "ground_control_points.json"));
  const nlohmann::json& gcp0 = gcps["points"][0];
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> rays;
  for (const auto& obs : gcp0["observations"]) {
    const PosedCamera& c = cams.at(obs["shot_id"].get<std::string>());
    const double size = std::max(c.camera.width, c.camera.height);
    const Eigen::Vector2d pixel(obs["projection"][0].get<double>() * size + c.camera.width / 2.0,
                                obs["projection"][1].get<double>() * size + c.camera.height / 2.0);
    const Eigen::Vector2d uv = c.camera.CamFromImg(pixel);
    rays.emplace_back(
        c.cam_from_map.Origin(),
        (c.cam_from_map.rotation.conjugate() * Eigen::Vector3d(uv.x(), uv.y(), 1)).normalized());
  }
  ASSERT_EQ(rays.size(), 2u);
  const auto& [p1, d1] = rays[0];
  const auto& [p2, d2] = rays[1];
  const Eigen::Vector3d w = p1 - p2;
  const double b = d1.dot(d2), d = d1.dot(w), e = d2.dot(w), den = 1 - b * b;
  const Eigen::Vector3d x1 = p1 + d1 * ((b * e - d) / den), x2 = p2 + d2 * ((e - b * d) / den);
  EXPECT_LT((x1 - x2).norm(), 0.1)
      << "the observations of GCP 0 meet within 10 cm: pixels, intrinsics and poses agree";
  // Where they meet, against where the GCP file says the point is. This example reconstruction was
  // georeferenced by the phones' GPS (5 m DOP), so its frame is tens of metres off the surveyed
  // point: measured 19 m horizontally and 25 m vertically. The bound documents that, no more.
  const Eigen::Vector3d met = (x1 + x2) / 2;
  const nlohmann::json pos = gcp0["position"];
  RunResult r =
      RunProcess({"/bin/sh", "-c",
                  fmt::format("echo {} {} {} | gdaltransform -s_srs EPSG:4979 -t_srs EPSG:25833",
                              pos["longitude"].get<double>(), pos["latitude"].get<double>(),
                              pos["altitude"].get<double>())});
  double ge = 0, gn = 0, gh = 0;
  ASSERT_EQ(std::sscanf(r.output.c_str(), "%lf %lf %lf", &ge, &gn, &gh), 3) << r.output;
  const double horizontal = std::hypot(met.x() - ge, met.y() - gn);
  std::printf(
      "Berlin GCP 0: rays meet at (%.2f, %.2f, %.2f); surveyed (%.2f, %.2f, %.2f): %.1f m "
      "horizontally, %.1f m vertically\n",
      met.x(), met.y(), met.z(), ge, gn, gh, horizontal, met.z() - gh);
  EXPECT_LT(horizontal, 25.0);
  EXPECT_LT(std::abs(met.z() - gh), 30.0);
}

}  // namespace
}  // namespace geolift
