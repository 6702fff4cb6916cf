// The geolift binary end to end: exit codes, messages, JSON, one transaction per command, SIGKILL
// safety, and the embedded cluster's lifecycle.
#include <fcntl.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/process.h"
#include "sql/migrate.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using testing::CliResult;
using testing::Json;
using testing::RunGeolift;
using testing::SharedDataDir;
using testing::TempDir;
using testing::TestDatabase;

void WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string Square(double x0, double y0, double size) {
  return fmt::format(
      R"({{"type": "Feature", "properties": {{}}, "geometry": {{"type": "Polygon", "coordinates": [[[{0}, {1}], [{2}, {1}], [{2}, {3}], [{0}, {3}], [{0}, {1}]]]}}}})",
      x0, y0, x0 + size, y0 + size);
}

std::string GeoJson(const std::string& features) {
  return R"({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}}, "features": [)" +
         features + "]}";
}

TEST(Cli, HelpTeachesTheCommands) {
  TestDatabase db;
  const CliResult top = RunGeolift(db, {"--help"});
  EXPECT_EQ(top.exit_code, 0);
  for (const char* word : {"init", "ingest", "info", "db", "--db", "GEOLIFT_HOME"}) {
    EXPECT_NE(top.out.find(word), std::string::npos) << word << "\n" << top.out;
  }
  const CliResult gis = RunGeolift(db, {"ingest", "gis", "--help"});
  EXPECT_EQ(gis.exit_code, 0);
  for (const char* flag : {"--layer", "--label-field", "--label", "--label-map", "--height-field",
                           "--crs", "--replace"}) {
    EXPECT_NE(gis.out.find(flag), std::string::npos) << flag;
  }
  const CliResult sfm = RunGeolift(db, {"ingest", "sfm", "--help"});
  for (const char* flag :
       {"--name", "--format", "--crs", "colmap", "openmvg", "opensfm", "bundler", "ply", "las"}) {
    EXPECT_NE(sfm.out.find(flag), std::string::npos) << flag;
  }
}

// geolift runs lift, export and db itself, without GDAL's libraries, and hands every other
// command (and the overall help) to geolift-full: to the user it is one command.
TEST(Cli, TheFrontRunsItsCommandsAndHandsTheRestToTheFullBinary) {
  TestDatabase db;
  const fs::path front = testing::BinaryDir() / "bin" / "geolift";
  ASSERT_TRUE(fs::exists(testing::BinaryDir() / "bin" / "geolift-full"));
  const RunResult libs = RunProcess({"/usr/bin/ldd", front.string()});
  EXPECT_EQ(libs.output.find("libgdal"), std::string::npos) << libs.output;
  EXPECT_EQ(libs.output.find("libopencv"), std::string::npos) << libs.output;
  // Its own commands, after global options (--db takes a value) ...
  const CliResult lift_help = RunGeolift(db, {"-q", "--db", db.url(), "lift", "--help"});
  EXPECT_EQ(lift_help.exit_code, 0);
  EXPECT_NE(lift_help.out.find("--print-default-rules"), std::string::npos) << lift_help.out;
  EXPECT_EQ(RunGeolift(db, {"export", "--help"}).exit_code, 0);
  // ... and the full binary's, with their flags, exit codes and errors.
  const CliResult init = RunGeolift(db, {"--db=" + db.url(), "-v", "init", "--crs", "EPSG:28992"});
  EXPECT_EQ(init.exit_code, 0) << init.err;
  const CliResult info = RunGeolift(db, {"info", "--json"});
  EXPECT_EQ(info.exit_code, 0) << info.err;
  EXPECT_EQ(Json(info)["features"], 0);
  const CliResult missing = RunGeolift(db, {"ingest", "gis", "/nonexistent.geojson"});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find("/nonexistent.geojson"), std::string::npos) << missing.err;
  EXPECT_EQ(RunGeolift(db, {"nosuchcommand"}).exit_code, 2);
  const CliResult version = RunGeolift(db, {"--version"});
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out.find("geolift"), std::string::npos);
}

TEST(Cli, UsageErrorsExitWithTwo) {
  TestDatabase db;
  EXPECT_EQ(RunGeolift(db, {}).exit_code, 2) << "no command";
  EXPECT_EQ(RunGeolift(db, {"ingest", "sfm", "/tmp"}).exit_code, 2) << "--name is required";
  EXPECT_EQ(RunGeolift(db, {"init", "--crs", "notacrs"}).exit_code, 2);
  const CliResult geographic = RunGeolift(db, {"init", "--crs", "EPSG:4326"});
  EXPECT_EQ(geographic.exit_code, 2);
  EXPECT_NE(geographic.err.find("geographic"), std::string::npos) << geographic.err;
  EXPECT_EQ(RunGeolift(db, {"ingest", "sfm", "/tmp", "--name", "x", "--format", "obj"}).exit_code,
            2);
}

TEST(Cli, InfoJsonOnAnEmptyProject) {
  TestDatabase db;
  const CliResult r = RunGeolift(db, {"info", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["crs"].is_null());
  EXPECT_EQ(j["features"], 0);
  EXPECT_EQ(j["labels"]["building"], 0);
  EXPECT_EQ(j["labels"].size(), 6u);
  EXPECT_TRUE(j["layers"].is_array());
  EXPECT_TRUE(j["reconstructions"].is_array());
}

TEST(Cli, IngestThenInfoJson) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/bgt_sqlite/bgt_pand.sqlite");
  TestDatabase db;
  const fs::path bgt = SharedDataDir() / "delft/bgt_sqlite";
  const CliResult ingest = RunGeolift(db, {"ingest", "gis", (bgt / "bgt_pand.sqlite").string(),
                                           (bgt / "bgt_waterdeel.sqlite").string()});
  ASSERT_EQ(ingest.exit_code, 0) << ingest.err;
  EXPECT_NE(ingest.out.find("buildingpart"), std::string::npos) << ingest.out;
  const CliResult info = RunGeolift(db, {"info", "--json"});
  ASSERT_EQ(info.exit_code, 0) << info.err;
  const auto j = nlohmann::json::parse(info.out);
  EXPECT_EQ(j["crs"], "EPSG:28992");
  EXPECT_EQ(j["features"], 163);
  EXPECT_EQ(j["labels"]["building"], 160);
  EXPECT_EQ(j["labels"]["water"], 3);
  ASSERT_EQ(j["layers"].size(), 2u);
  EXPECT_EQ(j["layers"][0]["name"], "buildingpart");
  EXPECT_EQ(j["layers"][0]["features"], 160);
  const CliResult text = RunGeolift(db, {"info"});
  EXPECT_NE(text.out.find("EPSG:28992"), std::string::npos);
  EXPECT_NE(text.out.find("building"), std::string::npos);
}

TEST(Cli, OneTransactionPerCommand) {
  TempDir dir;
  WriteFile(dir / "good.geojson", GeoJson(Square(85000, 447000, 10)));
  WriteFile(dir / "bad.geojson", "{\"type\": \"FeatureCollection\", \"features\": [ {broken");
  TestDatabase db;
  const std::string before = db.Fingerprint();
  const CliResult r = RunGeolift(db, {"ingest", "gis", (dir / "good.geojson").string(),
                                      (dir / "bad.geojson").string(), "--label", "building"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("bad.geojson"), std::string::npos) << r.err;
  EXPECT_EQ(db.Fingerprint(), before) << "the good file's rows must roll back with the bad one";
  EXPECT_TRUE(r.out.empty()) << "no report for work that did not land: " << r.out;
}

TEST(Cli, DuplicateIngestIsRefusedThenReplaced) {
  TempDir dir;
  WriteFile(dir / "a.geojson", GeoJson(Square(85000, 447000, 10)));
  TestDatabase db;
  const std::vector<std::string> args = {"ingest", "gis", (dir / "a.geojson").string(), "--label",
                                         "building"};
  ASSERT_EQ(RunGeolift(db, args).exit_code, 0);
  const CliResult again = RunGeolift(db, args);
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_NE(again.err.find("--replace"), std::string::npos) << again.err;
  std::vector<std::string> replace = args;
  replace.push_back("--replace");
  const CliResult swapped = RunGeolift(db, replace);
  EXPECT_EQ(swapped.exit_code, 0) << swapped.err;
  EXPECT_EQ(db.Count("geolift.features"), 1);
}

TEST(Cli, NoProgressNoiseWhenNotATerminal) {
  GEOLIFT_REQUIRE_SHARED_DATA("tudcampus/tudcampus.geojson");
  TestDatabase db;
  const CliResult r = RunGeolift(
      db, {"--quiet", "ingest", "gis", (SharedDataDir() / "tudcampus/tudcampus.geojson").string(),
           "--label", "building"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos);
  EXPECT_TRUE(r.err.empty()) << r.err;
}

// Writes a binary little-endian PLY of n points on a grid.
void WritePly(const fs::path& path, int64_t n) {
  std::ofstream out(path, std::ios::binary);
  out << "ply\nformat binary_little_endian 1.0\nelement vertex " << n
      << "\nproperty double x\nproperty double y\nproperty double z\n"
         "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  std::vector<char> buffer;
  buffer.reserve(27 * 65536);
  for (int64_t i = 0; i < n; ++i) {
    const double xyz[3] = {static_cast<double>(i % 1000), static_cast<double>(i / 1000), 0.5};
    const unsigned char rgb[3] = {1, 2, 3};
    buffer.insert(buffer.end(), reinterpret_cast<const char*>(xyz),
                  reinterpret_cast<const char*>(xyz) + 24);
    buffer.insert(buffer.end(), rgb, rgb + 3);
    if (buffer.size() >= 27 * 65536) {
      out.write(buffer.data(), static_cast<std::streamsize>(buffer.size()));
      buffer.clear();
    }
  }
  out.write(buffer.data(), static_cast<std::streamsize>(buffer.size()));
}

TEST(Cli, SigkillMidIngestLeavesTheDatabaseAsItWas) {
  TempDir dir;
  WritePly(dir / "big.ply", 6'000'000);
  TestDatabase db;
  WriteFile(dir / "a.geojson", GeoJson(Square(85000, 447000, 10)));
  ASSERT_EQ(RunGeolift(db, {"ingest", "gis", (dir / "a.geojson").string(), "--label", "building"})
                .exit_code,
            0);
  const std::string before = db.Fingerprint();

  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    setenv("GEOLIFT_DB", db.url().c_str(), 1);
    const int devnull = ::open("/dev/null", O_WRONLY);
    dup2(devnull, 1);
    dup2(devnull, 2);
    execl(testing::GeoliftBinary().c_str(), "geolift", "ingest", "sfm", (dir / "big.ply").c_str(),
          "--name", "big", nullptr);
    _exit(127);
  }
  // Wait until the server is inside the COPY of the points, then kill the client outright.
  bool copying = false;
  for (int i = 0; i < 400 && !copying; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    copying = db.Count("SELECT 1 FROM pg_stat_activity WHERE datname = '" + db.name() +
                       "' AND query LIKE 'COPY%sfm_points%'") > 0;
  }
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(copying) << "the ingest never reached the point COPY";
  ASSERT_TRUE(WIFSIGNALED(status)) << "the ingest finished before it could be killed";
  // The server notices the dead client and rolls back; give it a moment.
  for (int i = 0; i < 100; ++i) {
    if (db.Count("SELECT 1 FROM pg_stat_activity WHERE datname = '" + db.name() +
                 "' AND query LIKE 'COPY%'") == 0)
      break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(db.Fingerprint(), before);
  EXPECT_EQ(
      db.Count(
          "SELECT 1 FROM pg_tables WHERE schemaname = 'geolift' AND tablename LIKE 'sfm_points_%'"),
      0);
  // And the same ingest then goes through.
  const CliResult r =
      RunGeolift(db, {"ingest", "sfm", (dir / "big.ply").string(), "--name", "big", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["points"], 6'000'000);
  EXPECT_EQ(db.Count("geolift.sfm_points"), 6'000'000);
}

int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  socklen_t len = sizeof(addr);
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  close(fd);
  return ntohs(addr.sin_port);
}

// The embedded cluster, in its own GEOLIFT_HOME: created on first use, socket only, not root.
TEST(Cli, EmbeddedClusterLifecycle) {
  TempDir dir;
  const fs::path home = dir / "home";
  TestDatabase unused;  // RunGeolift needs one; GEOLIFT_DB= removes it below
  const std::vector<std::string> env = {"GEOLIFT_DB=", "GEOLIFT_HOME=" + home.string()};
  const CliResult none = RunGeolift(unused, {"db", "status"}, env);
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_NE(none.out.find("not created"), std::string::npos) << none.out;

  // Any command starts it on demand.
  const CliResult info = RunGeolift(unused, {"info", "--json"}, env);
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_TRUE(fs::exists(home / "pgdata" / "PG_VERSION"));
  const CliResult status = RunGeolift(unused, {"db", "status", "--json"}, env);
  ASSERT_EQ(status.exit_code, 0) << status.err;
  const auto s = nlohmann::json::parse(status.out);
  EXPECT_TRUE(s["running"].get<bool>());
  EXPECT_FALSE(s["tcp"].get<bool>());
  struct stat st {};
  ASSERT_EQ(stat((home / "pgdata").c_str(), &st), 0);
  EXPECT_NE(st.st_uid, 0u) << "the server must not run as root";
  EXPECT_TRUE(fs::exists(home / "run" / ".s.PGSQL.5432")) << "the socket lives inside GEOLIFT_HOME";

  // psql accepts the URL; the server listens on no TCP address.
  const CliResult url = RunGeolift(unused, {"db", "url"}, env);
  ASSERT_EQ(url.exit_code, 0);
  std::string u = url.out;
  while (!u.empty() && u.back() == '\n') u.pop_back();
  RunResult psql = RunProcess({"/usr/bin/psql", u, "-XAtc", "SHOW listen_addresses"});
  EXPECT_EQ(psql.exit_code, 0) << psql.output;
  EXPECT_EQ(psql.output, "\n") << "listen_addresses must be empty";
  // The server loads PostGIS once, for all its connections.
  RunResult preload = RunProcess({"/usr/bin/psql", u, "-XAtc", "SHOW shared_preload_libraries"});
  EXPECT_EQ(preload.output, "postgis-3\n");
  // Its malloc uses huge pages (core/heap.h), set by glibc tunables in its environment: its heap
  // grew by the 32 MB top pad at once and, where the kernel has transparent huge pages, was
  // advised for them.
  {
    std::ifstream pid_file(home / "pgdata" / "postmaster.pid");
    pid_t postmaster = 0;
    pid_file >> postmaster;
    std::ifstream smaps("/proc/" + std::to_string(postmaster) + "/smaps");
    std::string line;
    long heap_kb = -1, eligible = -1;
    bool in_heap = false;
    while (std::getline(smaps, line)) {
      if (line.find(" [heap]") != std::string::npos) {
        in_heap = true;
      } else if (in_heap && line.rfind("Size:", 0) == 0) {
        heap_kb = std::stol(line.substr(5));
      } else if (in_heap && line.rfind("THPeligible:", 0) == 0) {
        eligible = std::stol(line.substr(12));
        in_heap = false;
      }
    }
    EXPECT_GE(heap_kb, 32 << 10) << "the server's heap is " << heap_kb << " kB";
    std::ifstream thp("/sys/kernel/mm/transparent_hugepage/enabled");
    std::string modes;
    std::getline(thp, modes);
    if (!modes.empty() && modes.find("[never]") == std::string::npos) {
      EXPECT_EQ(eligible, 1);
    }
  }
  RunResult tables = RunProcess({"/usr/bin/psql", u, "-XAtc", "SELECT count(*) FROM labels"});
  EXPECT_EQ(tables.output, "6\n") << "search_path reaches the geolift schema: " << tables.output;

  // Twice is harmless.
  EXPECT_EQ(RunGeolift(unused, {"db", "start"}, env).exit_code, 0);

  // The project database is a copy of the template that holds PostGIS and the schema; dropped by
  // hand, the next command makes it again, empty and at the current schema.
  const std::string admin = u.substr(0, u.find("/geolift?")) + "/postgres" + u.substr(u.find('?'));
  RunResult templ = RunProcess({"/usr/bin/psql", admin, "-XAtc",
                                "SELECT count(*) FROM pg_database WHERE datname = "
                                "'geolift_template'"});
  EXPECT_EQ(templ.output, "1\n") << templ.output;
  RunResult dropped =
      RunProcess({"/usr/bin/psql", admin, "-XAtc", "DROP DATABASE geolift WITH (FORCE)"});
  ASSERT_EQ(dropped.exit_code, 0) << dropped.output;
  const CliResult again = RunGeolift(unused, {"info", "--json"}, env);
  ASSERT_EQ(again.exit_code, 0) << again.err;
  RunResult version =
      RunProcess({"/usr/bin/psql", u, "-XAtc", "SELECT max(version) FROM schema_version"});
  EXPECT_EQ(version.output, std::to_string(sql::LatestSchemaVersion()) + "\n") << version.output;

  // A server killed outright leaves its socket and pid file behind: commands connect straight to
  // the socket, and when that is refused they start the server again.
  {
    std::ifstream pid_file(home / "pgdata" / "postmaster.pid");
    pid_t postmaster = 0;
    pid_file >> postmaster;
    ASSERT_GT(postmaster, 0);
    ASSERT_EQ(kill(postmaster, SIGKILL), 0);
    for (int i = 0; i < 100 && kill(postmaster, 0) == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    ASSERT_NE(kill(postmaster, 0), 0) << "the killed server is gone";
    EXPECT_TRUE(fs::exists(home / "run" / ".s.PGSQL.5432")) << "its socket file stays behind";
    const CliResult revived = RunGeolift(unused, {"info", "--json"}, env);
    ASSERT_EQ(revived.exit_code, 0) << revived.err;
    EXPECT_TRUE(
        nlohmann::json::parse(RunGeolift(unused, {"db", "status", "--json"}, env).out)["running"]
            .get<bool>());
  }

  // TCP only when asked: restart on a free port with --tcp; the password URL works from psql.
  ASSERT_EQ(RunGeolift(unused, {"db", "stop"}, env).exit_code, 0);
  const int port = FreePort();
  const CliResult tcp =
      RunGeolift(unused, {"db", "start", "--tcp", "--port", std::to_string(port)}, env);
  ASSERT_EQ(tcp.exit_code, 0) << tcp.err;
  const auto ts = nlohmann::json::parse(RunGeolift(unused, {"db", "status", "--json"}, env).out);
  EXPECT_TRUE(ts["tcp"].get<bool>());
  EXPECT_EQ(ts["port"], port);
  std::string tcp_url = RunGeolift(unused, {"db", "url", "--tcp"}, env).out;
  while (!tcp_url.empty() && tcp_url.back() == '\n') tcp_url.pop_back();
  EXPECT_NE(tcp_url.find("localhost:" + std::to_string(port)), std::string::npos) << tcp_url;
  RunResult over_tcp = RunProcess({"/usr/bin/psql", tcp_url, "-XAtc", "SHOW listen_addresses"});
  EXPECT_EQ(over_tcp.output, "localhost\n") << over_tcp.output;
  const std::string wrong = tcp_url.substr(0, tcp_url.find(':', 13) + 1) +
                            "wrong@localhost:" + std::to_string(port) + "/geolift";
  EXPECT_NE(RunProcess({"/usr/bin/psql", wrong, "-XAtc", "SELECT 1"}).exit_code, 0)
      << "a wrong password is refused";

  // Stop stops; the next start is socket-only again.
  const CliResult stop = RunGeolift(unused, {"db", "stop"}, env);
  EXPECT_EQ(stop.exit_code, 0) << stop.err;
  const CliResult after = RunGeolift(unused, {"db", "status"}, env);
  EXPECT_EQ(after.exit_code, 1);
  EXPECT_NE(after.out.find("stopped"), std::string::npos) << after.out;
  EXPECT_NE(RunGeolift(unused, {"db", "stop"}, env).out.find("not running"), std::string::npos);
}

}  // namespace
}  // namespace geolift
