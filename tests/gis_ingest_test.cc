// Ingest of GIS layers against a real PostGIS server: the real Delft, TU Delft campus and DTCC
// data, synthetic layers with known answers, and the bad-input corpora.
#include <gdal_utils.h>
#include <gtest/gtest.h>
#include <ogrsf_frmts.h>

#include <cstring>
#include <fstream>
#include <limits>

#include "core/error.h"
#include "ingest/gis.h"
#include "sql/connection.h"
#include "tests/support/pg_test.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using ingest::GisIngestOptions;
using ingest::GisIngestReport;
using testing::SharedDataDir;
using testing::TempDir;
using testing::TestDatabase;

// What the CLI does: one transaction around the ingest.
GisIngestReport Ingest(const TestDatabase& db, GisIngestOptions options) {
  sql::Connection conn = db.Connect();
  sql::Transaction tx(conn);
  GisIngestReport report = ingest::IngestGis(conn, options);
  tx.Commit();
  return report;
}

GisIngestOptions Options(const fs::path& path) {
  GisIngestOptions o;
  o.path = path;
  return o;
}

// Ingest that must fail: returns the message and checks the database did not change.
std::string IngestMustFail(const TestDatabase& db, GisIngestOptions options) {
  const std::string before = db.Fingerprint();
  std::string message;
  try {
    Ingest(db, options);
    ADD_FAILURE() << "ingest of " << options.path << " succeeded";
  } catch (const Error& e) {
    message = e.what();
  }
  EXPECT_EQ(db.Fingerprint(), before) << "a failed ingest changed the database";
  return message;
}

void WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string GeoJson(const std::string& features, const std::string& crs = "EPSG::28992") {
  return R"({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:)" +
         crs + R"("}}, "features": [)" + features + "]}";
}

std::string Square(const std::string& props, double x0, double y0, double size) {
  return fmt::format(
      R"({{"type": "Feature", "properties": {4}, "geometry": {{"type": "Polygon", "coordinates": [[[{0}, {1}], [{2}, {1}], [{2}, {3}], [{0}, {3}], [{0}, {1}]]]}}}})",
      x0, y0, x0 + size, y0 + size, props);
}

const fs::path kDelft = "delft";

struct BgtLayer {
  const char* file;
  const char* layer;
  int features;
  const char* label;
};
// Counts from ../shared/data/README.md (whose "4 empty layers" are the 4 with 0 below;
// kunstwerkdeel holds one polygon, as ogrinfo shows); labels from the layer names through the
// synonyms.
const BgtLayer kBgt[] = {
    {"bgt_pand", "buildingpart", 160, "building"},
    {"bgt_wegdeel", "trafficarea", 151, "pavement"},
    {"bgt_begroeidterreindeel", "plantcover", 126, "plants"},
    {"bgt_onbegroeidterreindeel", "onbegroeidterreindeel", 81, "pavement"},
    {"bgt_waterdeel", "waterdeel", 3, "water"},
    {"bgt_overbruggingsdeel", "bridgeconstructionelement", 3, "pavement"},
    {"bgt_scheiding", "scheiding", 57, "unknown"},
    {"bgt_kunstwerkdeel", "kunstwerkdeel", 1, "unknown"},
    {"bgt_ondersteunendwaterdeel", "ondersteunendwaterdeel", 0, "water"},
    {"bgt_ondersteunendwegdeel", "auxiliarytrafficarea", 0, "pavement"},
    {"bgt_overigbouwwerk", "overigbouwwerk", 0, "building"},
    {"bgt_tunneldeel", "tunnelpart", 0, "unknown"},
};

void IngestAllBgt(const TestDatabase& db, const char* folder, const char* extension) {
  for (const BgtLayer& l : kBgt) {
    const fs::path path = SharedDataDir() / kDelft / folder / (std::string(l.file) + extension);
    const GisIngestReport r = Ingest(db, Options(path));
    ASSERT_EQ(r.layers.size(), 1u) << path;
    EXPECT_EQ(r.layers[0].layer, l.layer);
    EXPECT_EQ(r.layers[0].features, l.features) << path;
    if (l.features > 0) {
      EXPECT_EQ(r.layers[0].labels.size(), 1u);
      EXPECT_EQ(r.layers[0].labels.begin()->first, l.label) << path;
    }
    EXPECT_TRUE(r.layers[0].skipped.empty()) << path;
    EXPECT_EQ(r.project_crs, "EPSG:28992");
  }
}

TEST(GisIngest, EveryDelftBgtSqliteLayer) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/bgt_sqlite");
  TestDatabase db;
  IngestAllBgt(db, "bgt_sqlite", ".sqlite");
  EXPECT_EQ(db.Count("geolift.features"), 160 + 151 + 126 + 81 + 3 + 3 + 57 + 1);
  EXPECT_EQ(db.Count("geolift.layers"), 12);
  EXPECT_EQ(db.Scalar("SELECT crs FROM geolift.project"), "EPSG:28992");
  EXPECT_EQ(db.Scalar("SELECT Find_SRID('geolift', 'features', 'geom')"), "28992");
  // The origin is near the data (the area is ~300 m across, around x=84900, y=447500).
  EXPECT_EQ(db.Scalar("SELECT origin_x || ',' || origin_y FROM geolift.project"), "84900,447500");
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features WHERE NOT ST_IsValid(geom)"), 0);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features f JOIN geolift.labels l ON l.id = f.label_id "
                     "WHERE l.name = 'building'"),
            160);
  // Attributes survive as JSONB.
  EXPECT_EQ(
      db.Count("SELECT 1 FROM geolift.features WHERE attributes->>'class' = 'groenvoorziening'"),
      126);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features f JOIN geolift.layers l ON l.id = f.layer_id "
                     "WHERE l.name = 'bridgeconstructionelement' AND "
                     "attributes->>'relatievehoogteligging' = '1'"),
            3)
      << "the three bridge decks lie at relative height 1";
}

TEST(GisIngest, GeoPackageMatchesSqlite) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/bgt_gpkg");
  TestDatabase sqlite_db, gpkg_db;
  IngestAllBgt(sqlite_db, "bgt_sqlite", ".sqlite");
  IngestAllBgt(gpkg_db, "bgt_gpkg", ".gpkg");
  const std::string area = "SELECT round(sum(ST_Area(geom))::numeric, 3) FROM geolift.features";
  EXPECT_EQ(sqlite_db.Scalar(area), gpkg_db.Scalar(area));
  EXPECT_GT(std::stod(sqlite_db.Scalar(area)), 30000.0);
}

TEST(GisIngest, TuDelftCampusFootprints) {
  GEOLIFT_REQUIRE_SHARED_DATA("tudcampus/tudcampus.geojson");
  TestDatabase db;
  GisIngestOptions o = Options(SharedDataDir() / "tudcampus/tudcampus.geojson");
  o.label = "building";
  const GisIngestReport r = Ingest(db, o);
  ASSERT_EQ(r.layers.size(), 1u);
  EXPECT_EQ(r.layers[0].features, 1529);
  EXPECT_EQ(r.layers[0].labels.at("building"), 1529);
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features WHERE attributes ? 'oorspronkelijkbouwjaar'"),
            1529);
  // The null-geometry feature of domainBnd.geojson is counted and skipped, not an error.
  GisIngestOptions bnd = Options(SharedDataDir() / "tudcampus/domainBnd.geojson");
  bnd.label = "unknown";
  const GisIngestReport rb = Ingest(db, bnd);
  int64_t skipped = 0;
  for (const auto& [reason, n] : rb.layers[0].skipped) skipped += n;
  EXPECT_GE(skipped, 1);
}

TEST(GisIngest, DtccShapefileHeightsAndItsCrs) {
  GEOLIFT_REQUIRE_SHARED_DATA("dtcc_minimal/PropertyMap.shp");
  TestDatabase db;
  GisIngestOptions o = Options(SharedDataDir() / "dtcc_minimal/PropertyMap.shp");
  o.label = "building";
  o.height_field = "height";
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.layers[0].features, 3);
  EXPECT_EQ(r.project_crs, "EPSG:3857");
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features WHERE height_m > 0"), 3);
  EXPECT_EQ(db.Scalar("SELECT count(DISTINCT height_m) > 0 FROM geolift.features"), "t");
}

TEST(GisIngest, GeographicLayerPicksItsUtmZoneAndIsReprojected) {
  TempDir dir;
  // A 0.001 x 0.001 degree square in Delft (lon 4.37, lat 52.0): UTM zone 31N.
  WriteFile(dir / "park.geojson",
            GeoJson(Square(R"({"kind": "park"})", 4.37, 52.0, 0.001), "OGC:1.3:CRS84"));
  TestDatabase db;
  GisIngestOptions o = Options(dir / "park.geojson");
  o.label_field = "kind";
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.project_crs, "EPSG:32631");
  EXPECT_TRUE(r.layers[0].reprojected_from.has_value());
  EXPECT_EQ(r.layers[0].labels.at("plants"), 1);
  // 0.001 deg of latitude is ~111.25 m; of longitude at 52 deg ~68.6 m: area ~7,630 m^2.
  const double area = std::stod(db.Scalar("SELECT ST_Area(geom) FROM geolift.features"));
  EXPECT_NEAR(area, 111.25 * 68.6, 60.0);
  const double x = std::stod(db.Scalar("SELECT ST_XMin(geom) FROM geolift.features"));
  EXPECT_GT(x, 500000.0) << "easting of lon 4.37 in zone 31 (central meridian 3) is east of 500 km";
}

TEST(GisIngest, LayersInAnotherCrsAreReprojectedToTheProjectCrs) {
  TempDir dir;
  TestDatabase db;
  {
    sql::Connection conn = db.Connect();
    ingest::InitProject(conn, 28992);
  }
  WriteFile(dir / "wgs.geojson",
            GeoJson(Square(R"({"k": 1})", 4.37, 52.0, 0.001), "OGC:1.3:CRS84"));
  GisIngestOptions o = Options(dir / "wgs.geojson");
  o.label = "water";
  Ingest(db, o);
  // RD New of (4.37 E, 52.0 N), from `echo 4.37 52.0 | gdaltransform -s_srs EPSG:4326 -t_srs
  // EPSG:28992`.
  const std::string first = "ST_PointN(ST_ExteriorRing(ST_GeometryN(geom, 1)), 1)";
  EXPECT_NEAR(std::stod(db.Scalar("SELECT ST_X(" + first + ") FROM geolift.features")), 85148.222,
              0.01);
  EXPECT_NEAR(std::stod(db.Scalar("SELECT ST_Y(" + first + ") FROM geolift.features")), 446224.683,
              0.01);
  EXPECT_EQ(db.Scalar("SELECT ST_SRID(geom) FROM geolift.features"), "28992");
}

TEST(GisIngest, OtherGeometryTypesAreCountedAndSkipped) {
  TempDir dir;
  const std::string line =
      R"({"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}})";
  const std::string point =
      R"({"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [5, 5]}})";
  WriteFile(dir / "mixed.geojson",
            GeoJson(Square("{}", 100, 100, 10) + "," + line + "," + point + "," + point));
  TestDatabase db;
  GisIngestOptions o = Options(dir / "mixed.geojson");
  o.label = "pavement";
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.layers[0].features, 1);
  EXPECT_EQ(r.layers[0].skipped.at("Point"), 2);
  EXPECT_EQ(r.layers[0].skipped.at("Line String"), 1);
  EXPECT_EQ(db.Scalar("SELECT skipped_count FROM geolift.layers"), "3");
}

TEST(GisIngest, InvalidPolygonIsRepairedAndReported) {
  TempDir dir;
  // A bow tie: two triangles of area 25 each once repaired.
  const std::string bowtie =
      R"({"type": "Feature", "properties": {"name": "bow"}, "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [10, 10], [10, 0], [0, 10], [0, 0]]]}})";
  WriteFile(dir / "bad.geojson", GeoJson(bowtie + "," + Square(R"({"name": "ok"})", 20, 20, 5)));
  TestDatabase db;
  GisIngestOptions o = Options(dir / "bad.geojson");
  o.label = "plants";
  const GisIngestReport r = Ingest(db, o);
  ASSERT_EQ(r.layers[0].repaired_ids, std::vector<std::string>{"0"});
  EXPECT_EQ(
      db.Scalar("SELECT ST_Area(geom) FROM geolift.features WHERE attributes->>'name' = 'bow'"),
      "50");
  EXPECT_EQ(
      db.Scalar(
          "SELECT ST_NumGeometries(geom) FROM geolift.features WHERE attributes->>'name' = 'bow'"),
      "2");
  EXPECT_EQ(db.Scalar("SELECT repaired_count FROM geolift.layers"), "1");
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features WHERE NOT ST_IsValid(geom)"), 0);
}

// Writes a shapefile with OGR (no .prj unless `epsg` is given), one polygon per ring.
void WriteShapefile(const fs::path& path,
                    const std::vector<std::vector<std::pair<double, double>>>& rings,
                    std::optional<int> epsg) {
  GDALAllRegister();
  GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("ESRI Shapefile");
  GDALDataset* ds = driver->Create(path.c_str(), 0, 0, 0, GDT_Unknown, nullptr);
  ASSERT_NE(ds, nullptr);
  OGRSpatialReference srs;
  if (epsg) srs.importFromEPSG(*epsg);
  OGRLayer* layer =
      ds->CreateLayer(path.stem().c_str(), epsg ? &srs : nullptr, wkbPolygon, nullptr);
  OGRFieldDefn field("name", OFTString);
  layer->CreateField(&field);
  for (size_t i = 0; i < rings.size(); ++i) {
    OGRFeature* f = OGRFeature::CreateFeature(layer->GetLayerDefn());
    f->SetField("name", ("r" + std::to_string(i)).c_str());
    OGRPolygon poly;
    OGRLinearRing ring;
    for (auto [x, y] : rings[i]) ring.addPoint(x, y);
    poly.addRing(&ring);
    f->SetGeometry(&poly);
    ASSERT_EQ(layer->CreateFeature(f), OGRERR_NONE);
    OGRFeature::DestroyFeature(f);
  }
  GDALClose(ds);
}

TEST(GisIngest, NonFiniteCoordinatesFailTheRunAndNameTheFeature) {
  TempDir dir;
  // GDAL refuses to write NaN, so write a marker coordinate and patch its bytes into NaN /
  // infinity.
  const double marker = 12345.671875;
  for (const double bad :
       {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    WriteShapefile(dir / "nan.shp",
                   {{{0, 0}, {10, 0}, {10, 10}, {0, 0}}, {{0, 0}, {marker, 0}, {10, 10}, {0, 0}}},
                   28992);
    std::string bytes;
    {
      std::ifstream in(dir / "nan.shp", std::ios::binary);
      bytes.assign((std::istreambuf_iterator<char>(in)), {});
    }
    const std::string needle(reinterpret_cast<const char*>(&marker), 8);
    int patched = 0;
    for (size_t at = bytes.find(needle); at != std::string::npos; at = bytes.find(needle, at + 8)) {
      std::memcpy(bytes.data() + at, &bad, 8);
      ++patched;
    }
    ASSERT_GE(patched, 1);
    WriteFile(dir / "nan.shp", bytes);
    TestDatabase db;
    GisIngestOptions o = Options(dir / "nan.shp");
    o.label = "building";
    const std::string message = IngestMustFail(db, o);
    EXPECT_NE(message.find("nan.shp"), std::string::npos) << message;
    EXPECT_NE(message.find("feature 1"), std::string::npos) << message;
    EXPECT_NE(message.find("non-finite"), std::string::npos) << message;
  }
}

TEST(GisIngest, SourceWithoutCrsIsRefusedUnlessCrsGiven) {
  TempDir dir;
  WriteShapefile(dir / "nocrs.shp",
                 {{{85000, 447000}, {85010, 447000}, {85010, 447010}, {85000, 447000}}},
                 std::nullopt);
  TestDatabase db;
  GisIngestOptions o = Options(dir / "nocrs.shp");
  o.label = "building";
  const std::string message = IngestMustFail(db, o);
  EXPECT_NE(message.find("no CRS"), std::string::npos) << message;
  EXPECT_NE(message.find("--crs"), std::string::npos) << message;
  o.crs = "EPSG:28992";
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.layers[0].features, 1);
  EXPECT_EQ(r.project_crs, "EPSG:28992");
  EXPECT_EQ(db.Scalar("SELECT ST_Area(geom) FROM geolift.features"), "50");
}

TEST(GisIngest, SameContentIsRefusedAndReplaceSwapsAtomically) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/bgt_sqlite/bgt_waterdeel.sqlite");
  TestDatabase db;
  const fs::path water = SharedDataDir() / "delft/bgt_sqlite/bgt_waterdeel.sqlite";
  const GisIngestReport first = Ingest(db, Options(water));
  const std::string message = IngestMustFail(db, Options(water));
  EXPECT_NE(message.find("ingested before"), std::string::npos) << message;
  EXPECT_NE(message.find("--replace"), std::string::npos) << message;
  GisIngestOptions replace = Options(water);
  replace.replace = true;
  const GisIngestReport second = Ingest(db, replace);
  EXPECT_EQ(second.layers[0].replaced_layer_id, first.layers[0].layer_id);
  EXPECT_EQ(db.Count("geolift.layers"), 1);
  EXPECT_EQ(db.Count("geolift.features"), 3);
  EXPECT_EQ(db.Scalar("SELECT id FROM geolift.layers"), std::to_string(second.layers[0].layer_id));
}

TEST(GisIngest, ChangedFileAtTheSamePathNeedsReplace) {
  TempDir dir;
  TestDatabase db;
  WriteFile(dir / "a.geojson", GeoJson(Square("{}", 0, 0, 10)));
  GisIngestOptions o = Options(dir / "a.geojson");
  o.label = "building";
  Ingest(db, o);
  WriteFile(dir / "a.geojson", GeoJson(Square("{}", 0, 0, 10) + "," + Square("{}", 20, 0, 10)));
  const std::string message = IngestMustFail(db, o);
  EXPECT_NE(message.find("other content"), std::string::npos) << message;
  o.replace = true;
  Ingest(db, o);
  EXPECT_EQ(db.Count("geolift.features"), 2);
}

TEST(GisIngest, LabelFieldThroughSynonymsCountsUnmappedValues) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/bgt_sqlite/bgt_onbegroeidterreindeel.sqlite");
  TestDatabase db;
  GisIngestOptions o =
      Options(SharedDataDir() / "delft/bgt_sqlite/bgt_onbegroeidterreindeel.sqlite");
  o.label_field = "bgt_fysiekvoorkomen";
  const GisIngestReport r = Ingest(db, o);
  // erf (42), gesloten verharding (14), open verharding (21) are pavement; onverhard (4) maps to
  // nothing and is counted.
  EXPECT_EQ(r.layers[0].labels.at("pavement"), 42 + 14 + 21);
  EXPECT_EQ(r.layers[0].labels.at("unknown"), 4);
  EXPECT_EQ(r.layers[0].unmapped_values.at("onverhard"), 4);
  EXPECT_EQ(db.Scalar("SELECT unmapped_count FROM geolift.layers"), "4");
  EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features WHERE source_label = 'onverhard'"), 4);
}

TEST(GisIngest, LabelMapAddsLabelsAndMapsExplicitly) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/bgt_sqlite/bgt_onbegroeidterreindeel.sqlite");
  TempDir dir;
  WriteFile(dir / "labels.yaml",
            "field: bgt_fysiekvoorkomen\n"
            "labels:\n  dirt: [139, 90, 43]\n"
            "map:\n  Onverhard: dirt\n  erf: plants\n");
  TestDatabase db;
  GisIngestOptions o =
      Options(SharedDataDir() / "delft/bgt_sqlite/bgt_onbegroeidterreindeel.sqlite");
  o.label_map = dir / "labels.yaml";
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.layers[0].labels.at("dirt"), 4);
  EXPECT_EQ(r.layers[0].labels.at("plants"), 42) << "the map wins over the synonyms";
  EXPECT_EQ(r.layers[0].labels.at("pavement"), 35)
      << "values the map lacks fall back on the synonyms";
  EXPECT_EQ(db.Scalar("SELECT id || ':' || color_r || ',' || color_g || ',' || color_b FROM "
                      "geolift.labels WHERE name = 'dirt'"),
            "16:139,90,43");
}

TEST(GisIngest, BadLabelMapsAreRefusedWithTheLine) {
  TempDir dir;
  WriteFile(dir / "a.geojson", GeoJson(Square(R"({"c": "x"})", 0, 0, 10)));
  TestDatabase db;
  struct Case {
    const char* yaml;
    const char* expect;
  } cases[] = {
      {"map:\n  x: plants\ncolour: red\n", "unknown key 'colour'"},
      {"x: Not A Label!\n", "not a valid label name"},
      {"map: [1, 2]\n", "mapping"},
      {"a: [unclosed\n", "not valid YAML"},
      {"", "empty"},
  };
  for (const Case& c : cases) {
    WriteFile(dir / "m.yaml", c.yaml);
    GisIngestOptions o = Options(dir / "a.geojson");
    o.label_field = "c";
    o.label_map = dir / "m.yaml";
    const std::string message = IngestMustFail(db, o);
    EXPECT_NE(message.find(c.expect), std::string::npos) << c.yaml << " -> " << message;
    EXPECT_NE(message.find("m.yaml"), std::string::npos) << message;
  }
}

TEST(GisIngest, MissingLabelFieldListsTheFields) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/bgt_sqlite/bgt_waterdeel.sqlite");
  TestDatabase db;
  GisIngestOptions o = Options(SharedDataDir() / "delft/bgt_sqlite/bgt_waterdeel.sqlite");
  o.label_field = "no_such_field";
  const std::string message = IngestMustFail(db, o);
  EXPECT_NE(message.find("no field 'no_such_field'"), std::string::npos) << message;
  EXPECT_NE(message.find("gml_id"), std::string::npos) << message;
}

TEST(GisIngest, UnknownFixedLabelIsRefused) {
  TempDir dir;
  WriteFile(dir / "a.geojson", GeoJson(Square("{}", 0, 0, 10)));
  TestDatabase db;
  GisIngestOptions o = Options(dir / "a.geojson");
  o.label = "bridge";
  const std::string message = IngestMustFail(db, o);
  EXPECT_NE(message.find("'bridge' is not in the label set"), std::string::npos) << message;
}

// Converts a vector file with GDAL's own translator (what `ogr2ogr -f FORMAT OUT IN` does).
void Translate(const fs::path& in, const fs::path& out, const char* format,
               const char* layer_name) {
  GDALAllRegister();
  GDALDatasetH src = GDALOpenEx(in.c_str(), GDAL_OF_VECTOR, nullptr, nullptr, nullptr);
  ASSERT_NE(src, nullptr);
  const char* args[] = {"-f", format, "-nln", layer_name, nullptr};
  GDALVectorTranslateOptions* options =
      GDALVectorTranslateOptionsNew(const_cast<char**>(args), nullptr);
  const bool append = fs::exists(out);
  GDALDatasetH dst = GDALVectorTranslate(
      append ? nullptr : out.c_str(),
      append ? GDALOpenEx(out.c_str(), GDAL_OF_VECTOR | GDAL_OF_UPDATE, nullptr, nullptr, nullptr)
             : nullptr,
      1, &src, options, nullptr);
  ASSERT_NE(dst, nullptr);
  GDALClose(dst);
  GDALVectorTranslateOptionsFree(options);
  GDALClose(src);
}

TEST(GisIngest, FlatGeobufAndMultiLayerGeoPackageWithLayerSelection) {
  TempDir dir;
  WriteFile(dir / "a.geojson", GeoJson(Square(R"({"kind": "lawn"})", 0, 0, 10) + "," +
                                       Square(R"({"kind": "road"})", 10, 0, 10)));
  WriteFile(dir / "b.geojson", GeoJson(Square(R"({"kind": "pond"})", 0, 20, 5)));
  Translate(dir / "a.geojson", dir / "a.fgb", "FlatGeobuf", "a");
  Translate(dir / "a.geojson", dir / "two.gpkg", "GPKG", "ground");
  Translate(dir / "b.geojson", dir / "two.gpkg", "GPKG", "water_bodies");
  TestDatabase db;
  GisIngestOptions fgb = Options(dir / "a.fgb");
  fgb.label_field = "kind";
  const GisIngestReport r = Ingest(db, fgb);
  EXPECT_EQ(r.layers[0].labels.at("plants"), 1);
  EXPECT_EQ(r.layers[0].labels.at("pavement"), 1);
  GisIngestOptions one = Options(dir / "two.gpkg");
  one.layers = {"water_bodies"};
  one.label_field = "kind";
  const GisIngestReport w = Ingest(db, one);
  ASSERT_EQ(w.layers.size(), 1u);
  EXPECT_EQ(w.layers[0].labels.at("water"), 1);
  GisIngestOptions missing = Options(dir / "two.gpkg");
  missing.layers = {"nope"};
  const std::string message = IngestMustFail(db, missing);
  EXPECT_NE(message.find("no layer 'nope'"), std::string::npos) << message;
  EXPECT_NE(message.find("ground"), std::string::npos)
      << "the message lists the layers: " << message;
  GisIngestOptions all = Options(dir / "two.gpkg");
  all.label_field = "kind";
  all.replace = true;
  const GisIngestReport both = Ingest(db, all);
  EXPECT_EQ(both.layers.size(), 2u);
  EXPECT_EQ(db.Count("geolift.layers"), 3) << "fgb + the gpkg's two layers (water_bodies replaced)";
}

// ---------------------------------------------------------------------------------------------------
// The bad-input corpora in ../shared/data/bad_inputs.

TEST(GisBadInputs, MissingShxIsAClearError) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/pyshp/tests/shapefiles/latin1.shp");
  TestDatabase db;
  GisIngestOptions o = Options(SharedDataDir() / "bad_inputs/pyshp/tests/shapefiles/latin1.shp");
  o.label = "building";
  const std::string message = IngestMustFail(db, o);
  EXPECT_NE(message.find("latin1.shp"), std::string::npos) << message;
  EXPECT_NE(message.find(".shx"), std::string::npos) << message;
}

TEST(GisBadInputs, TruncatedShapefileFailsWithoutPartialRows) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/pyshp/tests/shapefiles/blockgroups.shp");
  TempDir dir;
  const fs::path src = SharedDataDir() / "bad_inputs/pyshp/tests/shapefiles";
  for (const char* ext : {".shp", ".shx", ".dbf"})
    fs::copy_file(src / (std::string("blockgroups") + ext), dir / (std::string("cut") + ext));
  // Cut the .shp in the middle of the records.
  fs::resize_file(dir / "cut.shp", fs::file_size(dir / "cut.shp") / 2);
  TestDatabase db;
  GisIngestOptions o = Options(dir / "cut.shp");
  o.label = "building";
  o.crs = "EPSG:4269";
  const std::string message = IngestMustFail(db, o);
  EXPECT_NE(message.find("cut.shp"), std::string::npos) << message;
}

TEST(GisBadInputs, CorruptShapefilesNeverCrash) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/pyshp/tests/shapefiles/corrupt_too_long.shp");
  TempDir dir;
  TestDatabase db;
  const fs::path src = SharedDataDir() / "bad_inputs/pyshp/tests/shapefiles";
  // A dbf that claims more records than it holds: refused or read, never a crash or partial rows.
  GisIngestOptions o = Options(src / "corrupt_too_long.shp");
  o.label = "pavement";
  o.crs = "EPSG:4326";
  const std::string before = db.Fingerprint();
  try {
    const GisIngestReport r = Ingest(db, o);
    EXPECT_EQ(r.layers[0].features, 0) << "its 10 records are line strings";
    EXPECT_EQ(r.layers[0].skipped.at("Line String"), 10);
  } catch (const Error& e) {
    EXPECT_EQ(db.Fingerprint(), before) << e.what();
  }
  // Random bytes after a valid header, at several lengths.
  const fs::path good = src / "blockgroups.shp";
  std::ifstream in(good, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  for (size_t cut : {size_t(100), size_t(1000), bytes.size() / 3}) {
    std::string damaged = bytes;
    for (size_t i = cut; i < damaged.size(); i += 7) damaged[i] = static_cast<char>(i * 131);
    WriteFile(dir / "damaged.shp", damaged);
    fs::copy_file(src / "blockgroups.shx", dir / "damaged.shx",
                  fs::copy_options::overwrite_existing);
    fs::copy_file(src / "blockgroups.dbf", dir / "damaged.dbf",
                  fs::copy_options::overwrite_existing);
    GisIngestOptions d = Options(dir / "damaged.shp");
    d.label = "building";
    d.crs = "EPSG:4269";
    d.replace = true;
    const std::string fp = db.Fingerprint();
    try {
      Ingest(db, d);
    } catch (const Error& e) {
      EXPECT_EQ(db.Fingerprint(), fp) << e.what();
    }
  }
}

TEST(GisBadInputs, Latin1AttributesAreDecoded) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/mbostock_shapefile/test/latin1-property.shp");
  // The corpus shapefile holds a point; make a polygon layer with the same .dbf and .cpg/.prj.
  TempDir dir;
  const fs::path src = SharedDataDir() / "bad_inputs/mbostock_shapefile/test";
  WriteShapefile(dir / "latin1-property.shp", {{{0, 0}, {1, 0}, {1, 1}, {0, 0}}}, 4326);
  fs::copy_file(src / "latin1-property.dbf", dir / "latin1-property.dbf",
                fs::copy_options::overwrite_existing);
  fs::remove(dir / "latin1-property.cpg");
  if (fs::exists(src / "latin1-property.cpg"))
    fs::copy_file(src / "latin1-property.cpg", dir / "latin1-property.cpg");
  TestDatabase db;
  GisIngestOptions o = Options(dir / "latin1-property.shp");
  o.label = "building";
  Ingest(db, o);
  // The expected value from the corpus's own latin1-property.json.
  EXPECT_EQ(db.Scalar("SELECT attributes->>'name' FROM geolift.features"), "México");
}

TEST(GisBadInputs, DuplicateIds) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/duplicate_ids/by_14.shp");
  TestDatabase db;
  const fs::path path = SharedDataDir() / "bad_inputs/duplicate_ids/by_14.shp";
  GisIngestOptions o = Options(path);
  o.label = "building";
  o.id_field = "OBJEKT_ID";
  const std::string message = IngestMustFail(db, o);
  EXPECT_NE(message.find("occurs twice"), std::string::npos) << message;
  EXPECT_NE(message.find("by_14"), std::string::npos) << message;
  // Without --id-field the feature ids are unique and all 169 footprints go in, reprojected from
  // SWEREF99 TM (whose own EPSG:3006 becomes the project CRS).
  o.id_field.reset();
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.layers[0].features, 169);
  EXPECT_EQ(r.project_crs, "EPSG:3006");
}

TEST(GisBadInputs, EmptyLayerIsRecordedWithNoFeatures) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/mbostock_shapefile/test/empty.shp");
  TestDatabase db;
  GisIngestOptions o = Options(SharedDataDir() / "bad_inputs/mbostock_shapefile/test/empty.shp");
  o.label = "building";
  o.crs = "EPSG:4326";
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.layers[0].features, 0);
  EXPECT_EQ(db.Count("geolift.layers"), 1);
  EXPECT_EQ(db.Count("geolift.features"), 0);
}

TEST(GisBadInputs, FileThatIsNotWhatItsExtensionSays) {
  TempDir dir;
  WriteFile(dir / "fake.geojson", std::string("\x89PNG\r\n\x1a\n garbage \x01\x02", 20));
  WriteFile(dir / "fake.gpkg", "this is plain text, not SQLite");
  WriteFile(dir / "fake.shp", "not a shapefile at all");
  TestDatabase db;
  for (const char* name : {"fake.geojson", "fake.gpkg", "fake.shp"}) {
    GisIngestOptions o = Options(dir / name);
    o.label = "building";
    const std::string message = IngestMustFail(db, o);
    EXPECT_NE(message.find(name), std::string::npos) << message;
    EXPECT_NE(message.find("not a vector dataset"), std::string::npos) << message;
  }
}

TEST(GisBadInputs, NonPolygonCorporaIngestNothingButSayWhy) {
  GEOLIFT_REQUIRE_SHARED_DATA("bad_inputs/mbostock_shapefile/test/points.shp");
  TestDatabase db;
  for (const char* name : {"points.shp", "polylines.shp", "multipoints.shp", "null.shp"}) {
    GisIngestOptions o = Options(SharedDataDir() / "bad_inputs/mbostock_shapefile/test" / name);
    o.label = "building";
    o.crs = "EPSG:4326";
    const GisIngestReport r = Ingest(db, o);
    EXPECT_EQ(r.layers[0].features, 0) << name;
    EXPECT_FALSE(r.layers[0].skipped.empty()) << name;
  }
  GisIngestOptions o = Options(SharedDataDir() / "bad_inputs/mbostock_shapefile/test/polygons.shp");
  o.label = "building";
  const GisIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.layers[0].features, 3);
}

}  // namespace
}  // namespace geolift
