// Test harness: a real PostgreSQL + PostGIS server (geolift's own embedded cluster in the build
// tree, started once and shared by every test process), a fresh database per test, temporary
// directories, and running the geolift binary.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/process.h"
#include "sql/connection.h"
#include "tests/support/shared_data.h"

namespace geolift::testing {

// A unique directory under the system temp dir, removed with everything in it on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// GEOLIFT_HOME of the shared test cluster ($GEOLIFT_TEST_HOME, default <build>/test-pg).
std::filesystem::path TestClusterHome();

// Starts the shared cluster if it is not running; returns the URL of its `geolift` database.
std::string SharedServerUrl();

// A fresh database with the geolift schema applied, dropped on destruction.
class TestDatabase {
 public:
  TestDatabase();
  ~TestDatabase();
  TestDatabase(const TestDatabase&) = delete;
  TestDatabase& operator=(const TestDatabase&) = delete;

  const std::string& url() const { return url_; }
  const std::string& name() const { return name_; }
  sql::Connection Connect() const;
  // The single value of a query, as text ("" for NULL).
  std::string Scalar(const std::string& sql) const;
  int64_t Count(const std::string& table_or_query) const;
  // Every table of the geolift schema with a digest of its rows: equal fingerprints mean the data
  // are the same (what "an error leaves the database as it was" promises).
  std::string Fingerprint() const;

 private:
  std::string name_;
  std::string url_;
};

// Paths to the repository and the build (SharedDataDir() is in shared_data.h).
std::filesystem::path SourceDir();
std::filesystem::path BinaryDir();
std::filesystem::path GeoliftBinary();

struct CliResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};
// Runs build/bin/geolift with args against `db` (through GEOLIFT_DB), capturing output.
CliResult RunGeolift(const TestDatabase& db, const std::vector<std::string>& args,
                     const std::vector<std::string>& extra_env = {}, int timeout_s = 300);

// Runs geolift and fails the current test (with the command line and its stderr) unless it
// exits 0.
void RunOk(const TestDatabase& db, const std::vector<std::string>& args);

// The JSON a successful command printed (the test fails if it did not exit 0).
nlohmann::json Json(const CliResult& r);

// Fails the current test (GTEST_SKIP is not used: the data is part of the repository's contract).
#define GEOLIFT_REQUIRE_SHARED_DATA(relative)                                            \
  ASSERT_TRUE(std::filesystem::exists(::geolift::testing::SharedDataDir() / (relative))) \
      << "missing shared data " << (::geolift::testing::SharedDataDir() / (relative))

}  // namespace geolift::testing
