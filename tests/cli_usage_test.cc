// The command line's own words: an unknown command named as unknown with the list to choose from,
// progress lines in batch logs (stderr not a terminal), and `init --origin` accepting what its help
// says.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::RunGeolift;
using testing::TempDir;
using testing::TestDatabase;

bool Has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(CliUsage, AnUnknownCommandIsNamedWithTheCommands) {
  TestDatabase db;
  const CliResult top = RunGeolift(db, {"frobnicate"});
  EXPECT_EQ(top.exit_code, 2);
  EXPECT_TRUE(Has(top.err, "unknown command 'frobnicate'")) << top.err;
  for (const char* command : {"init", "ingest", "lift", "export", "build", "db", "info"}) {
    EXPECT_TRUE(Has(top.err, command)) << command << " not listed: " << top.err;
  }
  EXPECT_FALSE(Has(top.err, "A subcommand is required")) << top.err;

  const CliResult after_db = RunGeolift(db, {"--db", db.url(), "-q", "frobnicate", "--x"});
  EXPECT_EQ(after_db.exit_code, 2);
  EXPECT_TRUE(Has(after_db.err, "unknown command 'frobnicate'")) << after_db.err;

  const CliResult nested = RunGeolift(db, {"ingest", "frob"});
  EXPECT_EQ(nested.exit_code, 2);
  EXPECT_TRUE(Has(nested.err, "unknown command 'frob'")) << nested.err;
  EXPECT_TRUE(Has(nested.err, "gis") && Has(nested.err, "sfm")) << nested.err;

  // `db` runs in the front binary (cli/main.cc), which has the same check.
  const CliResult front = RunGeolift(db, {"db", "frob"});
  EXPECT_EQ(front.exit_code, 2);
  EXPECT_TRUE(Has(front.err, "unknown command 'frob'") && Has(front.err, "start")) << front.err;
}

TEST(CliUsage, KnownCommandsAndTheirValuesAreNotMistakenForUnknownOnes) {
  TestDatabase db;
  // A value that looks like a command name, after an option that takes it.
  const CliResult init =
      RunGeolift(db, {"init", "--crs", "EPSG:28992", "--origin", "85000,447000"});
  EXPECT_EQ(init.exit_code, 0) << init.err;
  const CliResult info = RunGeolift(db, {"-q", "info"});
  EXPECT_EQ(info.exit_code, 0) << info.err;
}

TEST(CliUsage, InitOriginAcceptsWhatItsHelpSays) {
  const CliResult help = RunGeolift(TestDatabase(), {"init", "--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_TRUE(Has(help.out, "--origin X,Y[,Z] ")) << help.out;
  EXPECT_FALSE(Has(help.out, "FLOAT")) << help.out;
  EXPECT_FALSE(Has(help.out, " x 2")) << help.out;
  struct Case {
    std::vector<std::string> origin;
    int exit_code;
    std::string stored;  // origin_x, origin_y, origin_z
  } cases[] = {
      {{"85000,447000"}, 0, "85000,447000,0"},
      {{"85000,447000,-2.5"}, 0, "85000,447000,-2.5"},
      {{"85000"}, 2, ""},
      {{"1,2,3,4"}, 2, ""},
      {{"85000,nan"}, 2, ""},
      {{"85000,"}, 2, ""},
      {{"85000", "447000"}, 2, ""},  // the help says X,Y: one word
  };
  for (const Case& c : cases) {
    TestDatabase db;
    std::vector<std::string> args = {"init", "--crs", "EPSG:28992", "--origin"};
    args.insert(args.end(), c.origin.begin(), c.origin.end());
    const CliResult r = RunGeolift(db, args);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.origin[0] << ": " << r.err;
    if (c.exit_code == 0) {
      EXPECT_EQ(db.Scalar("SELECT origin_x || ',' || origin_y || ',' || origin_z FROM "
                          "geolift.project"),
                c.stored);
    } else {
      EXPECT_EQ(db.Count("geolift.project"), 0) << c.origin[0];
    }
  }
}

std::string Squares(int n) {
  std::string features;
  for (int i = 0; i < n; ++i) {
    const double x0 = 85000 + 20 * i, y0 = 447000;
    features += fmt::format(
        R"({}{{"type": "Feature", "properties": {{}}, "geometry": {{"type": "Polygon", "coordinates": [[[{}, {}], [{}, {}], [{}, {}], [{}, {}], [{}, {}]]]}}}})",
        i ? ", " : "", x0, y0, x0 + 10, y0, x0 + 10, y0 + 10, x0, y0 + 10, x0, y0);
  }
  return R"({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}}, "features": [)" +
         features + "]}";
}

TEST(CliUsage, BatchLogsGetProgressLines) {
  TempDir dir;
  { std::ofstream(dir / "squares.geojson") << Squares(30); }
  const std::vector<std::string> ingest = {"ingest", "gis", (dir / "squares.geojson").string(),
                                           "--label", "building"};
  {
    // A line at every update (0 s apart), and one at the end; never a terminal's '\r'.
    TestDatabase db;
    const CliResult r = RunGeolift(db, ingest, {"GEOLIFT_PROGRESS_SECONDS=0"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(Has(r.err, "ingest squares: 15/30 features (50%")) << r.err;
    EXPECT_TRUE(Has(r.err, "ingest squares: 30 features in ")) << r.err;
    EXPECT_FALSE(Has(r.err, "\r")) << r.err;
  }
  {
    // The default (10 s) says nothing about work that ends sooner; --quiet never does.
    TestDatabase db;
    const CliResult r = RunGeolift(db, ingest);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_FALSE(Has(r.err, "features (")) << r.err;
  }
  {
    TestDatabase db;
    std::vector<std::string> quiet = {"--quiet"};
    quiet.insert(quiet.end(), ingest.begin(), ingest.end());
    const CliResult r = RunGeolift(db, quiet, {"GEOLIFT_PROGRESS_SECONDS=0"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(r.err.empty()) << r.err;
  }
}

}  // namespace
}  // namespace geolift
