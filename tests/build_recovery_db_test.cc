// `geolift build` killed between its commit and the move of its files (GEOLIFT_TEST_CRASH_AT=
// build-before-rename): the next build moves the committed model's files into place; the work
// folders of builds that are gone are removed, those of live ones kept. Build names the final
// path; an output that is not a regular file is refused before the database is touched.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "lift/writers/validate.h"
#include "tests/support/pg_test.h"
#include "tests/support/tiny_map.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using ::testing::HasSubstr;
using testing::Json;
using ::testing::Not;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<std::string> BuildArgs(const fs::path& out, const std::vector<std::string>& maps) {
  std::vector<std::string> args = {"build", out.string(), "--crs", "EPSG:28992", "--gis"};
  args.insert(args.end(), maps.begin(), maps.end());
  for (const std::string& f : testing::TinyMapFlags()) args.push_back(f);
  return args;
}

// The work folders build left beside `out`.
std::vector<fs::path> WorkFolders(const fs::path& out) {
  std::vector<fs::path> found;
  const std::string prefix = "." + out.filename().string() + ".build-";
  for (const auto& e : fs::directory_iterator(out.parent_path())) {
    if (e.path().filename().string().rfind(prefix, 0) == 0) found.push_back(e.path());
  }
  return found;
}

TEST(BuildRecovery, AKillBetweenCommitAndMoveIsFinishedByTheNextBuild) {
  TempDir dir;
  TestDatabase db;
  const std::vector<std::string> maps = testing::WriteTinyMap(dir.path());
  const fs::path out = dir / "m.city.json";
  std::ofstream(out) << "an earlier model";

  const CliResult killed =
      RunGeolift(db, BuildArgs(out, maps), {"GEOLIFT_TEST_CRASH_AT=build-before-rename"});
  ASSERT_EQ(killed.exit_code, -1) << "killed by its signal: " << killed.err;
  // The database has committed the new model; OUT is still the old file, the new one waits.
  EXPECT_EQ(db.Count("geolift.meshes"), 3);
  EXPECT_EQ(ReadFile(out), "an earlier model");
  const std::vector<fs::path> folders = WorkFolders(out);
  ASSERT_EQ(folders.size(), 1u);
  const std::string staged = ReadFile(folders[0] / "m.city.json");
  EXPECT_TRUE(lift::CheckCityJson(nlohmann::json::parse(staged)).empty());
  EXPECT_EQ(db.Scalar("SELECT report->'build_output'->>'work_folder' FROM geolift.lift_runs"),
            folders[0].string());

  // The next build finishes it first, even though it fails itself (a map that is not GeoJSON).
  std::ofstream(dir / "broken.geojson") << "{not json";
  const std::string before = db.Fingerprint();
  const CliResult next = RunGeolift(db, BuildArgs(out, {(dir / "broken.geojson").string()}));
  EXPECT_EQ(next.exit_code, 1) << next.err;
  EXPECT_THAT(next.err, HasSubstr("finished the build"));
  EXPECT_EQ(ReadFile(out), staged) << "OUT holds the model the database holds";
  EXPECT_TRUE(WorkFolders(out).empty());
  EXPECT_EQ(db.Fingerprint(), before);
  // ... the same file as an export of the database.
  RunOk(db, {"export", "cityjson", (dir / "export.city.json").string()});
  EXPECT_EQ(ReadFile(dir / "export.city.json"), staged);
}

TEST(BuildRecovery, AKilledBuildsFolderIsRemovedWhenALaterLiftOutdatedIt) {
  TempDir dir;
  TestDatabase db;
  const std::vector<std::string> maps = testing::WriteTinyMap(dir.path());
  const fs::path out = dir / "m.city.json";
  ASSERT_EQ(
      RunGeolift(db, BuildArgs(out, maps), {"GEOLIFT_TEST_CRASH_AT=build-before-rename"}).exit_code,
      -1);
  ASSERT_EQ(WorkFolders(out).size(), 1u);
  RunOk(db, {"lift"});  // the database moves on: the waiting files are not its model any more
  const nlohmann::json r = Json(RunGeolift(db, [&] {
    auto args = BuildArgs(out, maps);
    args.push_back("--json");
    return args;
  }()));
  EXPECT_EQ(r["export"]["path"], out.string());
  EXPECT_TRUE(WorkFolders(out).empty());
  EXPECT_TRUE(lift::CheckCityJsonFile(out).empty());
}

TEST(BuildRecovery, WorkFoldersOfGoneBuildsAreRemovedOthersKept) {
  TempDir dir;
  TestDatabase db;
  const std::vector<std::string> maps = testing::WriteTinyMap(dir.path());
  const fs::path out = dir / "m.city.json";
  // A pid above any pid_max: that build is gone. This test's own pid: a live process.
  const fs::path gone = dir / ".m.city.json.build-999999999-0";
  const fs::path live = dir / fmt::format(".m.city.json.build-{}-0", static_cast<long>(getpid()));
  const fs::path other = dir / ".other.json.build-999999999-0";  // another OUT's: not ours
  for (const fs::path& d : {gone, live, other}) {
    fs::create_directory(d);
    std::ofstream(d / "m.city.json") << "half";
  }
  const CliResult r = RunGeolift(db, BuildArgs(out, maps));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(fs::exists(gone));
  EXPECT_TRUE(fs::exists(live));
  EXPECT_TRUE(fs::exists(other));
  // The report names the final path, never the work folder's.
  EXPECT_THAT(r.out, HasSubstr(fmt::format("wrote {}: CityJSON", out.string())));
  EXPECT_THAT(r.out, HasSubstr(fmt::format("built {} in", out.string())));
  EXPECT_THAT(r.out, Not(HasSubstr(".build-")));
}

TEST(BuildRecovery, AnOutputThatIsNotARegularFileIsRefusedBeforeTheDatabase) {
  TempDir dir;
  TestDatabase db;
  const std::vector<std::string> maps = testing::WriteTinyMap(dir.path());
  const std::string before = db.Fingerprint();
  ASSERT_EQ(::mkfifo((dir / "m.json").c_str(), 0600), 0);
  const CliResult fifo = RunGeolift(db, BuildArgs(dir / "m.json", maps), {}, 60);
  EXPECT_EQ(fifo.exit_code, 1);
  EXPECT_THAT(fifo.err, HasSubstr("is a FIFO"));
  EXPECT_TRUE(fs::is_fifo(fs::symlink_status(dir / "m.json")));
  // The MTL beside an OBJ too.
  std::ofstream(dir / "target") << "keep";
  fs::create_symlink(dir / "target", dir / "m.mtl");
  auto obj = BuildArgs(dir / "m.obj", maps);
  obj.insert(obj.end(), {"--format", "obj"});
  const CliResult link = RunGeolift(db, obj);
  EXPECT_EQ(link.exit_code, 1);
  EXPECT_THAT(link.err, HasSubstr("symbolic link"));
  EXPECT_EQ(ReadFile(dir / "target"), "keep");
  // An extension that is not the format's is a usage error.
  auto gltf = BuildArgs(dir / "m.obj", maps);
  gltf.insert(gltf.end(), {"--format", "gltf"});
  EXPECT_EQ(RunGeolift(db, gltf).exit_code, 2);
  EXPECT_EQ(db.Fingerprint(), before);
  EXPECT_FALSE(fs::exists(dir / "m.obj"));
}

}  // namespace
}  // namespace geolift
