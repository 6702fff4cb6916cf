// The synthetic campus of the resection tests (issue 15): geolift-synth's scene with its database
// photos and test photos, ingested, aligned by its GCPs and lifted into a test database; and how
// far a photo of a resection report is from its exact pose.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/camera_file.h"
#include "core/process.h"
#include "tests/support/pg_test.h"

namespace geolift::testing {

// geolift-synth --out SCENE --photos FLAGS..., then init, ingest gis and sfm (as "photos"),
// align, images and lift in `db`.
inline void MakeResectionScene(const TestDatabase& db, const std::filesystem::path& scene,
                               const std::vector<std::string>& synth_flags) {
  std::vector<std::string> synth = {(BinaryDir() / "bin" / "geolift-synth").string(), "--out",
                                    scene.string(), "--photos"};
  synth.insert(synth.end(), synth_flags.begin(), synth_flags.end());
  RunOptions run;
  run.timeout_s = 600;
  const RunResult made = RunProcess(synth, run);
  ASSERT_EQ(made.exit_code, 0) << made.output;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (scene / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m"});
  RunOk(db, {"ingest", "sfm", (scene / "photos" / "sparse").string(), "--name", "photos"});
  RunOk(db, {"align", "photos", "--gcp", (scene / "gcp.csv").string()});
  RunOk(db, {"images"});
  RunOk(db, {"lift"});
}

// The default scene: 12 database cameras and `test_photos` test photos, one ray per pixel.
inline void MakeResectionScene(const TestDatabase& db, const std::filesystem::path& scene,
                               int test_photos) {
  MakeResectionScene(
      db, scene,
      {"--cameras", "12", "--test-photos", std::to_string(test_photos), "--supersample", "1"});
}

struct PoseError {
  double position_m = 0;
  double angle_deg = 0;
};

// A posed photo of a `geolift resection --json` report against its exact pose in
// SCENE/test_photos/ground_truth/.
inline PoseError ErrorAgainstTruth(const nlohmann::json& photo,
                                   const std::filesystem::path& scene) {
  const auto& q = photo["qvec"];
  const auto& t = photo["tvec"];
  Rigid3d found;
  found.rotation = Eigen::Quaterniond(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                                      q[3].get<double>());
  found.translation = {t[0].get<double>(), t[1].get<double>(), t[2].get<double>()};
  const std::string stem = std::filesystem::path(photo["photo"].get<std::string>()).stem();
  const PosedCamera truth =
      ReadCameraFile(scene / "test_photos" / "ground_truth" / (stem + ".json"));
  return {(found.Origin() - truth.cam_from_map.Origin()).norm(),
          found.rotation.angularDistance(truth.cam_from_map.rotation) * 180 / 3.14159265358979};
}

}  // namespace geolift::testing
