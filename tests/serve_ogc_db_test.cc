// OGC API - Features of geolift serve (Part 1 core + GeoJSON, Part 2 CRS), over loopback with
// GDAL's own OAPIF driver (ogrinfo, ogr2ogr) and curl, on a scene whose answers are known exactly:
// layer "map" with two buildings (A: 20 x 20 m, 10 m high; B: 20 m high) on a lawn L, and layer
// "side water" with a pond P east of them, all in EPSG:28992, lifted by the default rules.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>

#include "core/process.h"
#include "tests/support/lawn_map.h"
#include "tests/support/pg_test.h"
#include "tests/support/serve_process.h"

namespace geolift {
namespace {

using nlohmann::json;
using testing::HttpGet;
using testing::HttpReply;
using testing::RunOk;
using testing::ServeProcess;
using testing::TempDir;
using testing::TestDatabase;

const char* kCrs84 = "http://www.opengis.net/def/crs/OGC/1.3/CRS84";
const char* kRd = "http://www.opengis.net/def/crs/EPSG/0/28992";

void MakeScene(const TestDatabase& db, const TempDir& dir) {
  testing::WriteLawnMap(dir / "map.geojson");
  std::ofstream(dir / "side water.geojson") << R"({"type": "FeatureCollection",
  "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}},
  "features": [
  {"type": "Feature", "properties": {"id": "P", "class": "water", "height_m": null, "name": "Oude \"Gracht\" \u00e9"},
   "geometry": {"type": "Polygon", "coordinates": [[[85100.25, 447000.5], [85120, 447000.5],
     [85120, 447020], [85100.25, 447020], [85100.25, 447000.5]]]}}]})";
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  for (const char* file : {"map.geojson", "side water.geojson"}) {
    RunOk(db, {"ingest", "gis", (dir / file).string(), "--label-field", "class", "--height-field",
               "height_m", "--id-field", "id"});
  }
  RunOk(db, {"lift"});
}

class ServeOgc : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    db_ = new TestDatabase;
    MakeScene(*db_, *dir_);
    // Not thrown from here: gtest would report the tests as skipped, and ctest pass them.
    try {
      server_ = new ServeProcess(*db_);
    } catch (const std::exception& e) {
      start_error_ = e.what();
    }
  }
  void SetUp() override { ASSERT_NE(server_, nullptr) << start_error_; }
  static void TearDownTestSuite() {
    delete server_;
    delete db_;
    delete dir_;
  }
  static std::string Q(const std::string& sql) { return db_->Scalar(sql); }
  static std::string Url(const std::string& path) { return server_->url() + path; }
  static json GetJson(const std::string& path, int status = 200) {
    const HttpReply r = HttpGet(Url(path));
    EXPECT_EQ(r.status, status) << path << "\n" << r.body;
    try {
      return json::parse(r.body);
    } catch (const json::exception& e) {
      ADD_FAILURE() << path << ": not JSON: " << r.body.substr(0, 500);
      return json();
    }
  }
  static std::string IdOf(const std::string& source_id) {
    return Q("SELECT id FROM geolift.features WHERE source_id = '" + source_id + "'");
  }
  // The feature ids features_in gives for a region (SQL text), sorted, space-separated.
  static std::string FeaturesIn(const std::string& region) {
    return Q(
        "SELECT coalesce(string_agg(feature_id::text, ' ' ORDER BY feature_id), '') FROM "
        "geolift.features_in(" +
        region + ")");
  }
  static std::string Joined(std::vector<int64_t> ids) {
    std::sort(ids.begin(), ids.end());
    std::string out;
    for (int64_t id : ids) out += (out.empty() ? "" : " ") + std::to_string(id);
    return out;
  }
  static std::vector<int64_t> IdsOf(const json& collection) {
    std::vector<int64_t> ids;
    for (const json& f : collection["features"]) ids.push_back(f["id"].get<int64_t>());
    return ids;
  }
  static RunResult Gdal(const std::vector<std::string>& argv) {
    RunOptions options;
    options.split_stderr = true;
    options.timeout_s = 120;
    return RunProcess(argv, options);
  }
  static TempDir* dir_;
  static TestDatabase* db_;
  static ServeProcess* server_;
  static std::string start_error_;
};
TempDir* ServeOgc::dir_ = nullptr;
TestDatabase* ServeOgc::db_ = nullptr;
ServeProcess* ServeOgc::server_ = nullptr;
std::string ServeOgc::start_error_;

// A box of the project CRS as lon/lat: the extent of its corners in EPSG:4326, by PostGIS.
struct LonLatBox {
  double min_lon, min_lat, max_lon, max_lat;
};

LonLatBox ToLonLat(const TestDatabase& db, double minx, double miny, double maxx, double maxy) {
  sql::Connection conn = db.Connect();
  const sql::Result r = conn.Query(
      "SELECT ST_XMin(b), ST_YMin(b), ST_XMax(b), ST_YMax(b) FROM (SELECT ST_Extent(ST_Transform("
      "ST_MakeEnvelope($1, $2, $3, $4, 28992), 4326)) AS b) q",
      minx, miny, maxx, maxy);
  return {r.Double(0, 0), r.Double(0, 1), r.Double(0, 2), r.Double(0, 3)};
}

std::string EnvelopeSql(const LonLatBox& b) {
  return fmt::format("ST_MakeEnvelope({:.17g}, {:.17g}, {:.17g}, {:.17g}, 4326)", b.min_lon,
                     b.min_lat, b.max_lon, b.max_lat);
}

// ---- discovery ---------------------------------------------------------------------------------

TEST_F(ServeOgc, LandingPageAndConformanceNameWhatTheServerDoes) {
  const json landing = GetJson("/");
  std::map<std::string, std::string> rels;
  for (const json& link : landing["links"]) rels[link["rel"]] = link["href"];
  EXPECT_EQ(rels["conformance"], Url("/conformance"));
  EXPECT_EQ(rels["data"], Url("/collections"));
  EXPECT_EQ(rels["self"], Url("/"));
  EXPECT_EQ(GetJson("/?f=json"), landing);
  const json conformance = GetJson("/conformance");
  const std::set<std::string> classes(conformance["conformsTo"].begin(),
                                      conformance["conformsTo"].end());
  EXPECT_EQ(classes,
            (std::set<std::string>{"http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/core",
                                   "http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/geojson",
                                   "http://www.opengis.net/spec/ogcapi-features-2/1.0/conf/crs"}));
}

TEST_F(ServeOgc, CollectionsAreAllFeaturesEachLayerAndEachLabel) {
  const json list = GetJson("/collections");
  std::vector<std::string> ids;
  for (const json& c : list["collections"]) ids.push_back(c["id"]);
  EXPECT_EQ(ids, (std::vector<std::string>{"features", "layer-map", "layer-side_water",
                                           "label-building", "label-plants", "label-water"}));
  const json buildings = GetJson("/collections/label-building");
  EXPECT_EQ(buildings["itemType"], "feature");
  EXPECT_EQ(buildings["storageCrs"], kRd);
  EXPECT_EQ(buildings["crs"][0], kCrs84);
  EXPECT_NE(std::find(buildings["crs"].begin(), buildings["crs"].end(), kRd),
            buildings["crs"].end());
  // The buildings span 85000..85060 x 447000..447020.
  EXPECT_EQ(buildings["extent"]["spatial"]["storageCrsBbox"][0],
            json::parse("[85000, 447000, 85060, 447020]"));
  const LonLatBox b = ToLonLat(*db_, 85000, 447000, 85060, 447020);
  const json lonlat = buildings["extent"]["spatial"]["bbox"][0];
  EXPECT_NEAR(lonlat[0].get<double>(), b.min_lon, 1e-9);
  EXPECT_NEAR(lonlat[1].get<double>(), b.min_lat, 1e-9);
  EXPECT_NEAR(lonlat[2].get<double>(), b.max_lon, 1e-9);
  EXPECT_NEAR(lonlat[3].get<double>(), b.max_lat, 1e-9);
  EXPECT_EQ(buildings["extent"]["spatial"]["crs"], kCrs84);
  std::map<std::string, std::string> rels;
  for (const json& link : buildings["links"]) rels[link["rel"]] = link["href"];
  EXPECT_EQ(rels["self"], Url("/collections/label-building"));
  EXPECT_EQ(rels["items"], Url("/collections/label-building/items"));
}

TEST_F(ServeOgc, OgrinfoListsEveryCollectionWithItsFeatureCount) {
  const RunResult r = Gdal({"/usr/bin/ogrinfo", "-ro", "-al", "-so", "OAPIF:" + server_->url()});
  ASSERT_EQ(r.exit_code, 0) << r.error_output;
  std::map<std::string, int64_t> counts;
  std::string layer;
  std::istringstream lines(r.output);
  for (std::string line; std::getline(lines, line);) {
    std::smatch m;
    if (std::regex_match(line, m, std::regex(R"(Layer name: (\S+))"))) layer = m[1];
    if (std::regex_match(line, m, std::regex(R"(Feature Count: (\d+))")))
      counts[layer] = std::stoll(m[1]);
  }
  EXPECT_EQ(counts, (std::map<std::string, int64_t>{{"features", 4},
                                                    {"layer-map", 3},
                                                    {"layer-side_water", 1},
                                                    {"label-building", 2},
                                                    {"label-plants", 1},
                                                    {"label-water", 1}}))
      << r.output;
}

// ---- items -------------------------------------------------------------------------------------

TEST_F(ServeOgc, FeaturesCarryTheirFootprintLabelLayerAndHeights) {
  const json a = GetJson("/collections/features/items/" + IdOf("A") + "?crs=EPSG:28992");
  EXPECT_EQ(a["type"], "Feature");
  EXPECT_EQ(a["id"].get<int64_t>(), std::stoll(IdOf("A")));
  EXPECT_EQ(a["geometry"], json::parse(R"({"type": "MultiPolygon", "coordinates": [[[[85000,
    447000], [85020, 447000], [85020, 447020], [85000, 447020], [85000, 447000]]]]})"));
  const json& p = a["properties"];
  EXPECT_EQ(p["label"], "building");
  EXPECT_EQ(p["layer"], "map");
  EXPECT_EQ(p["source_id"], "A");
  EXPECT_EQ(p["source_height_m"], 10);
  EXPECT_NEAR(p["height_m"].get<double>(), 10, 1e-9);  // roof 10 m above a base at 0
  EXPECT_NEAR(p["roof_height_m"].get<double>(), 10, 1e-9);
  EXPECT_EQ(p["rule"], Q("SELECT rule FROM geolift.meshes_named WHERE source_id = 'A'"));
  const json pond = GetJson("/collections/layer-side_water/items/" + IdOf("P"));
  EXPECT_EQ(pond["properties"]["attributes"]["name"], "Oude \"Gracht\" \u00e9");
  EXPECT_EQ(pond["properties"]["label"], "water");
  EXPECT_TRUE(pond["properties"]["source_height_m"].is_null());
  // A feature of another collection is not one of this one.
  const json missing = GetJson("/collections/label-water/items/" + IdOf("A"), 404);
  EXPECT_EQ(missing["status"], 404);
}

TEST_F(ServeOgc, BboxAnswersAreTheFeaturesThatFeaturesInGives) {
  struct Case {
    double minx, miny, maxx, maxy;
  };
  const std::vector<Case> cases = {
      {85005, 447005, 85010, 447010},   // inside A (and the lawn)
      {85025, 447005, 85035, 447015},   // between A and B: the lawn only
      {85030, 447005, 85105, 447010},   // B, the lawn and the pond
      {84900, 446900, 85200, 447100},   // everything
      {85085, 446900, 85095, 446950},   // nothing
      {85110, 447010, 85115, 447015}};  // the pond only
  for (const Case& c : cases) {
    const std::string rd_box = fmt::format("{},{},{},{}", c.minx, c.miny, c.maxx, c.maxy);
    const std::string want = FeaturesIn(fmt::format("ST_MakeEnvelope({}, 28992)", rd_box));
    // In the project CRS (bbox-crs), and in CRS84 (the default).
    EXPECT_EQ(Joined(IdsOf(GetJson("/collections/features/items?limit=100&bbox=" + rd_box +
                                   "&bbox-crs=" + kRd))),
              want)
        << rd_box;
    const LonLatBox b = ToLonLat(*db_, c.minx, c.miny, c.maxx, c.maxy);
    const std::string lonlat =
        fmt::format("{:.17g},{:.17g},{:.17g},{:.17g}", b.min_lon, b.min_lat, b.max_lon, b.max_lat);
    const json page = GetJson("/collections/features/items?limit=100&bbox=" + lonlat);
    EXPECT_EQ(Joined(IdsOf(page)), FeaturesIn(EnvelopeSql(b))) << lonlat;
    EXPECT_EQ(page["numberMatched"].get<size_t>(), page["features"].size());
    // The same through GDAL's OAPIF driver, whose spatial filter is in the layer CRS (CRS84).
    const RunResult r =
        Gdal({"/usr/bin/ogrinfo", "-ro", "-q", "OAPIF:" + server_->url(), "features", "-spat",
              fmt::format("{:.17g}", b.min_lon), fmt::format("{:.17g}", b.min_lat),
              fmt::format("{:.17g}", b.max_lon), fmt::format("{:.17g}", b.max_lat)});
    ASSERT_EQ(r.exit_code, 0) << r.error_output;
    std::vector<int64_t> ids;
    const std::regex fid(R"(OGRFeature\(features\):(\d+))");
    for (auto it = std::sregex_iterator(r.output.begin(), r.output.end(), fid);
         it != std::sregex_iterator(); ++it)
      ids.push_back(std::stoll((*it)[1]));
    EXPECT_EQ(Joined(ids), FeaturesIn(EnvelopeSql(b))) << lonlat << "\n" << r.output;
  }
  // A box as large as the world (as clients ask for everything) finds everything; one far away
  // finds nothing.
  EXPECT_EQ(Joined(IdsOf(GetJson("/collections/features/items?bbox=-180,-90,180,90"))),
            Q("SELECT string_agg(id::text, ' ' ORDER BY id) FROM geolift.features"));
  EXPECT_EQ(GetJson("/collections/features/items?bbox=100,0,101,1")["numberMatched"], 0);
  // A collection narrows the answer: the buildings in the box over B, the lawn and the pond.
  EXPECT_EQ(Joined(IdsOf(GetJson("/collections/label-building/items?bbox=85030,447005,85105,"
                                 "447010&bbox-crs=EPSG:28992"))),
            IdOf("B"));
}

TEST_F(ServeOgc, Ogr2ogrCopiesTheFootprintsInLonLat) {
  const std::string out = (*dir_ / "copy.geojson").string();
  const RunResult r =
      Gdal({"/usr/bin/ogr2ogr", "-f", "GeoJSON", out, "OAPIF:" + server_->url(), "features"});
  ASSERT_EQ(r.exit_code, 0) << r.error_output;
  std::ifstream in(out);
  const json copy = json::parse(in);
  ASSERT_EQ(copy["features"].size(), 4u);
  for (const json& f : copy["features"]) {
    const std::string source_id = f["properties"]["source_id"];
    // The footprint's corners in lon/lat, by PostGIS.
    const json want = json::parse(
        Q("SELECT ST_AsGeoJSON(ST_Transform(geom, 4326), 15) FROM geolift.features WHERE "
          "source_id = '" +
          source_id + "'"));
    const json& got_rings = f["geometry"]["type"] == "Polygon" ? f["geometry"]["coordinates"]
                                                               : f["geometry"]["coordinates"][0];
    const json& want_rings = want["coordinates"][0];
    ASSERT_EQ(got_rings.size(), want_rings.size()) << source_id;
    for (size_t ring = 0; ring < want_rings.size(); ++ring) {
      ASSERT_EQ(got_rings[ring].size(), want_rings[ring].size()) << source_id;
      for (size_t i = 0; i < want_rings[ring].size(); ++i) {
        // 1e-8 degrees: about a millimetre.
        EXPECT_NEAR(got_rings[ring][i][0].get<double>(), want_rings[ring][i][0].get<double>(), 1e-8)
            << source_id;
        EXPECT_NEAR(got_rings[ring][i][1].get<double>(), want_rings[ring][i][1].get<double>(), 1e-8)
            << source_id;
      }
    }
  }
}

TEST_F(ServeOgc, PagingWithLimitOneFollowsNextThroughEveryFeature) {
  for (const std::string& start :
       {std::string("/collections/features/items?limit=1"),
        std::string("/collections/features/items?limit=1&bbox-crs=EPSG:28992&bbox=84900,446900,"
                    "85200,447100")}) {
    std::vector<int64_t> seen;
    std::string url = Url(start);
    for (int page = 0; page < 10 && !url.empty(); ++page) {
      const HttpReply r = HttpGet(url);
      ASSERT_EQ(r.status, 200) << url << "\n" << r.body;
      EXPECT_EQ(r.Header("content-type"), "application/geo+json");
      const json body = json::parse(r.body);
      EXPECT_EQ(body["numberMatched"], 4);
      EXPECT_EQ(body["numberReturned"], 1);
      EXPECT_EQ(body["features"].size(), 1u);
      for (const json& f : body["features"]) seen.push_back(f["id"]);
      url.clear();
      for (const json& link : body["links"]) {
        if (link["rel"] == "next") url = link["href"];
      }
    }
    EXPECT_EQ(seen.size(), 4u) << start;
    EXPECT_EQ(Joined(seen), Q("SELECT string_agg(id::text, ' ' ORDER BY id) FROM geolift.features"))
        << start;
    EXPECT_EQ(std::set<int64_t>(seen.begin(), seen.end()).size(), seen.size()) << "repeats";
  }
  // Past the end: no features, still the count, and no next.
  const json past = GetJson(
      "/collections/features/items?offset=10&bbox-crs=EPSG:28992&bbox=84900,446900,85200,447100");
  EXPECT_EQ(past["numberMatched"], 4);
  EXPECT_EQ(past["numberReturned"], 0);
  for (const json& link : past["links"]) EXPECT_NE(link["rel"], "next");
}

TEST_F(ServeOgc, CrsParameterGivesTheStoredCoordinatesAndSaysSo) {
  const std::string pond = "/collections/layer-side_water/items";
  for (const std::string& crs : {std::string("EPSG:28992"), std::string(kRd)}) {
    const HttpReply r = HttpGet(Url(pond + "?crs=" + crs));
    ASSERT_EQ(r.status, 200) << r.body;
    EXPECT_EQ(r.Header("content-crs"), std::string("<") + kRd + ">");
    EXPECT_EQ(json::parse(r.body)["features"][0]["geometry"]["coordinates"],
              json::parse("[[[[85100.25, 447000.5], [85120, 447000.5], [85120, 447020], "
                          "[85100.25, 447020], [85100.25, 447000.5]]]]"));
  }
  // CRS84 (the default) is lon, lat; EPSG:4326 is lat, lon.
  const HttpReply lonlat = HttpGet(Url(pond));
  EXPECT_EQ(lonlat.Header("content-crs"), std::string("<") + kCrs84 + ">");
  const json lonlat_corner =
      json::parse(lonlat.body)["features"][0]["geometry"]["coordinates"][0][0][0];
  const json latlon_corner =
      GetJson(pond + "?crs=EPSG:4326")["features"][0]["geometry"]["coordinates"][0][0][0];
  const LonLatBox p = ToLonLat(*db_, 85100.25, 447000.5, 85100.25, 447000.5);
  EXPECT_NEAR(lonlat_corner[0].get<double>(), p.min_lon, 1e-9);
  EXPECT_NEAR(lonlat_corner[1].get<double>(), p.min_lat, 1e-9);
  EXPECT_NEAR(latlon_corner[0].get<double>(), p.min_lat, 1e-9);
  EXPECT_NEAR(latlon_corner[1].get<double>(), p.min_lon, 1e-9);
  // A bbox in EPSG:4326 is lat, lon too: the pond's box given so finds the pond.
  const LonLatBox b = ToLonLat(*db_, 85110, 447010, 85115, 447015);
  EXPECT_EQ(
      Joined(IdsOf(GetJson(fmt::format(
          "/collections/features/items?bbox-crs=EPSG:4326&bbox={:.17g},{:.17g},{:.17g},{:.17g}",
          b.min_lat, b.min_lon, b.max_lat, b.max_lon)))),
      IdOf("P"));
}

// ---- errors ------------------------------------------------------------------------------------

TEST_F(ServeOgc, BadRequestsAreProblemDetailsWithTheirStatus) {
  const std::vector<std::pair<std::string, int>> cases = {
      {"/collections/nope", 404},
      {"/collections/nope/items", 404},
      {"/collections/features/items/999999", 404},
      {"/collections/features/items/abc", 404},
      {"/collections/features/items?bbox=1,2,3", 400},
      {"/collections/features/items?bbox=1,2,3,4,5", 400},
      {"/collections/features/items?bbox=nan,0,1,1", 400},
      {"/collections/features/items?bbox=1,0,0,1", 400},
      {"/collections/features/items?bbox=0,1,1,0", 400},
      {"/collections/features/items?bbox=0,0,1,1,", 400},
      {"/collections/features/items?bbox=85000,447000,85020,447020", 400},  // RD, not lon/lat
      {"/collections/features/items?limit=-1", 400},
      {"/collections/features/items?limit=0", 400},
      {"/collections/features/items?limit=100000000", 400},
      {"/collections/features/items?offset=x", 400},
      {"/collections/features/items?crs=EPSG:3857", 400},
      {"/collections/features/items?crs=nonsense", 400},
      {"/collections/features/items?bbox=0,0,1,1&bbox-crs=EPSG:2000", 400},
      {"/collections/features/items?f=html", 400}};
  for (const auto& [path, status] : cases) {
    const HttpReply r = HttpGet(Url(path));
    EXPECT_EQ(r.status, status) << path << "\n" << r.body;
    EXPECT_EQ(r.Header("content-type"), "application/problem+json") << path;
    const json body = json::parse(r.body, nullptr, false);
    EXPECT_EQ(body.value("status", 0), status) << path << "\n" << r.body;
    EXPECT_FALSE(body.value("detail", "").empty()) << path;
  }
}

// ---- freshness -------------------------------------------------------------------------------

// Polls `path` for up to 10 s until `done` holds for its JSON; the last answer.
json PollJson(const ServeProcess& server, const std::string& path,
              const std::function<bool(const json&)>& done) {
  json body;
  for (int i = 0; i < 100; ++i) {
    const HttpReply r = HttpGet(server.url() + path);
    body = json::parse(r.body, nullptr, false);
    if (r.status == 200 && done(body)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return body;
}

TEST(ServeOgcFreshness, ANewIngestAndANewLiftShowWithoutARestart) {
  TempDir dir;
  TestDatabase db;
  testing::WriteLawnMap(dir / "map.geojson");
  RunOk(db, {"init", "--crs", "EPSG:28992"});
  RunOk(db, {"ingest", "gis", (dir / "map.geojson").string(), "--label-field", "class",
             "--height-field", "height_m", "--id-field", "id"});
  RunOk(db, {"lift"});
  ServeProcess server(db);
  const std::string a = db.Scalar("SELECT id FROM geolift.features WHERE source_id = 'A'");
  const std::string item = "/collections/features/items/" + a;
  ASSERT_EQ(PollJson(server, item, [](const json&) { return true; })["properties"]["height_m"], 10);
  EXPECT_EQ(
      PollJson(server, "/collections", [](const json&) { return true; })["collections"].size(),
      4u);  // features, layer-map, label-building, label-plants
  // A correction and a new lift: the cached feature is not served once the server has seen it.
  RunOk(db, {"lift", "set", a, "--height", "12"});
  RunOk(db, {"lift"});
  const json lifted =
      PollJson(server, item, [](const json& f) { return f["properties"]["height_m"] == 12; });
  EXPECT_EQ(lifted["properties"]["height_m"], 12) << lifted.dump();
  // A new layer: its collections appear, with its feature.
  std::ofstream(dir / "pond.geojson") << R"({"type": "FeatureCollection",
  "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}},
  "features": [{"type": "Feature", "properties": {"id": "P", "class": "water"},
   "geometry": {"type": "Polygon", "coordinates": [[[85100, 447000], [85120, 447000],
     [85120, 447020], [85100, 447020], [85100, 447000]]]}}]})";
  RunOk(db, {"ingest", "gis", (dir / "pond.geojson").string(), "--label-field", "class",
             "--id-field", "id"});
  const json items = PollJson(server, "/collections/layer-pond/items",
                              [](const json& page) { return page.value("numberMatched", 0) == 1; });
  EXPECT_EQ(items["numberMatched"], 1) << items.dump();
  EXPECT_EQ(PollJson(server, "/collections/label-water", [](const json&) { return true; })["id"],
            "label-water");
}

}  // namespace
}  // namespace geolift
