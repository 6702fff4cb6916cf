// geolift query region|image|feature|at|sql: questions asked of the model without writing SQL
// against the schema (or with it: `query sql`), printed as a table, JSON, GeoJSON or CSV. Every
// value from the command line reaches the server as a parameter; `query sql` runs the user's one
// statement in a READ ONLY transaction with a statement timeout.
#include <fmt/format.h>

#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli/context.h"
#include "core/bbox.h"
#include "core/error.h"

namespace geolift::cli {
namespace {

enum class Format { kTable, kJson, kGeojson, kCsv };

struct QueryOptions {
  Format format = Format::kTable;
  // region
  std::string bbox;
  std::string crs;
  std::string labels;
  bool images = false;
  double far_m = 200;
  // image, feature
  std::string image;
  int64_t feature = 0;
  // at
  double x = 0, y = 0;
  // sql
  std::string sql;
  double timeout_s = 30;
};

// The rows of a query, each an object in column order (PostGIS's to_json: numbers stay numbers,
// geometries become GeoJSON geometries).
struct Rows {
  std::vector<std::string> columns;
  std::vector<nlohmann::ordered_json> rows;
};

Rows FetchRows(sql::Connection& conn, const std::string& select,
               const std::vector<sql::Param>& params) {
  Rows out;
  sql::Result names = conn.ExecParams("SELECT * FROM (" + select + ") q LIMIT 0", params);
  for (int c = 0; c < names.Columns(); ++c) out.columns.emplace_back(names.ColumnName(c));
  sql::Result r = conn.ExecParams("SELECT to_json(q)::text FROM (" + select + ") q", params);
  for (int i = 0; i < r.Rows(); ++i)
    out.rows.push_back(nlohmann::ordered_json::parse(r.Text(i, 0)));
  return out;
}

// A GeoJSON FeatureCollection of the rows (the first geometry column is each feature's geometry,
// in the project CRS, named by the legacy `crs` member that GDAL and QGIS read).
nlohmann::ordered_json FetchGeojson(sql::Connection& conn, const std::string& select,
                                    const std::vector<sql::Param>& params) {
  nlohmann::ordered_json fc = {{"type", "FeatureCollection"},
                               {"features", nlohmann::ordered_json::array()}};
  sql::Result r = conn.ExecParams(
      "SELECT ST_AsGeoJSON(q.*, maxdecimaldigits => 9)::text FROM (" + select + ") q", params);
  for (int i = 0; i < r.Rows(); ++i)
    fc["features"].push_back(nlohmann::ordered_json::parse(r.Text(i, 0)));
  return fc;
}

std::string Cell(const nlohmann::ordered_json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) return v.get<std::string>();
  return v.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

// A table cell: a geometry as its type (a point with its coordinates), anything else as text.
std::string TableCell(const nlohmann::ordered_json& v) {
  if (v.is_object() && v.contains("type") && v.contains("coordinates")) {
    const auto& c = v["coordinates"];
    if (v["type"] == "Point" && c.is_array()) {
      std::string out = "POINT (";
      for (size_t i = 0; i < c.size(); ++i)
        out += fmt::format("{}{:.3f}", i ? " " : "", c[i].get<double>());
      return out + ")";
    }
    return v["type"].get<std::string>();
  }
  return Cell(v);
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

void PrintTable(const Rows& t) {
  std::vector<size_t> width;
  for (const auto& c : t.columns) width.push_back(c.size());
  std::vector<std::vector<std::string>> cells;
  for (const auto& row : t.rows) {
    auto& line = cells.emplace_back();
    for (size_t c = 0; c < t.columns.size(); ++c) {
      const auto it = row.find(t.columns[c]);
      line.push_back(it == row.end() ? "" : TableCell(*it));
      width[c] = std::max(width[c], std::min<size_t>(line.back().size(), 60));
    }
  }
  auto print_line = [&](const std::vector<std::string>& line) {
    for (size_t c = 0; c < line.size(); ++c) {
      std::string v = line[c];
      if (v.size() > 60) v = v.substr(0, 57) + "...";
      std::cout << (c ? "  " : "") << fmt::format("{:<{}}", v, width[c]);
    }
    std::cout << "\n";
  };
  print_line(t.columns);
  std::vector<std::string> rule;
  for (size_t w : width) rule.push_back(std::string(w, '-'));
  print_line(rule);
  for (const auto& line : cells) print_line(line);
  std::cout << fmt::format("({} row{})\n", t.rows.size(), t.rows.size() == 1 ? "" : "s");
}

void PrintCsv(const Rows& t) {
  for (size_t c = 0; c < t.columns.size(); ++c)
    std::cout << (c ? "," : "") << CsvField(t.columns[c]);
  std::cout << "\r\n";
  for (const auto& row : t.rows) {
    for (size_t c = 0; c < t.columns.size(); ++c) {
      const auto it = row.find(t.columns[c]);
      std::cout << (c ? "," : "") << CsvField(it == row.end() ? "" : Cell(*it));
    }
    std::cout << "\r\n";
  }
}

void Print(sql::Connection& conn, Format format, const std::string& select,
           const std::vector<sql::Param>& params) {
  if (format == Format::kGeojson) {
    std::cout << FetchGeojson(conn, select, params).dump(2) << "\n";
    return;
  }
  const Rows rows = FetchRows(conn, select, params);
  if (format == Format::kJson) {
    nlohmann::ordered_json array = nlohmann::ordered_json::array();
    for (const auto& r : rows.rows) array.push_back(r);
    std::cout << array.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  } else if (format == Format::kCsv) {
    PrintCsv(rows);
  } else {
    PrintTable(rows);
  }
}

// "EPSG:N" (or N) to the SRID N; empty: 0, the project's.
int SridOf(const std::string& crs) {
  if (crs.empty()) return 0;
  std::string digits = crs;
  if (digits.rfind("EPSG:", 0) == 0 || digits.rfind("epsg:", 0) == 0) digits = digits.substr(5);
  if (digits.empty() || digits.size() > 9 ||
      digits.find_first_not_of("0123456789") != std::string::npos)
    throw UsageError(fmt::format("--crs: expected EPSG:N, got '{}'", crs));
  return std::stoi(digits);
}

std::array<double, 4> ParseBboxOption(const std::string& text) {
  const BboxParse parsed = ParseBbox(text);
  if (!parsed.box) FailUsage("--bbox '{}': {}", text, parsed.error);
  return *parsed.box;
}

int RunRegion(const Context& ctx, const QueryOptions& o) {
  const auto b = ParseBboxOption(o.bbox);
  const int srid = SridOf(o.crs);
  if (!(o.far_m > 0) || !std::isfinite(o.far_m)) throw UsageError("--far-m must be positive");
  sql::Connection conn = ctx.Connect();
  std::vector<sql::Param> params = {sql::ToParam(b[0]), sql::ToParam(b[1]), sql::ToParam(b[2]),
                                    sql::ToParam(b[3]), sql::ToParam(srid)};
  const std::string region =
      "ST_MakeEnvelope($1::float8, $2::float8, $3::float8, $4::float8, $5::int)";
  if (o.images) {
    if (!o.labels.empty()) throw UsageError("--labels is for features; not with --images");
    params.push_back(sql::ToParam(o.far_m));
    Print(conn, o.format,
          "SELECT v.image, v.source, v.distance_m, p.center FROM geolift.images_viewing(" + region +
              ", $6::float8) v JOIN geolift.posed_images p ON p.name = v.image AND p.source = "
              "v.source ORDER BY v.distance_m, v.source, v.image",
          params);
  } else {
    params.push_back(o.labels.empty() ? sql::Param{} : sql::ToParam(o.labels));
    Print(conn, o.format,
          "SELECT f.feature_id, f.label, f.layer, f.source_id, n.geom FROM geolift.features_in(" +
              region +
              ", string_to_array($6::text, ',')) f JOIN geolift.features_named n USING "
              "(feature_id) ORDER BY f.feature_id",
          params);
  }
  return 0;
}

int RunImage(const Context& ctx, const QueryOptions& o) {
  sql::Connection conn = ctx.Connect();
  Print(conn, o.format,
        "SELECT p.name, p.source, p.model, p.width, p.height, p.center, ARRAY(SELECT v.feature_id "
        "FROM geolift.features_in_view(p.source || '/' || p.name, $2::float8) v) AS "
        "features_in_view, CASE WHEN EXISTS (SELECT 1 FROM geolift.current_visibility_runs r "
        "WHERE r.image_id = p.id) THEN ARRAY(SELECT s.feature_id FROM "
        "geolift.features_seen_by(p.source || '/' || p.name) s) END AS features_seen FROM "
        "geolift.posed_images p WHERE p.id = geolift.posed_image_id($1)",
        {sql::ToParam(o.image), sql::ToParam(o.far_m)});
  return 0;
}

int RunFeature(const Context& ctx, const QueryOptions& o) {
  sql::Connection conn = ctx.Connect();
  if (conn.Query("SELECT 1 FROM geolift.features WHERE id = $1", o.feature).Rows() == 0)
    Fail("no feature {}", o.feature);
  Print(conn, o.format,
        "SELECT n.feature_id, n.label, n.layer, n.source_id, n.height_m AS map_height_m, m.rule, "
        "m.height_source, m.base_height_m, m.roof_height_m, m.solid, ARRAY(SELECT v.source || '/' "
        "|| v.image FROM geolift.images_viewing(n.geom, $2::float8) v) AS images_viewing, n.geom "
        "FROM geolift.features_named n LEFT JOIN geolift.meshes m USING (feature_id) WHERE "
        "n.feature_id = $1",
        {sql::ToParam(o.feature), sql::ToParam(o.far_m)});
  return 0;
}

int RunAt(const Context& ctx, const QueryOptions& o) {
  if (!std::isfinite(o.x) || !std::isfinite(o.y)) throw UsageError("X and Y must be finite");
  sql::Connection conn = ctx.Connect();
  Print(conn, o.format, "SELECT * FROM geolift.surface_at($1::float8, $2::float8, $3::int)",
        {sql::ToParam(o.x), sql::ToParam(o.y), sql::ToParam(SridOf(o.crs))});
  return 0;
}

// The user's statement, without the semicolons and blanks at its end (it is run as a subquery):
// a query (SELECT, WITH, VALUES, TABLE). The READ ONLY transaction is what guarantees that nothing
// changes; this only says so in plain words first.
std::string OneStatement(std::string sql) {
  auto blank = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  while (!sql.empty() && (blank(sql.back()) || sql.back() == ';')) sql.pop_back();
  size_t at = 0;
  while (at < sql.size() && (blank(sql[at]) || sql[at] == '(')) ++at;
  std::string word;
  while (at < sql.size() && std::isalpha(static_cast<unsigned char>(sql[at])))
    word += static_cast<char>(std::toupper(static_cast<unsigned char>(sql[at++])));
  if (word.empty()) throw UsageError("query sql: the statement is empty");
  if (word != "SELECT" && word != "WITH" && word != "VALUES" && word != "TABLE")
    throw UsageError(fmt::format(
        "query sql runs queries (SELECT, WITH, VALUES, TABLE), never {}: it reads the database "
        "and changes nothing",
        word));
  return sql;
}

int RunSql(const Context& ctx, const QueryOptions& o) {
  if (!(o.timeout_s > 0) || o.timeout_s > 86400) throw UsageError("--timeout-s: 0 < T <= 86400");
  const std::string statement = OneStatement(o.sql);
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  conn.Exec("SET TRANSACTION READ ONLY");
  conn.Query("SELECT set_config('statement_timeout', $1, true)",
             std::to_string(static_cast<int64_t>(std::ceil(o.timeout_s * 1000))));
  try {
    Print(conn, o.format, statement, {});
  } catch (const Error& e) {
    Fail("query sql: {}", e.what());
  }
  return 0;
}

void AddFormat(CLI::App* c, QueryOptions& o) {
  c->add_option("--format", o.format,
                "table (default), json (an array of rows), geojson (a "
                "FeatureCollection: needs a geometry column), csv")
      ->transform(
          CLI::CheckedTransformer(std::map<std::string, Format>{{"table", Format::kTable},
                                                                {"json", Format::kJson},
                                                                {"geojson", Format::kGeojson},
                                                                {"csv", Format::kCsv}},
                                  CLI::ignore_case));
}

}  // namespace

void RegisterQueryCommands(CLI::App& app, Context& ctx) {
  CLI::App* q = app.add_subcommand("query",
                                   "Ask the model: what is in a region, what an image "
                                   "views, a feature, the surface at a point, SQL");
  q->require_subcommand(1);
  q->footer(
      "\nExamples:\n"
      "  geolift query region --bbox 85000,447000,85100,447100 --labels building\n"
      "  geolift query region --bbox 4.37,52.0,4.38,52.01 --crs EPSG:4326 --format geojson\n"
      "  geolift query region --bbox 85000,447000,85100,447100 --images\n"
      "  geolift query image img_0001.jpg --format json\n"
      "  geolift query feature 42\n"
      "  geolift query at 85010 447010\n"
      "  geolift query sql \"SELECT label, count(*) FROM geolift.features_named GROUP BY 1\" "
      "--format csv\n\n"
      "The SQL behind them is the schema's API (docs/schema.md: features_in, images_viewing,\n"
      "frustum, surface_at, the *_named views); `query sql` runs one statement READ ONLY.");

  auto o = std::make_shared<QueryOptions>();
  CLI::App* region = q->add_subcommand("region",
                                       "The features in a box (or with --images, the "
                                       "posed images whose view meets it)");
  region->add_option("--bbox", o->bbox, "MINX,MINY,MAXX,MAXY")->required();
  region->add_option("--crs", o->crs, "EPSG:N of the box (default: the project CRS)");
  region->add_option("--labels", o->labels, "Only features with these labels (L1,L2,...)");
  region->add_flag("--images", o->images,
                   "The posed images whose frustum meets the box, nearest first (no occlusion)");
  region->add_option("--far-m", o->far_m, "With --images: how far a camera sees (m)")
      ->capture_default_str();
  AddFormat(region, *o);
  region->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunRegion(ctx, *o); }; });

  CLI::App* image = q->add_subcommand(
      "image",
      "A posed image, the features in its view (its frustum to --far-m) and, once geolift index "
      "or context has run for the current model, those it sees (most pixels first)");
  image->add_option("NAME", o->image, "The image's name (SOURCE/NAME when several sources use it)")
      ->required();
  image->add_option("--far-m", o->far_m, "How far the camera sees (m)")->capture_default_str();
  AddFormat(image, *o);
  image->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunImage(ctx, *o); }; });

  CLI::App* feature = q->add_subcommand(
      "feature", "A feature: label, layer, how it was lifted, the images that view it");
  feature->add_option("ID", o->feature, "geolift's feature id (features.id)")->required();
  feature->add_option("--far-m", o->far_m, "How far a camera sees (m)")->capture_default_str();
  AddFormat(feature, *o);
  feature->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunFeature(ctx, *o); }; });

  CLI::App* at = q->add_subcommand("at",
                                   "The model's top surface at a map point: height, label, "
                                   "feature");
  at->add_option("X", o->x, "Easting (or longitude with --crs EPSG:4326)")->required();
  at->add_option("Y", o->y, "Northing (or latitude)")->required();
  at->add_option("--crs", o->crs, "EPSG:N of X and Y (default: the project CRS)");
  AddFormat(at, *o);
  at->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunAt(ctx, *o); }; });

  CLI::App* sql =
      q->add_subcommand("sql", "One SQL statement, read only, with a statement timeout");
  sql->add_option("STATEMENT", o->sql, "The statement (SELECT ...)")->required();
  sql->add_option("--timeout-s", o->timeout_s, "Cancel the statement after this many seconds")
      ->capture_default_str();
  AddFormat(sql, *o);
  sql->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunSql(ctx, *o); }; });
}

}  // namespace geolift::cli
