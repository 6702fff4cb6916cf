// The scene of the resection tests (issue 15): the synthetic campus whose database is built from
// the exact geometry (geolift-synth --photos: rendered photos, SIFT, tracks from the known 3D
// points, a COLMAP project with database.db), aligned and lifted, with test photos taken away from
// the database cameras (SCENE/test_photos/images, their exact cameras in
// SCENE/test_photos/ground_truth).
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "core/process.h"
#include "tests/support/pg_test.h"

namespace geolift::testing {

// Makes the scene in `scene` (a folder) and the project in `db`; a test failure when the generator
// fails.
inline void MakeResectionScene(const TestDatabase& db, const std::filesystem::path& scene,
                               int test_photos) {
  RunOptions run;
  run.timeout_s = 600;
  const RunResult synth = RunProcess(
      {(BinaryDir() / "bin" / "geolift-synth").string(), "--out", scene.string(), "--cameras", "12",
       "--photos", "--test-photos", std::to_string(test_photos), "--supersample", "1"},
      run);
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (scene / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (scene / "photos" / "sparse").string(), "--name", "photos"});
  RunOk(db, {"align", "photos", "--gcp", (scene / "gcp.csv").string()});
  RunOk(db, {"images"});
  RunOk(db, {"lift"});
}

}  // namespace geolift::testing
