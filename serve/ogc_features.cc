#include "serve/ogc_features.h"

#include <ogr_spatialref.h>
#include <time.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <shared_mutex>
#include <unordered_map>

#include "serve/request_values.h"
#include "serve/server.h"
#include "sql/prepared.h"

// After Eigen: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace geolift::serve {
namespace {

using nlohmann::json;

constexpr const char* kCrs84 = "http://www.opengis.net/def/crs/OGC/1.3/CRS84";
constexpr const char* kEpsgUri = "http://www.opengis.net/def/crs/EPSG/0/";
constexpr const char* kJson = "application/json";
constexpr const char* kGeoJson = "application/geo+json";
// The largest offset: offset + limit stays a 32-bit array index in the page query.
constexpr int64_t kMaxOffset = 1'000'000'000;
// How long a collection list is used before the database's ingest state is looked at again.
constexpr auto kCatalogueCheckEvery = std::chrono::seconds(1);

std::string EpsgUri(int code) { return kEpsgUri + std::to_string(code); }

// ---- CRSs -------------------------------------------------------------------------------------

// A CRS the API offers: its URI, its PostGIS SRID, and its axis order.
struct ApiCrs {
  std::string uri;
  int srid = 0;
  // The CRS's first axis is latitude or northing (EPSG:4326 is lat, lon); PostGIS keeps x first.
  bool y_first = false;
  bool geographic = false;  // degrees
};

// Whether EPSG defines the CRS with latitude/northing first (GDAL knows the EPSG database).
ApiCrs EpsgCrs(int code) {
  ApiCrs crs{EpsgUri(code), code, false, false};
  OGRSpatialReference srs;
  if (srs.importFromEPSG(code) == OGRERR_NONE) {
    crs.y_first = srs.EPSGTreatsAsLatLong() || srs.EPSGTreatsAsNorthingEasting();
    crs.geographic = srs.IsGeographic();
  }
  return crs;
}

// The URI of a CRS as a client may name it: the URI, a CURIE (EPSG:N, OGC:CRS84), a safe CURIE
// ([EPSG:N]) or a URN (urn:ogc:def:crs:EPSG::N). HttpError 400 naming `param` otherwise.
std::string CrsUri(std::string text, const char* param) {
  const std::string given = text.substr(0, 128);
  if (text.size() > 2 && text.front() == '[' && text.back() == ']')
    text = text.substr(1, text.size() - 2);
  if (text.rfind("https://", 0) == 0) text = "http://" + text.substr(8);
  for (const char* crs84 : {kCrs84, "OGC:CRS84", "CRS84", "urn:ogc:def:crs:OGC:1.3:CRS84",
                            "urn:ogc:def:crs:OGC::CRS84"}) {
    if (text == crs84) return kCrs84;
  }
  for (const char* prefix : {kEpsgUri, "EPSG:", "epsg:", "urn:ogc:def:crs:EPSG::"}) {
    const std::string p = prefix;
    if (text.rfind(p, 0) == 0 && text.size() > p.size()) {
      return EpsgUri(static_cast<int>(ParseCount(text.substr(p.size()), param, 999999999)));
    }
  }
  FailBadRequest("{}={}: name a CRS by its URI, e.g. {} or {}", param, given, kCrs84,
                 EpsgUri(4326));
}

// ---- the collections --------------------------------------------------------------------------

enum class Members { kAll = 0, kLayer = 1, kLabel = 2 };

struct Collection {
  std::string id;
  std::string title;
  std::string description;
  Members members = Members::kAll;
  int64_t key = 0;  // layers.id or labels.id
  int64_t count = 0;
  std::optional<std::array<double, 4>> bbox_crs84;    // lon, lat
  std::optional<std::array<double, 4>> bbox_storage;  // project CRS
};

// A feature as GeoJSON text in one of the API's CRSs, with what decides its collections.
struct CachedFeature {
  int64_t layer_id = 0;
  int64_t label_id = 0;
  std::string json;
};

// The features' GeoJSON as the database made it, kept so that a page of items asks the database
// only which ids it holds. At most kBytes: when full, it starts again empty.
class FeatureCache {
 public:
  static constexpr size_t kBytes = size_t{64} << 20;

  std::shared_ptr<const CachedFeature> Find(int64_t id, size_t crs) const {
    std::shared_lock lock(mutex_);
    const auto it = map_.find(Key(id, crs));
    return it == map_.end() ? nullptr : it->second;
  }
  void Put(int64_t id, size_t crs, std::shared_ptr<const CachedFeature> feature) {
    const size_t size = feature->json.size() + 64;
    if (size > kBytes / 16)
      return;  // a giant is fetched each time rather than crowding out the rest
    std::unique_lock lock(mutex_);
    if (bytes_ + size > kBytes) {
      map_.clear();
      bytes_ = 0;
    }
    if (map_.emplace(Key(id, crs), std::move(feature)).second) bytes_ += size;
  }

 private:
  static uint64_t Key(int64_t id, size_t crs) { return static_cast<uint64_t>(id) * 8 + crs; }
  mutable std::shared_mutex mutex_;
  std::unordered_map<uint64_t, std::shared_ptr<const CachedFeature>> map_;
  size_t bytes_ = 0;
};

// What the collection routes answer from, built once per ingest state.
struct Catalogue {
  std::string state;        // the database's ingest state it was built for
  int project_srid = 0;     // 0: no project yet (nothing ingested)
  std::vector<ApiCrs> crs;  // CRS84 first, then the project's, then EPSG:4326
  std::vector<Collection> collections;
  // Where every feature lies in lon/lat, with a margin: geographic bboxes are clipped to it.
  std::optional<std::array<double, 4>> lonlat_bounds;
  mutable FeatureCache features;  // of this state only: a new lift or ingest starts a new one

  const Collection& Get(const std::string& id) const {
    for (const Collection& c : collections) {
      if (c.id == id) return c;
    }
    FailNotFound("no collection '{}': GET /collections lists them", id.substr(0, 128));
  }
  // The index in `crs` of the CRS a parameter names.
  size_t Crs(const std::string& text, const char* param) const {
    const std::string uri = CrsUri(text, param);
    for (size_t i = 0; i < crs.size(); ++i) {
      if (crs[i].uri == uri) return i;
    }
    std::string known;
    for (const ApiCrs& c : crs) known += (known.empty() ? "" : ", ") + c.uri;
    FailBadRequest("{}={}: not a CRS this server offers ({})", param, text.substr(0, 128), known);
  }
  json CrsList() const {
    json list = json::array();
    for (const ApiCrs& c : crs) list.push_back(c.uri);
    return list;
  }
  std::string StorageCrs() const { return project_srid ? EpsgUri(project_srid) : kCrs84; }
};

// Cheap to ask (primary keys and tiny tables): changes with every ingest, layer removal, new
// project CRS and lift (which changes the features' heights).
const char* kStateSql =
    "SELECT concat_ws(',', (SELECT max(id) FROM features), (SELECT max(id) FROM layers), "
    "(SELECT count(*) FROM layers), (SELECT sum(feature_count) FROM layers), "
    "(SELECT srid FROM project WHERE id = 1), (SELECT count(*) FROM labels), "
    "(SELECT max(id) FROM lift_runs))";

// One row per collection: all, each layer (empty ones too), each label with features; counted
// and bounded in one pass (grouping sets). The CRS84 box is the extent of the storage box's
// outline, densified so that its curved sides in lon/lat are covered.
const char* kCollectionsSql = R"(
WITH s AS (
  SELECT layer_id, label_id, GROUPING(layer_id, label_id) AS g, count(*) AS n,
         ST_Extent(geom) AS e
  FROM features GROUP BY GROUPING SETS ((layer_id), (label_id), ())),
b AS (
  SELECT s.*, Box2D(ST_Transform(ST_Segmentize(ST_SetSRID(e::geometry, $1::integer),
           greatest(ST_XMax(e) - ST_XMin(e), ST_YMax(e) - ST_YMin(e), 1e-3) / 32), 4326)) AS w
  FROM s)
SELECT g, coalesce(b.layer_id, b.label_id, 0), coalesce(y.name, l.name, ''), n,
       ST_XMin(e), ST_YMin(e), ST_XMax(e), ST_YMax(e), ST_XMin(w), ST_YMin(w), ST_XMax(w),
       ST_YMax(w)
FROM b
LEFT JOIN layers y ON g = 1 AND y.id = b.layer_id
LEFT JOIN labels l ON g = 2 AND l.id = b.label_id
UNION ALL
SELECT 1, y.id, y.name, 0, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL FROM layers y
WHERE NOT EXISTS (SELECT 1 FROM features f WHERE f.layer_id = y.id)
ORDER BY 1 DESC, 2)";

// [A-Za-z0-9_-] only, and never empty.
std::string Sanitised(const std::string& name) {
  std::string out;
  for (const unsigned char c : name.substr(0, 64))
    out += std::isalnum(c) || c == '_' || c == '-' ? static_cast<char>(c) : '_';
  return out.empty() ? "unnamed" : out;
}

std::string UniqueId(const std::string& wanted, std::set<std::string>& taken) {
  std::string id = wanted;
  for (int n = 2; taken.count(id); ++n) id = wanted + "-" + std::to_string(n);
  taken.insert(id);
  return id;
}

std::optional<std::array<double, 4>> BoxAt(const sql::Result& r, int row, int col) {
  if (r.IsNull(row, col)) return std::nullopt;
  return std::array<double, 4>{r.Double(row, col), r.Double(row, col + 1), r.Double(row, col + 2),
                               r.Double(row, col + 3)};
}

Collection CollectionOf(const sql::Result& r, int i, std::set<std::string>& taken) {
  Collection c;
  const int64_t g = r.Int(i, 0);
  const std::string name(r.Text(i, 2));
  c.key = r.Int(i, 1);
  c.count = r.Int(i, 3);
  c.bbox_storage = BoxAt(r, i, 4);
  c.bbox_crs84 = BoxAt(r, i, 8);
  if (g == 1) {
    c.members = Members::kLayer;
    c.id = UniqueId("layer-" + Sanitised(name), taken);
    c.title = "Layer " + name;
    c.description = "The features ingested from the layer '" + name + "'";
  } else if (g == 2) {
    c.members = Members::kLabel;
    c.id = UniqueId("label-" + Sanitised(name), taken);
    c.title = "Label " + name;
    c.description = "The features labelled '" + name + "'";
  } else {
    c.id = UniqueId("features", taken);
    c.title = "All features";
    c.description = "Every feature of the project: footprints with their labels and heights";
  }
  return c;
}

std::shared_ptr<const Catalogue> LoadCatalogue(sql::Connection& conn, const std::string& state) {
  auto cat = std::make_shared<Catalogue>();
  cat->state = state;
  const auto project = conn.Exec("SELECT srid FROM project WHERE id = 1");
  cat->project_srid = project.Rows() ? static_cast<int>(project.Int(0, 0)) : 0;
  cat->crs.push_back({kCrs84, 4326, false, true});
  if (cat->project_srid != 0 && cat->project_srid != 4326)
    cat->crs.push_back(EpsgCrs(cat->project_srid));
  cat->crs.push_back(EpsgCrs(4326));
  const auto r = conn.Query(kCollectionsSql, cat->project_srid);
  std::set<std::string> taken;
  // The rows come all (3), labels (2), layers (1); listed all, layers, labels.
  for (int g : {3, 1, 2}) {
    for (int i = 0; i < r.Rows(); ++i) {
      if (r.Int(i, 0) == g) cat->collections.push_back(CollectionOf(r, i, taken));
    }
  }
  if (const auto& all = cat->collections.front().bbox_crs84) {
    const double margin = std::max({0.01, (*all)[2] - (*all)[0], (*all)[3] - (*all)[1]}) * 0.1;
    cat->lonlat_bounds = {std::max(-180.0, (*all)[0] - margin), std::max(-90.0, (*all)[1] - margin),
                          std::min(180.0, (*all)[2] + margin), std::min(90.0, (*all)[3] + margin)};
  }
  return cat;
}

// ---- items ------------------------------------------------------------------------------------

// The GeoJSON Feature of a row of `features f` (with l, y and m joined): $1 output SRID, $2 swap
// x and y, $3 decimals.
const char* kFeatureJson = R"(json_build_object(
  'type', 'Feature', 'id', f.id,
  'geometry', ST_AsGeoJSON(CASE WHEN $2::boolean THEN ST_FlipCoordinates(ST_Transform(f.geom,
    $1::integer)) ELSE ST_Transform(f.geom, $1::integer) END, $3::integer, 0)::json,
  'properties', json_build_object(
    'label', l.name, 'layer', y.name, 'source_id', f.source_id, 'source_label', f.source_label,
    'height_m', coalesce(m.roof_height_m - m.base_height_m, f.height_m),
    'source_height_m', f.height_m, 'roof_height_m', m.roof_height_m,
    'base_height_m', m.base_height_m, 'rule', m.rule, 'height_source', m.height_source,
    'attributes', f.attributes))::text)";
// The features of the ids $4 (a bigint[]), with their layer and label.
const std::string kFeaturesSql =
    std::string("SELECT f.id, f.layer_id, f.label_id, ") + kFeatureJson +
    " FROM features f JOIN labels l ON l.id = f.label_id JOIN layers y ON y.id = f.layer_id"
    " LEFT JOIN meshes m ON m.feature_id = f.id WHERE f.id = ANY($4::bigint[])";

// Which features a collection holds: $1 the layer, $2 the label (NULL when not that kind). One
// text per kind, without ORs, so that a generic plan costs what a custom one does: the page
// queries are planned once per connection. (The box queries stay custom-planned, ~0.15 ms: their
// generic plan would count the box's transformation, which a custom plan folds into a constant.)
std::string MembersSql(Members members) {
  switch (members) {
    case Members::kLayer:
      return " f.layer_id = $1::integer AND $2::integer IS NULL ";
    case Members::kLabel:
      return " $1::integer IS NULL AND f.label_id = $2::integer ";
    case Members::kAll:
      break;
  }
  return " $1::integer IS NULL AND $2::integer IS NULL ";
}

// The ids of a page of the collection ($3 limit, $4 offset) in id order, as a bigint[]; the count
// comes from the catalogue.
std::string PageIdsSql(Members members) {
  return "SELECT NULL::bigint, array(SELECT f.id FROM features f WHERE" + MembersSql(members) +
         "ORDER BY f.id LIMIT $3::bigint OFFSET $4::bigint)::text";
}
// How many of the collection meet the box ($5, $6, $7, $8 in SRID $9), and the ids of the page.
// They are the features features_in(ST_MakeEnvelope($5, $6, $7, $8, $9)) gives, in the same
// words (its 2D branch): the box brought into the project CRS $10, the GiST index first, then
// the exact test. The region is made once (a CTE), also should the plan be a generic one.
std::string BoxIdsSql(Members members) {
  return "WITH r AS MATERIALIZED (SELECT ST_Transform(ST_MakeEnvelope($5::float8, $6::float8, "
         "$7::float8, $8::float8, $9::integer), $10::integer) AS region) "
         "SELECT count(*), coalesce((array_agg(f.id ORDER BY f.id))"
         "[$4::integer + 1 : $4::integer + $3::integer], '{}')::text "
         "FROM r, features f WHERE" +
         MembersSql(members) + "AND f.geom && r.region AND ST_Intersects(f.geom, r.region)";
}

// The prepared statements of the ids queries, by whether there is a box and the members' kind.
struct IdsStatement {
  std::string name;
  std::string sql;
};
const IdsStatement& IdsStatementFor(bool box, Members members) {
  static const auto statements = [] {
    std::array<std::array<IdsStatement, 3>, 2> s;
    for (int kind = 0; kind < 3; ++kind) {
      const auto m = static_cast<Members>(kind);
      s[0][kind] = {fmt::format("geolift_ogc_page_ids_{}", kind), PageIdsSql(m)};
      s[1][kind] = {fmt::format("geolift_ogc_box_ids_{}", kind), BoxIdsSql(m)};
    }
    return s;
  }();
  return statements[box ? 1 : 0][static_cast<int>(members)];
}

// "{1,2,3}" (a bigint[]'s text) -> 1, 2, 3.
std::vector<int64_t> IdsOf(std::string_view array) {
  std::vector<int64_t> ids;
  const char* p = array.data() + 1;
  const char* end = array.data() + array.size() - 1;
  while (p < end) {
    int64_t id = 0;
    const auto [next, error] = std::from_chars(p, end, id);
    if (error != std::errc()) Fail("not a bigint[]: {}", array.substr(0, 64));
    ids.push_back(id);
    p = next + 1;
  }
  return ids;
}

// What an items request asks for, checked before the database is asked anything.
struct ItemsRequest {
  int64_t limit = 10;
  int64_t offset = 0;
  std::optional<std::array<double, 4>> bbox;  // in the axis order of bbox-crs
  std::string bbox_crs = kCrs84;
  std::string crs = kCrs84;
};

void CheckFormat(const httplib::Request& req, bool geojson) {
  if (!req.has_param("f")) return;
  const std::string f = req.get_param_value("f");
  if (f != "json" && !(geojson && f == "geojson"))
    FailBadRequest("f={}: this server answers JSON only (f=json)", f.substr(0, 32));
}

ItemsRequest ParseItemsRequest(const httplib::Request& req, int64_t max_items) {
  CheckFormat(req, true);
  ItemsRequest q;
  if (req.has_param("limit")) {
    q.limit = ParseCount(req.get_param_value("limit"), "limit", max_items);
    if (q.limit == 0) FailBadRequest("limit=0: give 1..{}", max_items);
  }
  if (req.has_param("offset"))
    q.offset = ParseCount(req.get_param_value("offset"), "offset", kMaxOffset);
  if (req.has_param("bbox")) q.bbox = ParseBbox(req.get_param_value("bbox"), "bbox", true);
  if (req.has_param("bbox-crs")) q.bbox_crs = req.get_param_value("bbox-crs");
  if (req.has_param("crs")) q.crs = req.get_param_value("crs");
  return q;
}

// A bbox as PostGIS x, y (lon, lat for a geographic CRS), clipped to the data's lon/lat bounds
// when it is geographic: the projection of a box as large as the world into the project CRS is no
// box at all (sides through the poles), while a box within the bounds is kept as it is, so that
// the answer is then what features_in gives for the same box. Empty when it misses the data.
std::optional<std::array<double, 4>> RegionOf(const std::array<double, 4>& b, const ApiCrs& crs,
                                              const Catalogue& cat) {
  std::array<double, 4> xy = crs.y_first ? std::array<double, 4>{b[1], b[0], b[3], b[2]} : b;
  if (crs.geographic && (xy[0] < -180 || xy[2] > 180 || xy[1] < -90 || xy[3] > 90)) {
    FailBadRequest(
        "bbox={},{},{},{}: not longitudes in -180..180 and latitudes in -90..90 ({}); for "
        "coordinates of the project CRS give bbox-crs={}",
        b[0], b[1], b[2], b[3], crs.uri, cat.StorageCrs());
  }
  if (!crs.geographic || crs.srid == cat.project_srid) return xy;
  if (!cat.lonlat_bounds) return std::nullopt;
  const auto& c = *cat.lonlat_bounds;
  xy = {std::max(xy[0], c[0]), std::max(xy[1], c[1]), std::min(xy[2], c[2]), std::min(xy[3], c[3])};
  if (xy[0] > xy[2] || xy[1] > xy[3]) return std::nullopt;
  return xy;
}

// The features of `ids` in the CRS crs[out], from the cache or else the database (which then
// fills the cache); ids no longer in the database are left out.
std::vector<std::shared_ptr<const CachedFeature>> FeaturesOf(sql::Connection& conn,
                                                             const Catalogue& cat, size_t out,
                                                             const std::vector<int64_t>& ids) {
  std::vector<std::shared_ptr<const CachedFeature>> found(ids.size());
  std::string missing;
  for (size_t i = 0; i < ids.size(); ++i) {
    found[i] = cat.features.Find(ids[i], out);
    if (!found[i]) missing += (missing.empty() ? "" : ",") + std::to_string(ids[i]);
  }
  if (!missing.empty()) {
    const ApiCrs& crs = cat.crs[out];
    const sql::Result r = sql::ExecPrepared(
        conn, "geolift_ogc_features", kFeaturesSql,
        {sql::ToParam(crs.srid), sql::ToParam(crs.y_first), sql::ToParam(crs.geographic ? 9 : 15),
         sql::ToParam("{" + missing + "}")});
    std::unordered_map<int64_t, std::shared_ptr<const CachedFeature>> fetched;
    for (int i = 0; i < r.Rows(); ++i) {
      auto f = std::make_shared<const CachedFeature>(
          CachedFeature{r.Int(i, 1), r.Int(i, 2), std::string(r.Text(i, 3))});
      cat.features.Put(r.Int(i, 0), out, f);
      fetched.emplace(r.Int(i, 0), std::move(f));
    }
    for (size_t i = 0; i < ids.size(); ++i) {
      if (!found[i] && fetched.count(ids[i])) found[i] = fetched[ids[i]];
    }
  }
  std::erase(found, nullptr);
  return found;
}

bool Holds(const Collection& c, const CachedFeature& f) {
  return c.members == Members::kAll || (c.members == Members::kLayer && f.layer_id == c.key) ||
         (c.members == Members::kLabel && f.label_id == c.key);
}

// ---- responses --------------------------------------------------------------------------------

json Link(const char* rel, const char* type, const std::string& href, const std::string& title) {
  json link = {{"rel", rel}, {"type", type}, {"href", href}};
  if (!title.empty()) link["title"] = title;
  return link;
}

// `url` with the request's parameters, `key` set to `value` (or left out when empty).
std::string UrlWith(const httplib::Request& req, const std::string& url, const char* key,
                    const std::string& value) {
  std::string query;
  for (const auto& [k, v] : req.params) {
    if (k == key) continue;
    query += (query.empty() ? "?" : "&") + PercentEncode(k) + "=" + PercentEncode(v);
  }
  if (!value.empty()) query += (query.empty() ? "?" : "&") + std::string(key) + "=" + value;
  return url + query;
}

std::string TimeStampNow() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

json BboxJson(const std::array<double, 4>& b) { return json::array({json(b)}); }

json CollectionJson(const Collection& c, const Catalogue& cat, const std::string& base) {
  const std::string href = base + "/collections/" + c.id;
  json j = {{"id", c.id},
            {"title", c.title},
            {"description", c.description},
            {"itemType", "feature"},
            {"crs", cat.CrsList()},
            {"storageCrs", cat.StorageCrs()},
            {"links",
             {Link("self", kJson, href, c.title),
              Link("items", kGeoJson, href + "/items", "The features of " + c.id)}}};
  if (c.bbox_crs84) {
    j["extent"]["spatial"] = {{"bbox", BboxJson(*c.bbox_crs84)}, {"crs", kCrs84}};
    if (c.bbox_storage) j["extent"]["spatial"]["storageCrsBbox"] = BboxJson(*c.bbox_storage);
  }
  return j;
}

class OgcRoutes {
 public:
  OgcRoutes(ServeContext& context, httplib::Server& http) : ctx_(context) {
    using Method = void (OgcRoutes::*)(const httplib::Request&, httplib::Response&);
    const std::pair<const char*, Method> routes[] = {
        {R"(/)", &OgcRoutes::Landing},
        {R"(/conformance)", &OgcRoutes::Conformance},
        {R"(/collections)", &OgcRoutes::Collections},
        {R"(/collections/([^/]+))", &OgcRoutes::OneCollection},
        {R"(/collections/([^/]+)/items)", &OgcRoutes::Items},
        {R"(/collections/([^/]+)/items/([^/]+))", &OgcRoutes::Item}};
    for (const auto& [pattern, method] : routes)
      http.Get(pattern, Guarded(std::bind_front(method, this)));
  }

 private:
  // The collection list for the database's current ingest state: the cached one while the state
  // is unchanged (looked at at most once a second; meanwhile other requests keep using it).
  std::shared_ptr<const Catalogue> CatalogueFor(sql::Connection& conn) {
    std::unique_lock load(load_mutex_, std::defer_lock);
    {
      std::lock_guard lock(mutex_);
      if (catalogue_ && std::chrono::steady_clock::now() - checked_ < kCatalogueCheckEvery)
        return catalogue_;
      if (catalogue_ && !load.try_lock()) return catalogue_;  // another request is looking
    }
    if (!load.owns_lock()) load.lock();
    const std::string state(conn.Exec(kStateSql).Text(0, 0));
    std::shared_ptr<const Catalogue> current;
    {
      std::lock_guard lock(mutex_);
      current = catalogue_;
    }
    if (!current || current->state != state) current = LoadCatalogue(conn, state);
    std::lock_guard lock(mutex_);
    catalogue_ = current;
    checked_ = std::chrono::steady_clock::now();
    return current;
  }

  std::shared_ptr<const Catalogue> CurrentCatalogue() {
    return ctx_.WithDb([&](sql::Connection& conn) { return CatalogueFor(conn); });
  }

  // GET /
  void Landing(const httplib::Request& req, httplib::Response& res) {
    CheckFormat(req, false);
    const std::string base = BaseUrl(req);
    SendJson(res, {{"title", "geolift"},
                   {"description",
                    "The features of a geolift project (footprints with labels and lifted "
                    "heights) as OGC API - Features"},
                   {"links",
                    {Link("self", kJson, base + "/", "This document"),
                     Link("conformance", kJson, base + "/conformance", "Conformance classes"),
                     Link("data", kJson, base + "/collections", "The feature collections")}}});
  }

  // GET /conformance
  void Conformance(const httplib::Request& req, httplib::Response& res) {
    CheckFormat(req, false);
    SendJson(res, {{"conformsTo",
                    {"http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/core",
                     "http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/geojson",
                     "http://www.opengis.net/spec/ogcapi-features-2/1.0/conf/crs"}}});
  }

  // GET /collections
  void Collections(const httplib::Request& req, httplib::Response& res) {
    CheckFormat(req, false);
    const auto cat = CurrentCatalogue();
    const std::string base = BaseUrl(req);
    json list = json::array();
    for (const Collection& c : cat->collections) list.push_back(CollectionJson(c, *cat, base));
    SendJson(res, {{"links", {Link("self", kJson, base + "/collections", "The collections")}},
                   {"crs", cat->CrsList()},
                   {"collections", list}});
  }

  // GET /collections/{id}
  void OneCollection(const httplib::Request& req, httplib::Response& res) {
    CheckFormat(req, false);
    const auto cat = CurrentCatalogue();
    SendJson(res, CollectionJson(cat->Get(req.matches[1]), *cat, BaseUrl(req)));
  }

  // GET /collections/{id}/items?bbox=&bbox-crs=&crs=&limit=&offset=
  void Items(const httplib::Request& req, httplib::Response& res) {
    const ItemsRequest q = ParseItemsRequest(req, ctx_.options().max_items);
    int64_t matched = 0;
    std::vector<std::shared_ptr<const CachedFeature>> features;
    std::string content_crs, collection;
    ctx_.WithDb([&](sql::Connection& conn) {
      const auto cat = CatalogueFor(conn);
      const Collection& c = cat->Get(req.matches[1]);
      const size_t out = cat->Crs(q.crs, "crs");
      const ApiCrs& box_crs = cat->crs[cat->Crs(q.bbox_crs, "bbox-crs")];
      content_crs = cat->crs[out].uri;
      collection = c.id;
      if (!q.bbox) matched = c.count;
      std::optional<std::array<double, 4>> region;
      if (q.bbox) {
        region = RegionOf(*q.bbox, box_crs, *cat);
        if (!region) return;  // nowhere near the data
      }
      if (cat->project_srid == 0) return;  // nothing ingested
      std::vector<sql::Param> params = {
          c.members == Members::kLayer ? sql::ToParam(c.key) : sql::Param{},
          c.members == Members::kLabel ? sql::ToParam(c.key) : sql::Param{}, sql::ToParam(q.limit),
          sql::ToParam(q.offset)};
      if (region) {
        for (double v : *region) params.push_back(sql::ToParam(v));
        params.push_back(sql::ToParam(box_crs.srid));
        params.push_back(sql::ToParam(cat->project_srid));
      }
      const IdsStatement& ids = IdsStatementFor(region.has_value(), c.members);
      const sql::Result r = sql::ExecPrepared(conn, ids.name.c_str(), ids.sql, params);
      if (region) matched = r.Int(0, 0);
      features = FeaturesOf(conn, *cat, out, IdsOf(r.Text(0, 1)));
    });
    const std::string href = BaseUrl(req) + "/collections/" + collection;
    const std::string items = href + "/items";
    json links = json::array({Link("self", kGeoJson, UrlWith(req, items, "", ""), "This page"),
                              Link("collection", kJson, href, "")});
    const int64_t returned = static_cast<int64_t>(features.size());
    if (q.offset + returned < matched) {
      links.push_back(Link("next", kGeoJson,
                           UrlWith(req, items, "offset", std::to_string(q.offset + returned)),
                           "The next page"));
    }
    if (q.offset > 0) {
      links.push_back(Link(
          "prev", kGeoJson,
          UrlWith(req, items, "offset", std::to_string(std::max<int64_t>(0, q.offset - q.limit))),
          "The previous page"));
    }
    std::string body = R"({"type":"FeatureCollection","features":[)";
    for (size_t i = 0; i < features.size(); ++i) {
      if (i) body += ',';
      body += features[i]->json;
    }
    body += fmt::format(R"(],"numberMatched":{},"numberReturned":{},"timeStamp":"{}","links":{}}})",
                        matched, returned, TimeStampNow(), links.dump());
    res.set_header("Content-Crs", "<" + content_crs + ">");
    res.set_content(std::move(body), kGeoJson);
  }

  // GET /collections/{id}/items/{featureId}?crs=
  void Item(const httplib::Request& req, httplib::Response& res) {
    CheckFormat(req, true);
    const std::string id = req.matches[2];
    std::string feature, content_crs, collection;
    ctx_.WithDb([&](sql::Connection& conn) {
      const auto cat = CatalogueFor(conn);
      const Collection& c = cat->Get(req.matches[1]);
      collection = c.id;
      const size_t out =
          cat->Crs(req.has_param("crs") ? req.get_param_value("crs") : kCrs84, "crs");
      content_crs = cat->crs[out].uri;
      int64_t feature_id = 0;
      const auto [end, error] = std::from_chars(id.data(), id.data() + id.size(), feature_id);
      const bool numeric = !id.empty() && error == std::errc() && end == id.data() + id.size();
      if (numeric && cat->project_srid != 0) {
        for (const auto& f : FeaturesOf(conn, *cat, out, {feature_id})) {
          if (Holds(c, *f)) feature = f->json;
        }
      }
      if (feature.empty())
        FailNotFound("no feature {} in the collection '{}'", id.substr(0, 64), c.id);
    });
    const std::string href = BaseUrl(req) + "/collections/" + collection;
    json feature_json = json::parse(feature);
    feature_json["links"] = {Link("self", kGeoJson, href + "/items/" + id, "This feature"),
                             Link("collection", kJson, href, "")};
    res.set_header("Content-Crs", "<" + content_crs + ">");
    SendJson(res, feature_json, kGeoJson);
  }

  ServeContext& ctx_;
  std::mutex mutex_;  // guards catalogue_ and checked_
  std::shared_ptr<const Catalogue> catalogue_;
  std::chrono::steady_clock::time_point checked_;
  std::mutex load_mutex_;  // one request at a time looks at the state and loads
};

}  // namespace

std::shared_ptr<void> AddOgcRoutes(httplib::Server& http, ServeContext& context) {
  return std::make_shared<OgcRoutes>(context, http);  // the routes capture `this`: it stays put
}

}  // namespace geolift::serve
