// CityJSON of the Delft build as val3dity and CityJSON tools read it (issue 13, item 14): the
// referenceSystem is the compound CRS the heights are in (EPSG:7415, RD New + NAP, from the AHN3
// clouds), no triangle has an edge at or below val3dity's 1 mm snap tolerance, and every building
// solid stays closed. A project without a compound cloud keeps the project CRS.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "lift/writers/validate.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::RunOk;
using testing::SharedDataDir;
using testing::SourceDir;
using testing::TempDir;
using testing::TestDatabase;

std::vector<std::string> DelftBuildArgs(const fs::path& out) {
  std::vector<std::string> args = {"build", out.string(), "--crs", "EPSG:28992", "--gis"};
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(SharedDataDir() / "delft" / "bgt_sqlite")) {
    if (e.path().extension() == ".sqlite") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  args.insert(args.end(), files.begin(), files.end());
  args.push_back("--points");
  for (int k : {1, 2})
    args.push_back(
        (SharedDataDir() / "delft" / "ahn3_las" / fmt::format("ahn3_cropped_{}.las", k)).string());
  args.insert(args.end(), {"--points-crs", "EPSG:7415"});
  return args;
}

nlohmann::json ReadJson(const fs::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

// The surfaces (outer rings) of a geometry, whatever its type.
std::vector<std::vector<int64_t>> Rings(const nlohmann::json& geometry) {
  std::vector<std::vector<int64_t>> rings;
  const nlohmann::json& b = geometry["boundaries"];
  if (geometry["type"] == "Solid") {
    for (const auto& shell : b)
      for (const auto& surface : shell) rings.push_back(surface[0].get<std::vector<int64_t>>());
  } else {
    for (const auto& surface : b) rings.push_back(surface[0].get<std::vector<int64_t>>());
  }
  return rings;
}

TEST(CityJsonQualityDb, DelftNamesTheCompoundCrsHasNoEdgeUnderOneMmAndClosedSolids) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/ahn3_las/ahn3_cropped_1.las");
  TempDir dir;
  TestDatabase db;
  const fs::path out = dir / "delft.city.json";
  RunOk(db, DelftBuildArgs(out));
  EXPECT_EQ(db.Scalar("SELECT crs || ' ' || crs_3d FROM geolift.project"), "EPSG:28992 EPSG:7415");
  const nlohmann::json doc = ReadJson(out);
  EXPECT_EQ(doc["metadata"]["referenceSystem"], "https://www.opengis.net/def/crs/EPSG/0/7415");

  // Edges on the file's 1 mm grid: a squared length of 1 is one grid step, which val3dity's 1 mm
  // snapping merges.
  const nlohmann::json& vertices = doc["vertices"];
  int64_t short_edges = 0, solids = 0, edges = 0;
  std::string first_short;
  for (const auto& [id, object] : doc["CityObjects"].items()) {
    for (const auto& geometry : object["geometry"]) {
      for (const std::vector<int64_t>& ring : Rings(geometry)) {
        for (size_t k = 0; k < ring.size(); ++k) {
          const auto& a = vertices[ring[k]];
          const auto& c = vertices[ring[(k + 1) % ring.size()]];
          int64_t d2 = 0;
          for (int i = 0; i < 3; ++i) {
            const int64_t d = a[i].get<int64_t>() - c[i].get<int64_t>();
            d2 += d * d;
          }
          ++edges;
          if (d2 <= 1) {
            if (short_edges++ == 0) first_short = id;
          }
        }
      }
      if (geometry["type"] != "Solid") continue;
      ++solids;
      const lift::CityJsonShell shell = lift::ReadCityJsonSolid(doc, id);
      const lift::ShellCheck check = lift::CheckShell(shell.vertices_crs, shell.triangles);
      EXPECT_TRUE(check.closed && check.oriented) << id << " is not a closed, outward solid";
    }
  }
  EXPECT_GT(edges, 50000);
  EXPECT_GE(solids, 150);  // the buildings
  EXPECT_EQ(short_edges, 0) << "first on " << first_short;
}

TEST(CityJsonQualityDb, ProjectCrsWhenNoCloudGivesAVerticalCrs) {
  TempDir dir;
  TestDatabase db;
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (SourceDir() / "examples/synthetic_campus/map.geojson").string(),
             "--label-field", "class"});
  RunOk(db, {"lift"});
  RunOk(db, {"export", "cityjson", (dir / "m.city.json").string()});
  EXPECT_EQ(db.Scalar("SELECT coalesce(crs_3d, 'none') FROM geolift.project"), "none");
  EXPECT_EQ(ReadJson(dir / "m.city.json")["metadata"]["referenceSystem"],
            "https://www.opengis.net/def/crs/EPSG/0/28992");
}

}  // namespace
}  // namespace geolift
