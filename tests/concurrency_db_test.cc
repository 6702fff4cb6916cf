// Concurrent geolift commands on one project (issue 13, item 8), as real processes started at
// once: they take turns where they check and then create (the project CRS, a layer, a
// reconstruction) and say in geolift's words what the other one did, never a raw unique-key error.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <future>
#include <string>
#include <vector>

#include "tests/support/pg_test.h"

namespace geolift {
namespace {

namespace fs = std::filesystem;
using testing::CliResult;
using testing::RunGeolift;
using testing::TempDir;
using testing::TestDatabase;

constexpr int kConcurrent = 5;

void WriteSquareLayer(const fs::path& path, double x0, double y0) {
  std::ofstream(path) << fmt::format(
      R"({{"type": "FeatureCollection", "crs": {{"type": "name", "properties": {{"name": )"
      R"("urn:ogc:def:crs:EPSG::28992"}}}}, "features": [{{"type": "Feature", "properties": {{}}, )"
      R"("geometry": {{"type": "Polygon", "coordinates": [[[{0}, {1}], [{2}, {1}], [{2}, {3}], )"
      R"([{0}, {3}], [{0}, {1}]]]}}}}]}})",
      x0, y0, x0 + 10, y0 + 10);
}

// Runs every command line at once (a process each) and returns their results in order.
std::vector<CliResult> RunAtOnce(const TestDatabase& db,
                                 const std::vector<std::vector<std::string>>& commands) {
  std::vector<std::future<CliResult>> running;
  for (const auto& args : commands)
    running.push_back(std::async(std::launch::async, [&db, args] { return RunGeolift(db, args); }));
  std::vector<CliResult> out;
  for (auto& r : running) out.push_back(r.get());
  return out;
}

void ExpectNoRawDatabaseError(const CliResult& r) {
  EXPECT_EQ(r.err.find("duplicate key"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("violates"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("deadlock"), std::string::npos) << r.err;
  EXPECT_NE(r.exit_code, 3) << r.err;
}

// The issue's first case: several ingests of different files into a project with no CRS yet.
TEST(Concurrency, FirstIngestsFixTheCrsOnce) {
  TempDir dir;
  TestDatabase db;
  std::vector<std::vector<std::string>> commands;
  for (int i = 0; i < kConcurrent; ++i) {
    const fs::path file = dir / fmt::format("layer{}.geojson", i);
    WriteSquareLayer(file, 85000 + 20 * i, 447000);
    commands.push_back({"ingest", "gis", file.string(), "--label", "building"});
  }
  for (const CliResult& r : RunAtOnce(db, commands)) {
    EXPECT_EQ(r.exit_code, 0) << r.err;
    ExpectNoRawDatabaseError(r);
  }
  EXPECT_EQ(db.Count("geolift.project"), 1);
  EXPECT_EQ(db.Scalar("SELECT crs FROM geolift.project"), "EPSG:28992");
  EXPECT_EQ(db.Count("geolift.layers"), kConcurrent);
  EXPECT_EQ(db.Count("geolift.features"), kConcurrent);
}

// The same file at once: one stores it, the others say it was ingested before.
TEST(Concurrency, SameFileAtOnceIsStoredOnce) {
  TempDir dir;
  TestDatabase db;
  const fs::path file = dir / "same.geojson";
  WriteSquareLayer(file, 85000, 447000);
  const std::vector<std::vector<std::string>> commands(
      kConcurrent, {"ingest", "gis", file.string(), "--label", "building"});
  int stored = 0;
  for (const CliResult& r : RunAtOnce(db, commands)) {
    ExpectNoRawDatabaseError(r);
    if (r.exit_code == 0) {
      ++stored;
    } else {
      EXPECT_EQ(r.exit_code, 1) << r.err;
      EXPECT_NE(r.err.find("this content was ingested before"), std::string::npos) << r.err;
    }
  }
  EXPECT_EQ(stored, 1);
  EXPECT_EQ(db.Count("geolift.layers"), 1);
  EXPECT_EQ(db.Count("geolift.features"), 1);

  // With --replace at once, each swaps the one before: one layer in the end.
  std::vector<std::vector<std::string>> replacing = commands;
  for (auto& args : replacing) args.push_back("--replace");
  for (const CliResult& r : RunAtOnce(db, replacing)) {
    EXPECT_EQ(r.exit_code, 0) << r.err;
    ExpectNoRawDatabaseError(r);
  }
  EXPECT_EQ(db.Count("geolift.layers"), 1);
  EXPECT_EQ(db.Count("geolift.features"), 1);
}

// Reconstructions of one --name at once (clouds in map coordinates, which also fix the CRS): one
// is stored, the others are told the name is taken.
TEST(Concurrency, SameReconstructionNameAtOnce) {
  TempDir dir;
  TestDatabase db;
  std::vector<std::vector<std::string>> commands;
  for (int i = 0; i < kConcurrent; ++i) {
    const fs::path file = dir / fmt::format("cloud{}.ply", i);
    std::ofstream out(file);
    out << "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
           "property double z\nend_header\n";
    for (int p = 0; p < 3; ++p) out << 85000 + i + p << " " << 447000 + p << " 1.5\n";
    out.close();
    commands.push_back({"ingest", "sfm", file.string(), "--name", "survey", "--crs", "EPSG:28992"});
  }
  int stored = 0;
  for (const CliResult& r : RunAtOnce(db, commands)) {
    ExpectNoRawDatabaseError(r);
    if (r.exit_code == 0) {
      ++stored;
    } else {
      EXPECT_EQ(r.exit_code, 1) << r.err;
      EXPECT_NE(r.err.find("a reconstruction named 'survey' exists already"), std::string::npos)
          << r.err;
    }
  }
  EXPECT_EQ(stored, 1);
  EXPECT_EQ(db.Count("geolift.reconstructions"), 1);
  EXPECT_EQ(db.Count("geolift.project"), 1);
}

// `init` and ingests at once on an empty database: one project, no raw errors.
TEST(Concurrency, InitBesideIngests) {
  TempDir dir;
  TestDatabase db;
  std::vector<std::vector<std::string>> commands = {{"init", "--crs", "EPSG:28992"},
                                                    {"init", "--crs", "EPSG:28992"}};
  for (int i = 0; i < 3; ++i) {
    const fs::path file = dir / fmt::format("layer{}.geojson", i);
    WriteSquareLayer(file, 85000 + 20 * i, 447000);
    commands.push_back({"ingest", "gis", file.string(), "--label", "building"});
  }
  for (const CliResult& r : RunAtOnce(db, commands)) {
    EXPECT_EQ(r.exit_code, 0) << r.err;
    ExpectNoRawDatabaseError(r);
  }
  EXPECT_EQ(db.Count("geolift.project"), 1);
  EXPECT_EQ(db.Count("geolift.layers"), 3);
}

}  // namespace
}  // namespace geolift
