// `geolift export` against PostGIS: --label, --layer, --bbox and --json; label ids as the database
// numbers them whatever is exported; outputs that are not regular files refused; extensions.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "tests/support/pg_test.h"
#include "tests/support/tiny_map.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using ::testing::HasSubstr;
using testing::Json;
using testing::RunGeolift;
using testing::RunOk;
using testing::TempDir;
using testing::TestDatabase;

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The tiny map ingested and lifted.
void Lifted(const TestDatabase& db, const TempDir& dir) {
  std::vector<std::string> ingest = {"ingest", "gis"};
  for (const std::string& f : testing::WriteTinyMap(dir.path())) ingest.push_back(f);
  for (const std::string& f : testing::TinyMapFlags()) ingest.push_back(f);
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, ingest);
  RunOk(db, {"lift"});
}

// A PLY's header legend ("comment label <id> <name>") and the label id of every face.
struct PlyLabels {
  std::map<int, std::string> legend;
  std::multiset<int> faces;
};
PlyLabels ReadPlyLabels(const fs::path& path) {
  const std::string bytes = ReadFile(path);
  const size_t end = bytes.find("end_header\n");
  PlyLabels ply;
  std::istringstream header(bytes.substr(0, end));
  std::string line;
  int64_t vertices = 0, faces = 0;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string a, b;
    words >> a >> b;
    if (a == "comment" && b == "label") {
      int id;
      words >> id;
      words >> ply.legend[id];
    }
    if (a == "element")
      (b == "vertex" ? vertices : faces) = [&] {
        int64_t n;
        words >> n;
        return n;
      }();
  }
  // Faces: uchar 3, 3 x int32, uchar label, int32 feature id, uchar kind, 3 x uchar colour.
  size_t at = end + std::strlen("end_header\n") + static_cast<size_t>(vertices) * 24;
  for (int64_t f = 0; f < faces && at + 22 <= bytes.size(); ++f, at += 22) {
    ply.faces.insert(static_cast<uint8_t>(bytes[at + 13]));
  }
  return ply;
}

TEST(ExportDb, LabelIdsAreTheDatabasesWhateverIsExported) {
  TempDir dir;
  TestDatabase db;
  Lifted(db, dir);
  const std::string water_id = db.Scalar("SELECT id FROM geolift.labels WHERE name = 'water'");
  ASSERT_EQ(water_id, "4");
  const PlyLabels all =
      (RunOk(db, {"export", "ply", (dir / "all.ply").string()}), ReadPlyLabels(dir / "all.ply"));
  EXPECT_EQ(all.legend, (std::map<int, std::string>{{1, "building"}, {4, "water"}}));
  EXPECT_EQ(all.faces.count(1) + all.faces.count(4), all.faces.size());
  EXPECT_GT(all.faces.count(1), 0u);
  // Only the water: its id stays 4 (by first appearance it would be 0, "unknown").
  RunOk(db, {"export", "ply", (dir / "water.ply").string(), "--label", "water"});
  const PlyLabels water = ReadPlyLabels(dir / "water.ply");
  EXPECT_EQ(water.legend, (std::map<int, std::string>{{4, "water"}}));
  EXPECT_EQ(water.faces.count(4), water.faces.size());
  EXPECT_FALSE(water.faces.empty());
  // OBJ and glTF carry the same ids.
  RunOk(db, {"export", "obj", (dir / "water.obj").string(), "--label", "water"});
  EXPECT_THAT(ReadFile(dir / "water.obj"), HasSubstr("# label 4 water\n"));
  RunOk(db, {"export", "gltf", (dir / "water.glb").string(), "--label", "water"});
  const std::string glb = ReadFile(dir / "water.glb");
  EXPECT_THAT(glb, HasSubstr(R"("labels":[{"colour":[0,0,255],"id":4,"name":"water"}])"));
}

TEST(ExportDb, LayerBboxAndJsonSelectAndReport) {
  TempDir dir;
  TestDatabase db;
  Lifted(db, dir);
  const auto exported = [&](const std::string& format, const std::string& name,
                            std::vector<std::string> flags) {
    std::vector<std::string> args = {"export", format, (dir / name).string(), "--json"};
    args.insert(args.end(), flags.begin(), flags.end());
    return Json(RunGeolift(db, args));
  };
  const nlohmann::json all = exported("obj", "all.obj", {});
  EXPECT_EQ(all["path"], (dir / "all.obj").string());
  EXPECT_EQ(all["format"], "obj");
  EXPECT_EQ(all["features"], 3);
  EXPECT_GT(all["triangles"].get<int64_t>(), 0);
  EXPECT_EQ(all["bytes"].get<uintmax_t>(),
            fs::file_size(dir / "all.obj") + fs::file_size(dir / "all.mtl"));
  ASSERT_EQ(all["files"].size(), 2u);
  EXPECT_EQ(all["files"][1]["path"], (dir / "all.mtl").string());

  const nlohmann::json pand = exported("ply", "pand.ply", {"--layer", "pand"});
  EXPECT_EQ(pand["features"], 2);
  EXPECT_EQ(pand["bytes"].get<uintmax_t>(), fs::file_size(dir / "pand.ply"));
  EXPECT_EQ(exported("ply", "both.ply", {"--layer", "pand", "--layer", "water"})["features"], 3);
  // The box meets b1's footprint only.
  const nlohmann::json b1 =
      exported("cityjson", "b1.city.json", {"--bbox", "84990,446990,85005,447005"});
  EXPECT_EQ(b1["features"], 1);
  const nlohmann::json city = nlohmann::json::parse(ReadFile(dir / "b1.city.json"));
  EXPECT_EQ(city["CityObjects"].size(), 1u);
  for (const auto& [id, object] : city["CityObjects"].items()) {
    EXPECT_EQ(object["attributes"]["id"], "b1") << id;
  }
  EXPECT_EQ(exported("gltf", "pond.gltf",
                     {"--bbox", "85045,447045,85046,447046", "--label", "water"})["features"],
            1);
  EXPECT_TRUE(fs::exists(dir / "pond.bin"));
  // Without --json: one line naming the file.
  const CliResult text = RunGeolift(db, {"export", "ply", (dir / "t.ply").string()});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_THAT(text.out,
              HasSubstr(fmt::format("wrote {}: PLY, 3 features", (dir / "t.ply").string())));
}

TEST(ExportDb, BadSelectionsAreUsageErrorsOrSayNothingMatched) {
  TempDir dir;
  TestDatabase db;
  Lifted(db, dir);
  const fs::path out = dir / "m.ply";
  const auto run = [&](std::vector<std::string> flags) {
    std::vector<std::string> args = {"export", "ply", out.string()};
    args.insert(args.end(), flags.begin(), flags.end());
    return RunGeolift(db, args);
  };
  const CliResult label = run({"--label", "bulding"});
  EXPECT_EQ(label.exit_code, 2);
  EXPECT_THAT(label.err, HasSubstr("--label 'bulding'"));
  EXPECT_THAT(label.err, HasSubstr("building"));
  const CliResult layer = run({"--layer", "nope"});
  EXPECT_EQ(layer.exit_code, 2);
  EXPECT_THAT(layer.err, HasSubstr("--layer 'nope'"));
  EXPECT_THAT(layer.err, HasSubstr("pand, water"));
  for (const char* bbox : {"1,2,3", "1,2,3,4,5", "a,b,c,d", "3,0,1,1", "0,0,1,1,", "nan,0,1,1"}) {
    const CliResult r = run({"--bbox", bbox});
    EXPECT_EQ(r.exit_code, 2) << bbox;
    EXPECT_THAT(r.err, HasSubstr("--bbox")) << bbox;
  }
  EXPECT_EQ(run({"--label", ""}).exit_code, 2);
  // A box away from every feature: nothing to write, said so, and no file.
  const CliResult empty = run({"--bbox", "0,0,1,1"});
  EXPECT_EQ(empty.exit_code, 1);
  EXPECT_THAT(empty.err, HasSubstr("no lifted feature matches"));
  EXPECT_FALSE(fs::exists(out));
}

TEST(ExportDb, TheExtensionSaysTheFormatsKind) {
  TempDir dir;
  TestDatabase db;
  Lifted(db, dir);
  RunOk(db, {"export", "gltf", (dir / "m.gltf").string()});
  EXPECT_EQ(ReadFile(dir / "m.gltf").front(), '{') << "JSON glTF, not GLB bytes";
  EXPECT_TRUE(fs::exists(dir / "m.bin"));
  RunOk(db, {"export", "gltf", (dir / "m.glb").string()});
  EXPECT_EQ(ReadFile(dir / "m.glb").substr(0, 4), "glTF");
  for (const auto& [format, name] : std::vector<std::pair<std::string, std::string>>{
           {"gltf", "m.obj"}, {"obj", "m.gltf"}, {"ply", "m"}, {"cityjson", "m.ply"}}) {
    const CliResult r = RunGeolift(db, {"export", format, (dir / name).string()});
    EXPECT_EQ(r.exit_code, 2) << format << " " << name;
    EXPECT_THAT(r.err, HasSubstr(name)) << r.err;
  }
}

TEST(ExportDb, AnOutputThatIsNotARegularFileIsRefusedAndKept) {
  TempDir dir;
  TestDatabase db;
  Lifted(db, dir);
  ASSERT_EQ(::mkfifo((dir / "fifo.obj").c_str(), 0600), 0);
  const CliResult fifo = RunGeolift(db, {"export", "obj", (dir / "fifo.obj").string()}, {}, 60);
  EXPECT_EQ(fifo.exit_code, 1);
  EXPECT_THAT(fifo.err, HasSubstr((dir / "fifo.obj").string() + ": is a FIFO"));
  EXPECT_TRUE(fs::is_fifo(fs::symlink_status(dir / "fifo.obj")));
  // The OBJ's MTL is checked as well, before anything is written.
  ASSERT_EQ(::mkfifo((dir / "side.mtl").c_str(), 0600), 0);
  EXPECT_EQ(RunGeolift(db, {"export", "obj", (dir / "side.obj").string()}).exit_code, 1);
  EXPECT_FALSE(fs::exists(dir / "side.obj"));
  // A link and its target stay as they were.
  std::ofstream(dir / "target") << "keep";
  fs::create_symlink(dir / "target", dir / "link.ply");
  const CliResult link = RunGeolift(db, {"export", "ply", (dir / "link.ply").string()});
  EXPECT_EQ(link.exit_code, 1);
  EXPECT_THAT(link.err, HasSubstr("symbolic link"));
  EXPECT_TRUE(fs::is_symlink(dir / "link.ply"));
  EXPECT_EQ(ReadFile(dir / "target"), "keep");
  // /dev/null has no model extension: refused before anything is looked at.
  const CliResult device = RunGeolift(db, {"export", "obj", "/dev/null"});
  EXPECT_EQ(device.exit_code, 2) << "no .obj extension";
  if (::geteuid() == 0) {
    ASSERT_EQ(::mknod((dir / "null.ply").c_str(), S_IFCHR | 0666, ::makedev(1, 3)), 0);
    const CliResult dev = RunGeolift(db, {"export", "ply", (dir / "null.ply").string()});
    EXPECT_EQ(dev.exit_code, 1);
    EXPECT_THAT(dev.err, HasSubstr("character device"));
    EXPECT_TRUE(fs::is_character_file(dir / "null.ply"));
  }
  std::set<std::string> left;
  for (const auto& e : fs::directory_iterator(dir.path())) left.insert(e.path().filename());
  for (const std::string& name : left) {
    EXPECT_EQ(name.find(".tmp"), std::string::npos) << "left behind: " << name;
  }
}

}  // namespace
}  // namespace geolift
