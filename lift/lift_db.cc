#include "lift/lift_db.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cstring>
#include <optional>
#include <set>
#include <string_view>
#include <unordered_map>

#include "core/error.h"
#include "sql/point_patches.h"
#include "sql/project.h"
#include "sql/project_crs.h"
#include "sql/wkb.h"

namespace geolift::lift {
namespace {

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// The points in `box` (local frame) when given, else all; in storage order either way.
PointCloud LoadPoints(sql::Connection& conn, const std::vector<LiftPointSource>& sources,
                      const Eigen::Vector3d& origin,
                      const std::optional<std::array<double, 4>>& box) {
  PointCloud cloud;
  auto wanted = [&box](const Eigen::Vector3d& p) {
    return !box ||
           (p.x() >= (*box)[0] && p.y() >= (*box)[1] && p.x() <= (*box)[2] && p.y() <= (*box)[3]);
  };
  // Patches by their boxes, in CRS coordinates (a metre wider: the box is in the local frame).
  std::optional<std::array<double, 4>> patch_box;
  if (box)
    patch_box = {(*box)[0] + origin.x() - 1, (*box)[1] + origin.y() - 1, (*box)[2] + origin.x() + 1,
                 (*box)[3] + origin.y() + 1};
  // The same input must lift to the same model, and some steps (robust fits, TIN refinement) see
  // the points in their order: no parallel scan (whose workers interleave rows as they come) and no
  // synchronized scan (which starts a large table's scan wherever an earlier one stopped).
  conn.Exec("SET synchronize_seqscans = off; SET max_parallel_workers_per_gather = 0");
  int64_t total = 0;
  for (const LiftPointSource& s : sources) total += s.points;
  if (!box) {
    cloud.xyz.reserve(static_cast<size_t>(total));
    cloud.classification.reserve(static_cast<size_t>(total));
  }
  // Aligned SfM points come with the classes `geolift align` gave them in the map frame (NULL,
  // unclassified, where it did not classify them).
  for (const LiftPointSource& s : sources) {
    const std::string id = std::to_string(s.recon_id);
    if (s.in_map && s.patches) {
      // Patches, in storage order (patch order), like the rows below; ORDER BY patch would sort
      // 20 MB on disk. geolift's classes where it classified the cloud, else the source's.
      const std::unordered_map<int32_t, std::string> ours = sql::LoadPatchClasses(conn, s.recon_id);
      sql::ForEachStoredPatch(conn, s.recon_id, s.name, patch_box, [&](const sql::StoredPatch& p) {
        const auto it = ours.find(p.patch);
        const std::optional<std::string_view> classes =
            it != ours.end() ? std::optional<std::string_view>(it->second) : p.source_classes;
        if (classes && classes->size() != p.count)
          Fail("database: the classes of patch {} of reconstruction {} do not match it", p.patch,
               s.name);
        for (uint32_t k = 0; k < p.count; ++k) {
          const Eigen::Vector3d xyz = p.Point(k) - origin;
          if (!wanted(xyz)) continue;
          cloud.xyz.push_back(xyz);
          cloud.classification.push_back(
              classes ? static_cast<int16_t>(static_cast<uint8_t>((*classes)[k])) : int16_t{-1});
        }
      });
      continue;
    }
    const std::string select = s.in_map ? "SELECT x, y, z, coalesce(classification, -1)::int2 FROM "
                                          "sfm_points WHERE recon_id = " +
                                              id
                                        : "SELECT ST_X(geom), ST_Y(geom), ST_Z(geom), "
                                          "coalesce(classification, -1)::int2 FROM sfm_points "
                                          "WHERE recon_id = " +
                                              id + " AND geom IS NOT NULL";
    conn.CopyOutBinaryRows("COPY (" + select + ") TO STDOUT (FORMAT binary)",
                           [&](const std::vector<sql::CopyField>& f) {
                             const Eigen::Vector3d xyz(sql::CopyFloat8(*f[0]) - origin.x(),
                                                       sql::CopyFloat8(*f[1]) - origin.y(),
                                                       sql::CopyFloat8(*f[2]) - origin.z());
                             if (!wanted(xyz)) return;
                             cloud.xyz.push_back(xyz);
                             cloud.classification.push_back(sql::CopyInt16(*f[3]));
                           });
  }
  return cloud;
}

static_assert(std::endian::native == std::endian::little, "WKB is read and written little-endian");

// EWKB PolyhedralSurface Z (little endian, with SRID) of a mesh, in CRS coordinates: its size, and
// the bytes written at `out`.
size_t MeshEwkbSize(const FeatureMesh& mesh) { return 13 + mesh.triangles.size() * 109; }
void WriteMeshEwkb(const FeatureMesh& mesh, const Eigen::Vector3d& origin, int srid, char* out) {
  auto put = [&out](auto v) {
    std::memcpy(out, &v, sizeof v);
    out += sizeof v;
  };
  put(uint8_t{1});
  put(uint32_t{15u | 0x80000000u | 0x20000000u});
  put(static_cast<uint32_t>(srid));
  put(static_cast<uint32_t>(mesh.triangles.size()));
  for (const auto& t : mesh.triangles) {
    put(uint8_t{1});
    put(uint32_t{3u | 0x80000000u});
    put(uint32_t{1});
    put(uint32_t{4});
    for (int k : {t[0], t[1], t[2], t[0]}) {
      const Eigen::Vector3d p = mesh.vertices[k] + origin;
      const double xyz[3] = {p.x(), p.y(), p.z()};
      std::memcpy(out, xyz, sizeof xyz);
      out += sizeof xyz;
    }
  }
}

// Of a feature's attributes (jsonb's text), those that the rules read: the others are dropped as
// they are parsed, and text that names none of them as a key is not parsed at all (the Delft BGT
// features carry 30 attributes each, the rules read 4 names; the campus x100 has 80 MB of them).
class RuleAttributes {
 public:
  explicit RuleAttributes(std::set<std::string> names) : names_(std::move(names)) {
    for (const std::string& name : names_) {
      // jsonb writes a key as itself in quotes unless it holds a character to escape.
      const bool plain = std::none_of(name.begin(), name.end(), [](char c) {
        return c == '"' || c == '\\' || static_cast<unsigned char>(c) < 0x20;
      });
      if (plain)
        quoted_.push_back("\"" + name + "\"");
      else
        escaped_ = true;
    }
  }

  nlohmann::json Of(std::string_view text, int64_t feature_id) const {
    const bool may_name =
        escaped_ || std::any_of(quoted_.begin(), quoted_.end(), [&](const std::string& q) {
          return text.find(q) != std::string_view::npos;
        });
    if (!may_name) return nlohmann::json::object();
    try {
      return nlohmann::json::parse(
          text, [&](int depth, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
            return !(depth == 1 && event == nlohmann::json::parse_event_t::key &&
                     !names_.count(parsed.get<std::string>()));
          });
    } catch (const nlohmann::json::exception& e) {
      Fail("database: the attributes of feature {} are not JSON: {}", feature_id, e.what());
    }
  }

 private:
  std::set<std::string> names_;
  std::vector<std::string> quoted_;  // the plain names, as jsonb's text has a key
  bool escaped_ = false;             // a name jsonb escapes: every text is parsed
};

}  // namespace

nlohmann::json LiftReportJson(const LiftReport& r) {
  return {{"features", r.features},
          {"features_per_rule", r.features_per_rule},
          {"height_sources", r.height_sources},
          {"not_matched", r.not_matched},
          {"skipped", r.skipped},
          {"buildings", r.buildings},
          {"closed_solids", r.closed_solids},
          {"open_solids", r.open_solids},
          {"crack_edges", r.crack_edges},
          {"walls", r.walls},
          {"stairs", r.stairs},
          {"stair_steps", r.stair_steps},
          {"triangles", r.triangles},
          {"overlaps",
           {{"features_cut", r.overlaps.features_cut},
            {"features_covered", r.overlaps.features_covered},
            {"area_lost_m2", r.overlaps.area_lost_m2},
            {"area_gained_m2", r.overlaps.area_gained_m2}}},
          {"problems", r.problems}};
}

std::vector<LiftPointSource> LiftPointSources(sql::Connection& conn, const Rules& rules) {
  sql::Result recons = conn.Exec(
      "SELECT r.id, r.name, r.crs IS NOT NULL, EXISTS (SELECT 1 FROM alignments a WHERE a.recon_id "
      "= r.id AND a.is_current), r.point_count, r.point_storage = 'patches' FROM reconstructions r "
      "ORDER BY r.id");
  std::vector<LiftPointSource> sources;
  for (int i = 0; i < recons.Rows(); ++i) {
    const std::string name(recons.Text(i, 1));
    const bool in_map = recons.Bool(i, 2), aligned = recons.Bool(i, 3);
    if (!rules.point_sources.empty() &&
        std::find(rules.point_sources.begin(), rules.point_sources.end(), name) ==
            rules.point_sources.end()) {
      continue;
    }
    if (!in_map && !aligned) continue;
    sources.push_back({recons.Int(i, 0), name, in_map, recons.Bool(i, 5), recons.Int(i, 4)});
  }
  return sources;
}

LiftJob LoadLiftJob(sql::Connection& conn, const LiftRequest& request, bool load_points) {
  LiftJob job;
  job.request = request;
  auto t0 = std::chrono::steady_clock::now();
  const auto project = sql::LoadProject(conn);
  if (!project) Fail("the project has no CRS yet; ingest a map first");
  const Eigen::Vector3d origin = project->origin.value_or(Eigen::Vector3d::Zero());
  job.origin = origin;
  job.srid = project->srid;

  LiftInput& input = job.input;
  // The features and labels stay as read until the lift commits (an ingest meanwhile waits for
  // it): the meshes' references to them hold without a lookup of each (MeshStore).
  conn.Exec("LOCK TABLE features, labels IN SHARE MODE");
  // Binary COPY: the geometries come as WKB bytes (no hex text to decode), the rest as values.
  std::map<std::tuple<std::string, std::string, std::string>, int64_t> key_to_id;
  const RuleAttributes rule_attributes(request.rules.AttributeNames());
  const Eigen::Vector2d origin_xy = origin.head<2>();
  // A tile's features by id: the ids are numbers of ours (COPY takes no parameters).
  std::string only;
  if (request.feature_ids) {
    only = " WHERE f.id = ANY('{";
    for (size_t i = 0; i < request.feature_ids->size(); ++i)
      only += (i ? "," : "") + std::to_string((*request.feature_ids)[i]);
    only += "}'::bigint[])";
  }
  conn.CopyOutBinaryRows(
      "COPY (SELECT f.id, f.source_id, l.name, lb.name, f.attributes::text, f.height_m, "
      "ST_AsBinary(f.geom, 'NDR'), l.source_path FROM features f JOIN layers l ON l.id = "
      "f.layer_id JOIN labels lb ON lb.id = f.label_id" +
          only + " ORDER BY f.id) TO STDOUT (FORMAT binary)",
      [&](const std::vector<sql::CopyField>& c) {
        LiftFeature f;
        f.id = sql::CopyInt64(*c[0]);
        f.source_id = std::string(c[1].value_or(""));
        f.layer = std::string(*c[2]);
        f.label = std::string(*c[3]);
        if (c[4]) f.attributes = rule_attributes.Of(*c[4], f.id);
        if (c[5]) f.height_m = sql::CopyFloat8(*c[5]);
        if (c[6]) {
          const std::string what = fmt::format("the geometry of feature {}", f.id);
          f.parts = sql::PolygonsFromWkb(reinterpret_cast<const uint8_t*>(c[6]->data()),
                                         c[6]->size(), origin_xy, what);
        }
        key_to_id[{f.layer, std::string(c[7].value_or("")), f.source_id}] = f.id;
        input.features.push_back(std::move(f));
      });
  for (const OverrideRow& o : ListOverrides(conn)) {
    auto it = key_to_id.find({o.layer, o.source_path, o.source_id});
    if (it == key_to_id.end()) continue;  // its feature is not (or no longer) in the project
    input.overrides[it->second] = {o.height_m, o.base_m, o.rule};
  }
  spdlog::debug("lift: {} features and {} overrides loaded in {:.3f} s", input.features.size(),
                input.overrides.size(), Since(t0));
  if (load_points) {
    const std::vector<LiftPointSource> sources = LiftPointSources(conn, request.rules);
    for (const LiftPointSource& s : sources) job.run.point_sources.push_back(s.name);
    input.points = LoadPoints(conn, sources, origin, request.points_box);
  }
  job.run.load_s = Since(t0);
  return job;
}

// The meshes' COPY into the table, begun before the lift so that each mesh goes to the server as
// soon as it is final, and the server stores the first ones while the lift makes the rest.
struct MeshStore {
  MeshStore(sql::Connection& conn, LiftJob& job) : job(job) {
    const LiftRequest& request = job.request;
    LiftRun& run = job.run;
    auto wanted = [&](const LiftFeature& f) {
      const bool layer_ok =
          request.layers.empty() ||
          std::find(request.layers.begin(), request.layers.end(), f.layer) != request.layers.end();
      const bool label_ok =
          request.labels.empty() ||
          std::find(request.labels.begin(), request.labels.end(), f.label) != request.labels.end();
      return layer_ok && label_ok;
    };
    std::string ids = "{";
    for (const LiftFeature& f : job.input.features) {
      if (!wanted(f)) continue;
      if (request.store_ids &&
          !std::binary_search(request.store_ids->begin(), request.store_ids->end(), f.id))
        continue;
      selected.insert(f.id);
      ids += (ids.size() > 1 ? "," : "") + std::to_string(f.id);
    }
    ids += "}";
    // Every mesh is replaced when every feature is selected: then the table is emptied by
    // TRUNCATE, which gives it new files, so that the COPY below writes no WAL (wal_level =
    // minimal) and freezes its rows. Its lock makes readers of meshes (a render) wait for the
    // commit instead of reading the old model meanwhile; either way they never see a
    // half-replaced model.
    const bool all = request.layers.empty() && request.labels.empty() && !request.store_ids;
    if (all) {
      run.replaced = conn.Exec("SELECT count(*) FROM meshes").Int(0, 0);
      conn.Exec("TRUNCATE meshes");
      // The foreign keys' row triggers, a lookup of a feature and one of a label for every mesh
      // (40% of the server's work in the COPY), are off for it where this session may turn them
      // off (a superuser's, as in the embedded cluster); Finish() checks the keys in one query
      // instead and turns them on again, all within the transaction. Only these triggers: any
      // of the user's own still fire.
      if (conn.IsSuperuser()) {
        sql::Result ri = conn.Exec(
            "SELECT t.tgname FROM pg_trigger t JOIN pg_constraint c ON c.oid = t.tgconstraint "
            "WHERE t.tgrelid = 'meshes'::regclass AND c.conrelid = 'meshes'::regclass AND "
            "c.contype = 'f' AND t.tgenabled <> 'D' ORDER BY t.tgname");
        for (int i = 0; i < ri.Rows(); ++i)
          key_triggers.push_back(conn.QuoteIdentifier(ri.Text(i, 0)));
        if (!key_triggers.empty()) conn.Exec(TriggersSql("DISABLE"));
      }
    } else {
      // A tile's owned features whose feature is no longer there have no mesh to replace: those
      // that are go, whether or not the tile makes a mesh for them (as with TRUNCATE above).
      if (request.store_ids) {
        ids = "{";
        for (size_t i = 0; i < request.store_ids->size(); ++i)
          ids += (i ? "," : "") + std::to_string((*request.store_ids)[i]);
        ids += "}";
      }
      run.replaced =
          conn.Query("DELETE FROM meshes WHERE feature_id = ANY($1::bigint[])", ids).Affected();
    }
    sql::Result r = conn.Exec("SELECT name, id FROM labels");
    for (int i = 0; i < r.Rows(); ++i)
      label_ids[std::string(r.Text(i, 0))] = static_cast<int>(r.Int(i, 1));
    copy = std::make_unique<sql::BinaryCopyWriter>(
        conn,
        "COPY meshes (feature_id, label_id, rule, height_source, height_points, roof_height_m, "
        "base_height_m, solid, elevated, triangle_count, triangle_kinds, geom) FROM STDIN (FORMAT "
        "binary" +
            std::string(all ? ", FREEZE)" : ")"),
        /*background_send=*/true);
  }

  void Add(const FeatureMesh& m) {
    if (!selected.count(m.feature_id) || m.triangles.empty()) return;
    const double z0 = job.origin.z();
    copy->BeginRow(12);
    copy->Int64(m.feature_id);
    copy->Int16(static_cast<int16_t>(label_ids.at(m.label)));
    copy->Text(m.rule);
    copy->Text(m.height_source);
    if (m.height_points)
      copy->Int32(static_cast<int32_t>(*m.height_points));
    else
      copy->Null();
    if (m.roof_height_m)
      copy->Float8(*m.roof_height_m + z0);
    else
      copy->Null();
    if (m.base_height_m)
      copy->Float8(*m.base_height_m + z0);
    else
      copy->Null();
    const char solid = m.solid ? 1 : 0;
    copy->Bytes(&solid, 1);
    const char elevated = m.elevated ? 1 : 0;
    copy->Bytes(&elevated, 1);
    copy->Int32(static_cast<int32_t>(m.triangles.size()));
    static_assert(sizeof(SurfaceKind) == 1);
    copy->Bytes(m.kinds.data(), m.kinds.size());
    WriteMeshEwkb(m, job.origin, job.srid, copy->BytesInPlace(MeshEwkbSize(m)));
    ++job.run.stored;
  }

  // Ends the COPY; where the key triggers were off, checks the keys and turns them on again.
  void Finish(sql::Connection& conn) {
    copy->Finish();
    if (key_triggers.empty()) return;
    sql::Result bad = conn.Exec(
        "SELECT m.feature_id, m.label_id, f.id IS NULL FROM meshes m LEFT JOIN features f ON f.id "
        "= m.feature_id LEFT JOIN labels l ON l.id = m.label_id WHERE f.id IS NULL OR l.id IS "
        "NULL LIMIT 1");
    if (bad.Rows() > 0) {
      Fail("database: the mesh of feature {} names a {} that does not exist", bad.Int(0, 0),
           bad.Bool(0, 2) ? "feature" : fmt::format("label ({})", bad.Int(0, 1)));
    }
    conn.Exec(TriggersSql("ENABLE"));
  }
  std::string TriggersSql(const char* what) const {
    std::string sql = "ALTER TABLE meshes ";
    for (size_t i = 0; i < key_triggers.size(); ++i)
      sql += fmt::format("{}{} TRIGGER {}", i ? ", " : "", what, key_triggers[i]);
    return sql;
  }

  LiftJob& job;
  std::vector<std::string> key_triggers;  // quoted names of the key triggers turned off
  std::set<int64_t> selected;
  std::map<std::string, int> label_ids;
  std::unique_ptr<sql::BinaryCopyWriter> copy;
  bool streamed = false;  // the lift sent its meshes as it made them
};

const LiftedModel& ComputeLift(LiftJob& job, bool checks) {
  job.run.points = static_cast<int64_t>(job.input.points.xyz.size());
  auto t1 = std::chrono::steady_clock::now();
  MeshSink sink;
  if (job.store) {
    job.store->streamed = true;
    sink = [store = job.store.get()](const FeatureMesh& m) { store->Add(m); };
  }
  job.model = LiftMeshes(job.input, job.request.rules, job.run.report, job.sheet_features, sink);
  if (checks) {
    job.checks = std::async(std::launch::async,
                            [&job] { return CheckModel(job.model, job.sheet_features); });
  }
  job.run.lift_s = Since(t1);
  return job.model;
}

void BeginStore(sql::Connection& conn, LiftJob& job) {
  auto t0 = std::chrono::steady_clock::now();
  job.store = std::make_shared<MeshStore>(conn, job);
  job.run.store_s += Since(t0);
}

void StoreMeshes(sql::Connection& conn, LiftJob& job) {
  auto t2 = std::chrono::steady_clock::now();
  if (!job.store) job.store = std::make_shared<MeshStore>(conn, job);
  MeshStore& store = *job.store;
  if (!store.streamed) {
    for (const FeatureMesh& m : job.model.meshes) store.Add(m);
  }
  spdlog::debug("lift: meshes encoded and sent in {:.3f} s", Since(t2));
  store.Finish(conn);
  spdlog::debug("lift: meshes stored in {:.3f} s", Since(t2));
  job.store.reset();
  job.run.store_s += Since(t2);
}

void RecordLiftRun(sql::Connection& conn, const LiftRequest& request, const LiftReport& report,
                   const std::vector<std::string>& point_sources) {
  nlohmann::json stored = LiftReportJson(report);
  stored["point_sources"] = point_sources;  // what ICP needs to tell measured from derived
  conn.Query("INSERT INTO lift_runs (rules_source, rules_yaml, report) VALUES ($1, $2, $3::jsonb)",
             request.rules.source, request.rules_yaml, stored.dump());
}

void StoreLift(sql::Connection& conn, LiftJob& job) {
  StoreMeshes(conn, job);
  auto t2 = std::chrono::steady_clock::now();
  LiftRun& run = job.run;
  // The checks ran meanwhile; whatever of them is left is the store's time too.
  if (job.checks.valid()) AddChecks(job.checks.get(), run.report);
  RecordLiftRun(conn, job.request, run.report, run.point_sources);
  run.store_s += Since(t2);
}

LiftRun LiftProject(sql::Connection& conn, const LiftRequest& request) {
  LiftJob job = LoadLiftJob(conn, request);
  BeginStore(conn, job);
  ComputeLift(job);
  StoreLift(conn, job);
  return job.run;
}

std::optional<StoredLiftRun> LastLiftRun(sql::Connection& conn) {
  sql::Result r = conn.Exec(
      "SELECT id, rules_source, rules_yaml, report->'point_sources' FROM lift_runs ORDER BY id "
      "DESC "
      "LIMIT 1");
  if (r.Rows() == 0) return std::nullopt;
  StoredLiftRun run;
  run.id = r.Int(0, 0);
  run.rules_source = std::string(r.Text(0, 1));
  run.rules_yaml = std::string(r.Text(0, 2));
  if (const auto sources = r.OptText(0, 3)) {
    const nlohmann::json j = nlohmann::json::parse(*sources);
    if (j.is_array()) run.point_sources = j.get<std::vector<std::string>>();
  }
  return run;
}

LiftedModel LoadModel(sql::Connection& conn, const std::vector<std::string>& labels) {
  ModelFilter filter;
  filter.labels = labels;
  return LoadModel(conn, filter);
}

OverrideRow SetOverride(sql::Connection& conn, const std::string& feature,
                        const LiftOverride& value, bool clear) {
  sql::Result f;
  if (!feature.empty() && feature.find_first_not_of("0123456789") == std::string::npos) {
    f = conn.Query(
        "SELECT f.id, l.name, l.source_path, f.source_id FROM features f JOIN layers l ON l.id = "
        "f.layer_id "
        "WHERE f.id = $1",
        std::stoll(feature));
  } else {
    const size_t slash = feature.find('/');
    if (slash == std::string::npos)
      FailUsage("FEATURE is a feature id or LAYER/SOURCE_ID, not '{}'", feature);
    f = conn.Query(
        "SELECT f.id, l.name, l.source_path, f.source_id FROM features f JOIN layers l ON l.id = "
        "f.layer_id "
        "WHERE l.name = $1 AND f.source_id = $2",
        feature.substr(0, slash), feature.substr(slash + 1));
    if (f.Rows() > 1)
      Fail("'{}' names {} features (the layer was ingested from several files); use the feature id",
           feature, f.Rows());
  }
  if (f.Rows() == 0) Fail("no feature '{}'", feature);
  OverrideRow row;
  row.feature_id = f.Int(0, 0);
  row.layer = std::string(f.Text(0, 1));
  row.source_path = std::string(f.Text(0, 2));
  row.source_id = std::string(f.Text(0, 3));
  if (clear) {
    conn.Query(
        "DELETE FROM lift_overrides WHERE layer_name = $1 AND source_path = $2 AND source_id = $3",
        row.layer, row.source_path, row.source_id);
    return row;
  }
  for (std::optional<double> v : {value.height_m, value.base_m}) {
    if (v && !std::isfinite(*v)) FailUsage("heights must be finite");
  }
  conn.Query(
      "INSERT INTO lift_overrides (layer_name, source_path, source_id, height_m, base_m, rule) "
      "VALUES ($1, $2, $3, $4, $5, $6) "
      "ON CONFLICT (layer_name, source_path, source_id) DO UPDATE SET height_m = "
      "coalesce(EXCLUDED.height_m, lift_overrides.height_m), "
      "base_m = coalesce(EXCLUDED.base_m, lift_overrides.base_m), rule = coalesce(EXCLUDED.rule, "
      "lift_overrides.rule), "
      "created_at = now()",
      row.layer, row.source_path, row.source_id, value.height_m, value.base_m, value.rule);
  for (const OverrideRow& o : ListOverrides(conn)) {
    if (o.layer == row.layer && o.source_path == row.source_path && o.source_id == row.source_id)
      return o;
  }
  return row;
}

std::vector<OverrideRow> ListOverrides(sql::Connection& conn) {
  sql::Result r = conn.Exec(
      "SELECT coalesce(f.id, 0), o.layer_name, o.source_path, o.source_id, o.height_m, o.base_m, "
      "o.rule FROM lift_overrides o "
      "LEFT JOIN layers l ON l.name = o.layer_name AND l.source_path = o.source_path "
      "LEFT JOIN features f ON f.layer_id = l.id AND f.source_id = o.source_id ORDER BY o.id");
  std::vector<OverrideRow> out;
  for (int i = 0; i < r.Rows(); ++i) {
    OverrideRow o;
    o.feature_id = r.Int(i, 0);
    o.layer = std::string(r.Text(i, 1));
    o.source_path = std::string(r.Text(i, 2));
    o.source_id = std::string(r.Text(i, 3));
    o.height_m = r.OptDouble(i, 4);
    o.base_m = r.OptDouble(i, 5);
    o.rule = r.OptText(i, 6);
    out.push_back(o);
  }
  return out;
}

}  // namespace geolift::lift
