// `geolift export colmap DIR --reconstruction NAME` (issue 13, item 18): the aligned model as a
// COLMAP sparse model in map coordinates. Exported, read back by geolift's own COLMAP reader (an
// ingest of DIR as a new reconstruction) and compared with the database: intrinsics, poses,
// points and tracks exactly (the quaternion to the reader's normalisation); checked by COLMAP's
// own model_analyzer; and the errors that leave nothing written.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/process.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

class ColmapExportDb : public ::testing::Test {
 protected:
  void SetUp() override {
    synth::SynthOptions o;
    o.seed = 11;
    o.buildings = 8;
    o.cameras = 10;
    o.points_per_building = 300;
    o.ground_points = 600;
    synth::WriteScene(synth::GenerateSyntheticCampus(o), dir_.path(), "test");
    RunOk(db_, {"init", "--crs", "EPSG:28992"});
    RunOk(db_, {"ingest", "gis", (dir_ / "map.geojson").string(), "--label-field", "class"});
    RunOk(db_, {"ingest", "sfm", (dir_ / "sfm").string(), "--name", "campus"});
    RunOk(db_, {"align", "campus", "--gcp", (dir_ / "gcp.csv").string()});
  }

  // Exports campus in `frame` and ingests the result as reconstruction `copy`.
  fs::path ExportAndReingest(const std::string& frame, const std::string& copy) {
    const fs::path out = dir_ / ("colmap_" + frame);
    const CliResult r = RunGeolift(
        db_, {"export", "colmap", out.string(), "--reconstruction", "campus", "--frame", frame});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("COLMAP text model of campus"), std::string::npos) << r.out;
    for (const char* f : {"cameras.txt", "images.txt", "points3D.txt", "georeference.json"})
      EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
    RunOk(db_, {"ingest", "sfm", out.string(), "--name", copy, "--format", "colmap"});
    return out;
  }

  TempDir dir_;
  TestDatabase db_;
};

// Rows of `query` that differ (0 when the exported copy matches).
int64_t Mismatches(const TestDatabase& db, const std::string& query) { return db.Count(query); }

TEST_F(ColmapExportDb, LocalFrameReadsBackExactlyAsTheDatabaseHasIt) {
  const fs::path out = ExportAndReingest("local", "copy");
  const std::string ids =
      "(SELECT id FROM geolift.reconstructions WHERE name = 'campus') o, (SELECT id FROM "
      "geolift.reconstructions WHERE name = 'copy') c";
  // Intrinsics as ingested.
  EXPECT_EQ(db_.Count("SELECT 1 FROM geolift.sfm_cameras WHERE recon_id = (SELECT id FROM "
                      "geolift.reconstructions WHERE name = 'copy')"),
            db_.Count("SELECT 1 FROM geolift.sfm_cameras WHERE recon_id = (SELECT id FROM "
                      "geolift.reconstructions WHERE name = 'campus')"));
  EXPECT_EQ(Mismatches(db_, "SELECT 1 FROM " + ids +
                                ", geolift.sfm_cameras a LEFT JOIN geolift.sfm_cameras b ON "
                                "b.camera_id = a.camera_id AND b.recon_id = (SELECT id FROM "
                                "geolift.reconstructions WHERE name = 'copy') WHERE a.recon_id "
                                "= o.id AND (b.model IS DISTINCT FROM a.model OR b.params IS "
                                "DISTINCT FROM a.params OR b.width IS DISTINCT FROM a.width OR "
                                "b.height IS DISTINCT FROM a.height)"),
            0);
  // Poses: the posed images' cam_from_local; translation exact, rotation to the reader's
  // normalisation of the quaternion.
  const int64_t posed = db_.Count("SELECT 1 FROM geolift.posed_images WHERE source = 'sfm:campus'");
  ASSERT_GT(posed, 0);
  EXPECT_EQ(db_.Count("SELECT 1 FROM " + ids +
                      ", geolift.posed_images p JOIN geolift.sfm_images i ON i.name = p.name "
                      "WHERE i.recon_id = c.id AND p.recon_id = o.id AND i.tx = p.tx AND i.ty = "
                      "p.ty AND i.tz = p.tz AND abs(i.qw - p.qw) + abs(i.qx - p.qx) + abs(i.qy - "
                      "p.qy) + abs(i.qz - p.qz) < 1e-15 AND i.image_id = p.image_id"),
            posed);
  // Points: map positions minus the project origin, exactly; colour, error and track length.
  const int64_t points =
      db_.Count("SELECT 1 FROM geolift.sfm_point_rows r, " + ids + " WHERE r.recon_id = o.id");
  ASSERT_GT(points, 100);
  EXPECT_EQ(
      db_.Count("SELECT 1 FROM " + ids +
                ", geolift.project j, geolift.sfm_point_rows a JOIN geolift.sfm_point_rows "
                "b ON b.point_id = a.point_id WHERE j.id = 1 AND a.recon_id = o.id AND "
                "b.recon_id = c.id AND b.x = ST_X(a.geom) - j.origin_x AND b.y = "
                "ST_Y(a.geom) - j.origin_y AND b.z = ST_Z(a.geom) - j.origin_z AND b.rgb IS NOT "
                "DISTINCT FROM a.rgb AND b.error IS NOT DISTINCT FROM a.error AND b.track_length = "
                "a.track_length"),
      points);
  // Tracks: every observation, at its pixel, of the same point in the image of the same name.
  const int64_t observations =
      db_.Count("SELECT 1 FROM geolift.sfm_observations s, " + ids + " WHERE s.recon_id = o.id");
  ASSERT_GT(observations, 0);
  EXPECT_EQ(db_.Count("SELECT 1 FROM " + ids +
                      ", geolift.sfm_observations a JOIN geolift.sfm_images ai ON ai.recon_id = "
                      "a.recon_id AND ai.image_id = a.image_id, geolift.sfm_observations b JOIN "
                      "geolift.sfm_images bi ON bi.recon_id = b.recon_id AND bi.image_id = "
                      "b.image_id WHERE a.recon_id = o.id AND b.recon_id = c.id AND bi.name = "
                      "ai.name AND b.point_id = a.point_id AND b.x_px = a.x_px AND b.y_px = "
                      "a.y_px"),
            observations);
  std::ifstream in(out / "georeference.json");
  const nlohmann::json geo = nlohmann::json::parse(in);
  EXPECT_EQ(geo["crs"], "EPSG:28992");
  EXPECT_EQ(geo["frame"], "local");
  EXPECT_EQ(geo["origin_m"][0].get<double>(),
            std::stod(db_.Scalar("SELECT origin_x FROM geolift.project")));
}

TEST_F(ColmapExportDb, CrsFrameHoldsProjectCrsCoordinates) {
  ExportAndReingest("crs", "copy");
  // Points exactly at their map positions.
  EXPECT_EQ(db_.Count("SELECT 1 FROM geolift.sfm_point_rows a JOIN geolift.sfm_point_rows b ON "
                      "b.point_id = a.point_id WHERE a.recon_id = (SELECT id FROM "
                      "geolift.reconstructions WHERE name = 'campus') AND b.recon_id = (SELECT id "
                      "FROM geolift.reconstructions WHERE name = 'copy') AND (b.x <> ST_X(a.geom) "
                      "OR b.y <> ST_Y(a.geom) OR b.z <> ST_Z(a.geom))"),
            0);
  // Each camera centre, -R^T t of the exported pose, at the posed image's centre (to rounding).
  sql::Connection conn = db_.Connect();
  sql::Result r = conn.Exec(
      "SELECT i.qw, i.qx, i.qy, i.qz, i.tx, i.ty, i.tz, ST_X(p.center), ST_Y(p.center), "
      "ST_Z(p.center) FROM geolift.sfm_images i JOIN geolift.posed_images p ON p.name = i.name "
      "AND p.source = 'sfm:campus' WHERE i.recon_id = (SELECT id FROM geolift.reconstructions "
      "WHERE name = 'copy')");
  ASSERT_GT(r.Rows(), 0);
  for (int k = 0; k < r.Rows(); ++k) {
    const Eigen::Quaterniond q(r.Double(k, 0), r.Double(k, 1), r.Double(k, 2), r.Double(k, 3));
    const Eigen::Vector3d t(r.Double(k, 4), r.Double(k, 5), r.Double(k, 6));
    const Eigen::Vector3d centre = -(q.toRotationMatrix().transpose() * t);
    EXPECT_LT((centre - Eigen::Vector3d(r.Double(k, 7), r.Double(k, 8), r.Double(k, 9))).norm(),
              1e-6);
  }
}

TEST_F(ColmapExportDb, ColmapModelAnalyzerReadsTheExport) {
  ASSERT_TRUE(fs::exists("/usr/bin/colmap")) << "colmap (Debian) is a test dependency";
  const fs::path out = dir_ / "colmap";
  RunOk(db_, {"export", "colmap", out.string(), "--reconstruction", "campus"});
  RunOptions options;
  options.env = {"QT_QPA_PLATFORM=offscreen"};
  const RunResult r =
      RunProcess({"/usr/bin/colmap", "model_analyzer", "--path", out.string()}, options);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string images =
      db_.Scalar("SELECT count(*) FROM geolift.posed_images WHERE source = 'sfm:campus'");
  const std::string points = db_.Scalar(
      "SELECT count(*) FROM geolift.sfm_point_rows WHERE recon_id = (SELECT id FROM "
      "geolift.reconstructions WHERE name = 'campus')");
  EXPECT_NE(r.output.find("Registered images: " + images), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Points: " + points), std::string::npos) << r.output;
}

TEST_F(ColmapExportDb, RefusesUnknownAndUnalignedReconstructionsWritingNothing) {
  const fs::path out = dir_ / "nothing";
  CliResult r = RunGeolift(db_, {"export", "colmap", out.string(), "--reconstruction", "nope"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("no reconstruction named 'nope'"), std::string::npos) << r.err;
  // A copy of the export ingested as it is: a reconstruction in its own frame, not aligned.
  ExportAndReingest("local", "raw");
  r = RunGeolift(db_, {"export", "colmap", out.string(), "--reconstruction", "raw"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("'raw' is not aligned"), std::string::npos) << r.err;
  r = RunGeolift(db_, {"export", "colmap", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  r = RunGeolift(db_, {"export", "obj", (dir_ / "m.obj").string(), "--reconstruction", "campus"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace geolift
