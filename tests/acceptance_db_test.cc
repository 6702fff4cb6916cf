// Issue 12's acceptance on exact truth, end to end through the geolift command line against
// PostGIS:
//  - TruthCampus: the acceptance campus (OSM-style overlapping lawns and footways, a third of the
//    buildings without a height attribute, street-level SfM points on facades and ground only,
//    building corners clicked on the 2D map with 1 m independent error) through ingest, align
//    --gcp, lift, align --icp, lift and context; every metric printed, then asserted against the
//    issue's targets. TruthCampusWithClickedHeights: the same with a 1 m error on clicked heights
//    too.
//  - DemoCampus: examples/synthetic_campus ingested and lifted as scripts/demo.sh does it; no
//    ground polygon more than 0.1 m from its true height and no building base off the ground.
// The scene of TruthCampus is small (6 buildings, 320 x 240 images) to keep the test quick;
// bench/run_truth_campus.sh runs the full-size one.
//
// The target assertions are real: every target in TruthCampus; in TruthCampusWithClickedHeights
// those the vertical does not decide, the rest guarded at their measured values. Set
// GEOLIFT_ACCEPTANCE_REPORT_ONLY=1 to print the tables and skip the targets.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>

#include "tests/support/pg_test.h"
#include "tests/synth/synth_score.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

bool ReportOnly() {
  const char* v = std::getenv("GEOLIFT_ACCEPTANCE_REPORT_ONLY");
  return v != nullptr && std::string(v) == "1";
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Runs a pipeline step; a failing step is reported (with its stderr) and fails the test, and the
// caller carries on with what there is.
bool Step(const TestDatabase& db, const std::vector<std::string>& args) {
  const CliResult r = RunGeolift(db, args, {}, 600);
  std::string line = "geolift";
  for (const std::string& a : args) line += " " + a;
  EXPECT_EQ(r.exit_code, 0) << line << "\n" << r.err;
  std::cout << "+ " << line << "\n" << r.err;
  return r.exit_code == 0;
}

// The acceptance campus through the whole pipeline, aligned from `gcp_file` (written by the
// generator with 1 m click errors); prints and returns the score.
synth::PipelineScore RunTruthCampus(const synth::SynthScene& scene, const fs::path& dir,
                                    const std::string& gcp_file) {
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  synth::PipelineScore score;
  if (!Step(db, {"align", "campus", "--gcp", (dir / gcp_file).string()})) return score;

  sql::Connection conn = db.Connect();
  score.after_gcp = synth::ScoreAlignment(scene, *synth::CurrentAlignment(conn, "campus"));
  Step(db, {"lift"});
  Step(db, {"align", "campus", "--icp"});
  Step(db, {"lift"});
  score.after_icp = synth::ScoreAlignment(scene, *synth::CurrentAlignment(conn, "campus"));
  score.meshes = synth::ScoreMeshes(conn, scene, "synthetic_campus");
  const fs::path context = dir / ("context_" + fs::path(gcp_file).stem().string());
  if (Step(db, {"context", "--all", "--out", context.string()})) {
    score.images = synth::ScoreImages(scene, context);
  }
  const synth::Targets t;
  std::cout << "Truth campus (small acceptance scene, " << gcp_file
            << "), against issue 12's targets:\n"
            << synth::FormatScore(score, t) << "json: " << synth::ScoreJson(score).dump() << "\n";

  // Sanity of the scoring itself, whatever the pipeline does: every polygon lifted and scored.
  EXPECT_EQ(score.meshes.buildings_without_mesh, 0);
  EXPECT_EQ(score.meshes.point_roofs, 2);
  EXPECT_EQ(score.meshes.attribute_roofs, 4);
  EXPECT_GT(score.meshes.ground_meshes, 10);
  EXPECT_TRUE(score.images.has_value());
  if (score.images) EXPECT_EQ(score.images->images, static_cast<int>(scene.cameras.size()));
  return score;
}

struct TruthCampusScene {
  TempDir dir;
  synth::SynthScene scene = synth::GenerateSyntheticCampus(synth::AcceptanceOptions(true));
  TruthCampusScene() {
    synth::WriteOptions write;
    write.gcp_click_sigma_m = 1.0;
    synth::WriteScene(scene, dir.path(), "geolift-synth --acceptance small", write);
  }
};

// The issue's scenario: building corners clicked on the 2D map, each with 1 m independent error
// (no heights: the vertical comes from the ground, as `align` documents).
TEST(AcceptanceDb, TruthCampus) {
  TruthCampusScene s;
  const synth::PipelineScore score = RunTruthCampus(s.scene, s.dir.path(), "gcp_noisy_2d.csv");
  if (ReportOnly()) GTEST_SKIP() << "GEOLIFT_ACCEPTANCE_REPORT_ONLY=1: targets not asserted";
  ASSERT_TRUE(score.after_icp && score.images);
  const synth::Targets t;
  EXPECT_LE(score.after_icp->edge_max_m, t.edge_m);
  EXPECT_LE(score.after_icp->rotation_deg, t.rotation_deg);
  EXPECT_LE(score.meshes.point_roof_max_rel, t.point_roof_rel);
  EXPECT_GE(score.images->delta_1_25, t.delta_1_25);
  EXPECT_LE(score.images->median_abs_rel, t.median_abs_rel);
  EXPECT_GE(score.images->label_agreement, t.labels);
  EXPECT_LE(score.meshes.ground_max_m, t.ground_m) << score.meshes.worst_ground;
}

// The same clicks with heights, each with its own 1 m error: nothing in this scene pins the
// vertical independently of the points (no lidar, no ground height in the map), so ICP keeps the
// GCPs' vertical (0.44 m off measured) and the ground lifted from the points follows it. What does
// not depend on the vertical is asserted; the rest is guarded at its measured values.
TEST(AcceptanceDb, TruthCampusWithClickedHeights) {
  TruthCampusScene s;
  const synth::PipelineScore score = RunTruthCampus(s.scene, s.dir.path(), "gcp_noisy.csv");
  if (ReportOnly()) GTEST_SKIP() << "GEOLIFT_ACCEPTANCE_REPORT_ONLY=1: targets not asserted";
  ASSERT_TRUE(score.after_icp && score.images);
  const synth::Targets t;
  EXPECT_LE(score.after_icp->rotation_deg, t.rotation_deg);
  EXPECT_GE(score.images->delta_1_25, t.delta_1_25);
  EXPECT_LE(score.images->median_abs_rel, t.median_abs_rel);
  EXPECT_GE(score.images->label_agreement, t.labels);
  EXPECT_LE(score.after_icp->edge_max_m, 0.5);
  EXPECT_LE(score.meshes.ground_max_m, 0.5) << score.meshes.worst_ground;
  EXPECT_LE(score.meshes.point_roof_max_rel, 0.08);
}

// The harness itself, on a pipeline that must be exact: the acceptance scene without overlaps and
// with every height in the map, aligned from exact GCPs and lifted from attributes only. The
// rendered maps then agree with the truth ray casts up to pixel-edge effects, so the scoring
// (frames, depth convention, label ids, pixel centres, the truth queries) is sound; this passes on
// main.
TEST(AcceptanceDb, ScoringIsExactOnAnExactPipeline) {
  TempDir dir;
  TestDatabase db;
  synth::SynthOptions options = synth::AcceptanceOptions(true);
  options.osm_overlaps = false;
  options.no_height_share = 0.0;
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(options);
  synth::WriteScene(scene, dir.path(), "test");
  std::ofstream(dir / "rules.yaml") << R"(
rules:
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof: [{height_field: {}}]
    base: [{default_m: 0}]
  - name: ground
    match: {}
    lift: ground
    height: [{attribute: base_height_m}, {default_m: 0}]
)";
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (dir / "sfm").string(), "--name", "campus"});
  RunOk(db, {"align", "campus", "--gcp", (dir / "gcp.csv").string()});
  RunOk(db, {"lift", "--rules", (dir / "rules.yaml").string()});
  const fs::path context = dir / "context";
  RunOk(db, {"context", "--all", "--out", context.string()});
  sql::Connection conn = db.Connect();
  synth::PipelineScore score;
  score.after_icp = synth::ScoreAlignment(scene, *synth::CurrentAlignment(conn, "campus"));
  score.meshes = synth::ScoreMeshes(conn, scene, "synthetic_campus");
  score.images = synth::ScoreImages(scene, context);
  std::cout << synth::FormatScore(score) << "json: " << synth::ScoreJson(score).dump() << "\n";
  EXPECT_LT(score.after_icp->edge_max_m, 1e-6);
  EXPECT_LT(score.after_icp->rotation_deg, 1e-6);
  EXPECT_LT(score.meshes.ground_max_m, 1e-6) << score.meshes.worst_ground;
  EXPECT_LT(score.meshes.attribute_roof_max_rel, 1e-6);
  EXPECT_LT(score.meshes.base_max_m, 1e-6);
  EXPECT_EQ(score.meshes.point_roofs, 0);
  EXPECT_GT(score.images->delta_1_25, 0.995);
  EXPECT_LT(score.images->median_abs_rel, 1e-4);
  EXPECT_GT(score.images->label_agreement, 0.99);

  // The truth maps the generator writes are what `geolift eval` reads.
  synth::WriteTruthMaps(scene, dir.path());
  const std::string image = scene.cameras[0].name;
  const nlohmann::json depth =
      testing::Json(RunGeolift(db, {"eval", "depth", (context / image / "depth.npy").string(),
                                    (dir / "truth" / image / "depth.npy").string(), "--json"}));
  EXPECT_GT(depth["delta_1_25"].get<double>(), 0.995);
  EXPECT_LT(depth["abs_rel"].get<double>(), 1e-3);
  const nlohmann::json labels =
      testing::Json(RunGeolift(db, {"eval", "labels", (context / image / "labels.npy").string(),
                                    (dir / "truth" / image / "labels.npy").string(), "--legend",
                                    (dir / "truth" / "labels.json").string(), "--json"}));
  EXPECT_GT(labels["pixel_accuracy"].get<double>(), 0.99);
}

TEST(AcceptanceDb, DemoCampus) {
  TestDatabase db;
  const fs::path example = testing::SourceDir() / "examples" / "synthetic_campus";
  // The truth is the generator's default scene, which is what the example folder holds.
  const synth::SynthScene scene = synth::GenerateSyntheticCampus(synth::SynthOptions{});
  ASSERT_EQ(synth::MapGeoJson(scene), ReadText(example / "map.geojson"))
      << "examples/synthetic_campus is not the generator's default scene";

  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (example / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (example / "sfm").string(), "--name", "synthetic_campus"});
  RunOk(db, {"align", "synthetic_campus", "--gcp", (example / "gcp_2d.csv").string()});
  RunOk(db, {"lift"});
  sql::Connection conn = db.Connect();
  synth::PipelineScore score;
  score.after_gcp =
      synth::ScoreAlignment(scene, *synth::CurrentAlignment(conn, "synthetic_campus"));
  score.meshes = synth::ScoreMeshes(conn, scene, "synthetic_campus");
  synth::Targets demo;
  demo.ground_m = 0.1;  // the demo's own target
  std::cout << "Demo campus (examples/synthetic_campus as scripts/demo.sh lifts it):\n"
            << synth::FormatScore(score, demo) << "json: " << synth::ScoreJson(score).dump()
            << "\n";
  EXPECT_EQ(score.meshes.buildings_without_mesh, 0);
  EXPECT_GT(score.meshes.ground_meshes, 20);

  if (ReportOnly()) GTEST_SKIP() << "GEOLIFT_ACCEPTANCE_REPORT_ONLY=1: targets not asserted";
  // Issue 12: no ground polygon more than 0.1 m from its true height, no building base off the
  // ground.
  EXPECT_LE(score.meshes.ground_max_m, demo.ground_m) << score.meshes.worst_ground;
  EXPECT_LE(score.meshes.base_max_m, 0.1) << score.meshes.worst_base;
}

}  // namespace
}  // namespace geolift
