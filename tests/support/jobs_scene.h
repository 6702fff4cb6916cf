// The scene of the job tests (issue 17): the query scene (two buildings on a lawn, camera "north")
// with six more cameras cam_0 .. cam_5, 1.5 m above the ground 50 m south of the buildings at
// x = 85000, 85010, ..., looking north; and how to compare what two runs wrote.
#pragma once

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "core/camera_file.h"
#include "sql/posed_images.h"
#include "tests/support/child_process.h"
#include "tests/support/pg_test.h"
#include "tests/support/query_scene.h"

namespace geolift::testing {

constexpr int kJobsSceneCameras = 6;

// Makes the project in `db` from files written into `dir`.
inline void MakeJobsScene(const TestDatabase& db, const std::filesystem::path& dir) {
  for (const auto& command : WriteQueryScene(dir)) RunOk(db, command);
  for (int i = 0; i < kJobsSceneCameras; ++i) {
    const std::filesystem::path file = dir / ("cam_" + std::to_string(i) + ".json");
    // The query scene's rotation (a quarter turn about x: x_cam = x, y_cam = -z, z_cam = y), so
    // t = -R c = (-cx, cz, -cy).
    std::ofstream(file) << R"({"name": "cam_)" << i
                        << R"(", "width": 640, "height": 480, "model": "PINHOLE",
  "params": [500, 500, 320, 240], "qvec": [0.7071067811865476, 0.7071067811865476, 0, 0],
  "tvec": [)" << -(85000 + 10 * i)
                        << R"(, 1.5, -446950], "crs": "EPSG:28992"})";
    RunOk(db, {"image", "add", file.string()});
  }
}

// `n` more posed images PREFIX_000 ... looking north like cam_0 .. cam_5, `width` x `height`
// pixels (the jobs scene's 640 x 480 camera scaled), `spacing_m` apart from x = 85000.
inline void AddCameras(const TestDatabase& db, const std::string& prefix, int n, int width,
                       int height, double spacing_m) {
  sql::Connection conn = db.Connect();
  sql::Transaction tx(conn);
  const double f = 500.0 * width / 640;
  for (int i = 0; i < n; ++i) {
    const nlohmann::json doc = {{"name", fmt::format("{}_{:03d}", prefix, i)},
                                {"width", width},
                                {"height", height},
                                {"model", "PINHOLE"},
                                {"params", {f, f, width / 2.0, height / 2.0}},
                                {"qvec", {0.7071067811865476, 0.7071067811865476, 0, 0}},
                                {"tvec", {-(85000 + spacing_m * i), 1.5, -446950}},
                                {"crs", "EPSG:28992"}};
    sql::InsertPosedImage(conn, ParseCameraJson(doc, prefix), "manual", {}, false);
  }
  tx.Commit();
}

// A `geolift worker --job JOB` process against `db`, with `extra` options (--lease-s 3, ...).
inline std::unique_ptr<ChildProcess> StartWorker(const TestDatabase& db, int64_t job,
                                                 const std::vector<std::string>& extra = {}) {
  std::vector<std::string> argv = {GeoliftBinary().string(), "--db", db.url(), "worker", "--job",
                                   std::to_string(job)};
  argv.insert(argv.end(), extra.begin(), extra.end());
  return std::make_unique<ChildProcess>(argv);
}

// Every file under `dir` (but the Slurm scripts and logs in .geolift-slurm/) by relative path,
// with its bytes; context.json and seg_features.json as their JSON without the timings.
inline std::map<std::string, std::string> ContextFolderContents(const std::filesystem::path& dir) {
  std::map<std::string, std::string> out;
  for (auto it = std::filesystem::recursive_directory_iterator(dir);
       it != std::filesystem::recursive_directory_iterator(); ++it) {
    const std::string relative = std::filesystem::relative(it->path(), dir).string();
    if (relative == ".geolift-slurm") {
      it.disable_recursion_pending();
      continue;
    }
    if (!it->is_regular_file()) {
      out[relative + "/"] = "";
      continue;
    }
    std::ifstream in(it->path(), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    // The timings differ from run to run: context.json's and seg_features.json's are left out.
    if (it->path().filename() == "context.json" || it->path().filename() == "seg_features.json") {
      nlohmann::json j = nlohmann::json::parse(bytes);
      j.erase("timings_s");
      j.erase("compute_seconds");
      // (The size of seg_features.json varies with its timing's digits.)
      if (j.contains("file_bytes")) j["file_bytes"].erase("seg_features.json");
      bytes = j.dump();
    }
    out[relative] = std::move(bytes);
  }
  return out;
}

// image_visibility as text, in order: what the runs stored of what each image sees.
inline std::string VisibilityRows(const TestDatabase& db) {
  return db.Scalar(
      "SELECT string_agg(concat_ws(' ', image_id, feature_id, pixels, share, nearest_depth_m, "
      "median_depth_m), '; ' ORDER BY image_id, feature_id) FROM image_visibility");
}

// The unit `worker` holds (as SQL: its id, or no row).
inline std::string HeldBy(const ChildProcess& worker) {
  return "SELECT id FROM job_units WHERE state = 'running' AND worker LIKE '%:" +
         std::to_string(worker.pid()) + "'";
}

// Stops `worker` (SIGSTOP) while it holds a running unit; returns the unit's id. Tries again while
// the unit it was seen with ended before the stop.
inline int64_t StopInTheMiddleOfAUnit(const TestDatabase& db, ChildProcess& worker) {
  const std::string held = HeldBy(worker);
  sql::Connection conn = db.Connect();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (std::chrono::steady_clock::now() < deadline && worker.Alive()) {
    if (conn.Exec(held).Rows() == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      continue;
    }
    worker.Signal(SIGSTOP);
    const sql::Result r = conn.Exec(held);  // still held now that it cannot move on
    if (r.Rows() == 1) return r.Int(0, 0);
    worker.Signal(SIGCONT);
  }
  ADD_FAILURE() << "the worker never held a unit: " << worker.Log();
  return 0;
}

}  // namespace geolift::testing
