#include "ingest/classify_db.h"

#include <spdlog/spdlog.h>

#include <array>
#include <chrono>
#include <cstring>
#include <string_view>
#include <unordered_map>

#include "core/error.h"
#include "sql/point_patches.h"
#include "sql/project.h"
#include "sql/wkb.h"

namespace geolift::ingest {
namespace {

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

struct ReconInfo {
  int64_t id = 0;
  bool in_map = false;   // points in map coordinates (crs set)
  bool patches = false;  // point_storage = 'patches'
  bool aligned = false;
  bool classified_by_geolift = false;  // a current point_classifications row
};

ReconInfo LoadRecon(sql::Connection& conn, const std::string& name) {
  sql::Result r = conn.Query(
      "SELECT r.id, r.crs IS NOT NULL, r.point_storage = 'patches', EXISTS (SELECT 1 FROM "
      "alignments a WHERE a.recon_id = r.id AND a.is_current), EXISTS (SELECT 1 FROM "
      "point_classifications c WHERE c.recon_id = r.id AND c.is_current) FROM reconstructions r "
      "WHERE r.name = $1",
      name);
  if (r.Rows() == 0) {
    sql::Result all = conn.Exec("SELECT string_agg(name, ', ' ORDER BY id) FROM reconstructions");
    Fail("no reconstruction named '{}' (there are: {})", name,
         all.IsNull(0, 0) ? "none" : std::string(all.Text(0, 0)));
  }
  ReconInfo info;
  info.id = r.Int(0, 0);
  info.in_map = r.Bool(0, 1);
  info.patches = r.Bool(0, 2);
  info.aligned = r.Bool(0, 3);
  info.classified_by_geolift = r.Bool(0, 4);
  return info;
}

// The points in the map frame (shifted by -origin in x and y), their classes as stored and the
// source's kept classes (-1: none), and where each came from: a patch (number, count) or a row
// (point_id).
struct LoadedPoints {
  std::vector<Eigen::Vector3d> xyz;
  std::vector<int16_t> classification, source_classification;
  std::vector<std::pair<int32_t, uint32_t>> patches;
  std::vector<std::array<char, 6>> row_tids;  // rows: ctid (block, offset; as COPY sends it)
  bool geolift_classes = false;               // patches: point_patch_classes has their classes
};

LoadedPoints LoadPatches(sql::Connection& conn, const ReconInfo& recon, const std::string& name,
                         const Eigen::Vector2d& origin) {
  LoadedPoints out;
  const std::unordered_map<int32_t, std::string> ours = sql::LoadPatchClasses(conn, recon.id);
  out.geolift_classes = !ours.empty();
  sql::ForEachStoredPatch(conn, recon.id, name, [&](const sql::StoredPatch& p) {
    out.patches.emplace_back(p.patch, p.count);
    const auto it = ours.find(p.patch);
    if (out.geolift_classes && (it == ours.end() || it->second.size() != p.count))
      Fail("database: geolift's classes of patch {} of reconstruction {} do not match it", p.patch,
           name);
    for (uint32_t k = 0; k < p.count; ++k) {
      const Eigen::Vector3d xyz = p.Point(k);
      out.xyz.emplace_back(xyz.x() - origin.x(), xyz.y() - origin.y(), xyz.z());
      const int16_t source =
          p.source_classes ? static_cast<uint8_t>((*p.source_classes)[k]) : int16_t{-1};
      // geolift's class where it classified the cloud before (the source's kept aside), else
      // the source's.
      out.classification.push_back(out.geolift_classes ? static_cast<uint8_t>(it->second[k])
                                                       : source);
      out.source_classification.push_back(out.geolift_classes ? source : int16_t{-1});
    }
  });
  return out;
}

LoadedPoints LoadRows(sql::Connection& conn, const ReconInfo& recon,
                      const Eigen::Vector2d& origin) {
  LoadedPoints out;
  const std::string id = std::to_string(recon.id);
  const std::string select =
      recon.in_map
          ? "SELECT ctid, x, y, z, classification, source_classification FROM sfm_point_rows "
            "WHERE recon_id = " +
                id
          : "SELECT ctid, ST_X(geom), ST_Y(geom), ST_Z(geom), classification, "
            "source_classification FROM sfm_point_rows WHERE recon_id = " +
                id + " AND geom IS NOT NULL";
  conn.CopyOutBinaryRows(
      "COPY (" + select + ") TO STDOUT (FORMAT binary)", [&](const std::vector<sql::CopyField>& f) {
        if (f[0]->size() != 6) Fail("database: a ctid of {} bytes", f[0]->size());
        std::memcpy(out.row_tids.emplace_back().data(), f[0]->data(), 6);
        out.xyz.emplace_back(sql::CopyFloat8(*f[1]) - origin.x(),
                             sql::CopyFloat8(*f[2]) - origin.y(), sql::CopyFloat8(*f[3]));
        out.classification.push_back(f[4] ? sql::CopyInt16(*f[4]) : -1);
        out.source_classification.push_back(f[5] ? sql::CopyInt16(*f[5]) : -1);
      });
  return out;
}

// The map's polygons of `label` over the points' extent, shifted by -origin.
std::vector<MapPolygon> LoadPolygons(sql::Connection& conn, const std::string& label,
                                     const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                                     const Eigen::Vector2d& origin, int srid) {
  std::vector<MapPolygon> out;
  sql::Result r = conn.Query(
      "SELECT f.id, ST_AsBinary(f.geom, 'NDR') FROM features f JOIN labels l ON l.id = "
      "f.label_id WHERE l.name = $1 AND f.geom && ST_MakeEnvelope($2::float8, $3::float8, "
      "$4::float8, $5::float8, $6::integer) ORDER BY f.id",
      label, lo.x() + origin.x(), lo.y() + origin.y(), hi.x() + origin.x(), hi.y() + origin.y(),
      srid);
  for (int i = 0; i < r.Rows(); ++i) {
    const std::vector<uint8_t> wkb = sql::BytesFromByteaText(r.Text(i, 1));
    const std::string what = fmt::format("the geometry of feature {}", r.Int(i, 0));
    for (auto& rings : sql::PolygonsFromWkb(wkb.data(), wkb.size(), origin, what))
      out.push_back(std::move(rings));
  }
  return out;
}

// The reconstruction's cameras as its current alignment poses them, shifted by -origin (the
// ground-level ones are ground samples: GroundFilterOptions::camera_eye_height_m).
std::vector<Eigen::Vector3d> CameraCentres(sql::Connection& conn, int64_t recon_id,
                                           const Eigen::Vector2d& origin) {
  sql::Result r = conn.Query(
      "SELECT ST_X(center), ST_Y(center), ST_Z(center) FROM posed_images WHERE recon_id = $1 "
      "ORDER BY id",
      recon_id);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < r.Rows(); ++i)
    out.emplace_back(r.Double(i, 0) - origin.x(), r.Double(i, 1) - origin.y(), r.Double(i, 2));
  return out;
}

std::map<int, int64_t> Histogram(const std::vector<int16_t>& classes) {
  std::map<int, int64_t> out;
  for (int16_t c : classes)
    if (c >= 0) ++out[c];
  return out;
}

// SfM points (rows): replaces the reconstruction's partition of `parent` by a fresh copy with the
// classes of pg_temp.`classes` (joined by `join`, on the row's ctid) in `classification` and, with
// `save_source`, the old classification in `source_classification`. A fresh table rather than an
// UPDATE: the rows stay in their storage order (the lift reads them in it), no dead rows are left,
// and a table created in the transaction writes no WAL under wal_level = minimal. Indexes defined
// on the parent come back on ATTACH; the GiST index of aligned SfM points is made again.
void RewritePartition(sql::Connection& conn, const std::string& parent,
                      const std::string& partition_name, const std::string& classes,
                      const std::string& join, int64_t recon_id, bool save_source) {
  const std::string id = std::to_string(recon_id);
  const std::string table = conn.QuoteIdentifier(partition_name);
  const std::string fresh = conn.QuoteIdentifier(partition_name + "_classified");
  sql::Result columns = conn.Query(
      "SELECT attname FROM pg_attribute WHERE attrelid = $1::regclass AND attnum > 0 AND NOT "
      "attisdropped ORDER BY attnum",
      "geolift." + parent);
  std::string names, values;
  for (int i = 0; i < columns.Rows(); ++i) {
    const std::string name(columns.Text(i, 0));
    const std::string quoted = conn.QuoteIdentifier(name);
    names += (i ? ", " : "") + quoted;
    std::string value = "o." + quoted;
    if (name == "classification") value = "coalesce(t.classification, o.classification)";
    if (name == "source_classification" && save_source) value = "o.classification";
    values += (i ? ", " : "") + value;
  }
  const bool geom_index =
      conn.Query(
              "SELECT 1 FROM pg_indexes WHERE schemaname = 'geolift' AND tablename = $1 AND "
              "indexname = $2",
              partition_name, partition_name + "_geom_idx")
          .Rows() > 0;
  conn.Exec("CREATE TABLE " + fresh + " (LIKE " + conn.QuoteIdentifier(parent) +
            " INCLUDING DEFAULTS INCLUDING STORAGE INCLUDING CONSTRAINTS)");
  conn.Exec("ALTER TABLE " + fresh + " ADD CONSTRAINT " +
            conn.QuoteIdentifier(partition_name + "_recon") + " CHECK (recon_id = " + id + ")");
  conn.Exec("INSERT INTO " + fresh + " (" + names + ") SELECT " + values + " FROM " + table +
            " o LEFT JOIN pg_temp." + conn.QuoteIdentifier(classes) + " t ON " + join +
            " ORDER BY o.ctid");
  conn.Exec("DROP TABLE " + table);
  conn.Exec("ALTER TABLE " + fresh + " RENAME TO " + table);
  conn.Exec("ALTER TABLE " + table + " ALTER COLUMN recon_id SET DEFAULT " + id);
  conn.Exec("ALTER TABLE " + conn.QuoteIdentifier(parent) + " ATTACH PARTITION " + table +
            " FOR VALUES IN (" + id + ")");
  if (geom_index) {
    conn.Exec("CREATE INDEX " + conn.QuoteIdentifier(partition_name + "_geom_idx") + " ON " +
              table + " USING gist (geom)");
  }
}

// Patches: geolift's classes, a byte per point (0.6 MB for 640,000 points), written into a fresh
// partition of point_patch_classes that replaces the reconstruction's old one (no WAL under
// wal_level = minimal, no dead rows); the source's classes stay in point_patches as ingested.
void StorePatches(sql::Connection& conn, const ReconInfo& recon, const LoadedPoints& points,
                  const std::vector<uint8_t>& classes) {
  const std::string id = std::to_string(recon.id);
  const std::string table = conn.QuoteIdentifier("point_patch_classes_" + id);
  const std::string fresh = conn.QuoteIdentifier("point_patch_classes_" + id + "_new");
  conn.Exec("CREATE TABLE " + fresh +
            " (LIKE point_patch_classes INCLUDING STORAGE, CHECK (recon_id = " + id + "))");
  {
    sql::BinaryCopyWriter copy(conn, "COPY " + fresh +
                                         " (recon_id, patch, classification) FROM STDIN (FORMAT "
                                         "binary)");
    size_t at = 0;
    for (const auto& [patch, count] : points.patches) {
      copy.BeginRow(3);
      copy.Int32(static_cast<int32_t>(recon.id));
      copy.Int32(patch);
      copy.Bytes(classes.data() + at, count);
      at += count;
    }
    copy.Finish();
  }
  conn.Exec("DROP TABLE IF EXISTS " + table);
  conn.Exec("ALTER TABLE " + fresh + " RENAME TO " + table);
  conn.Exec("ALTER TABLE point_patch_classes ATTACH PARTITION " + table + " FOR VALUES IN (" + id +
            ")");
}

void StoreRows(sql::Connection& conn, const ReconInfo& recon, const LoadedPoints& points,
               const std::vector<uint8_t>& classes, bool save_source) {
  conn.Exec(
      "DROP TABLE IF EXISTS pg_temp.classified_points; CREATE TEMP TABLE classified_points "
      "(tid tid NOT NULL, classification smallint NOT NULL) ON COMMIT DROP");
  {
    sql::BinaryCopyWriter copy(
        conn, "COPY pg_temp.classified_points (tid, classification) FROM STDIN (FORMAT binary)");
    for (size_t i = 0; i < classes.size(); ++i) {
      copy.BeginRow(2);
      copy.Bytes(points.row_tids[i].data(), 6);
      copy.Int16(classes[i]);
    }
    copy.Finish();
  }
  conn.Exec("ANALYZE pg_temp.classified_points");
  RewritePartition(conn, "sfm_point_rows", "sfm_points_" + std::to_string(recon.id),
                   "classified_points", "t.tid = o.ctid", recon.id, save_source);
}

nlohmann::json OptionsJson(const GroundFilterOptions& o) {
  return {{"cell_m", o.cell_m},
          {"slope", o.slope},
          {"max_window_m", o.max_window_m},
          {"elevation_threshold_m", o.elevation_threshold_m},
          {"elevation_scaling", o.elevation_scaling},
          {"seed_buffer_m", o.seed_buffer_m},
          {"building_buffer_m", o.building_buffer_m},
          {"building_min_height_m", o.building_min_height_m},
          {"vegetation_min_height_m", o.vegetation_min_height_m},
          {"mask_cell_m", o.mask_cell_m},
          {"facade_band_m", o.facade_band_m},
          {"facade_band_rise_m", o.facade_band_rise_m},
          {"camera_eye_height_m", o.camera_eye_height_m},
          {"camera_ground_max_m", o.camera_ground_max_m},
          {"camera_search_m", o.camera_search_m},
          {"camera_rise_m", o.camera_rise_m},
          {"camera_slope", o.camera_slope}};
}

nlohmann::json ClassesJson(const std::map<int, int64_t>& classes) {
  nlohmann::json out = {{"ground", 0}, {"building", 0}, {"unclassified", 0}};
  for (const auto& [code, n] : classes) out[AsprsClassName(code)] = n;
  return out;
}

}  // namespace

std::string AsprsClassName(int code) {
  switch (code) {
    case 0:
      return "never_classified";
    case 1:
      return "unclassified";
    case 2:
      return "ground";
    case 3:
      return "low_vegetation";
    case 4:
      return "medium_vegetation";
    case 5:
      return "high_vegetation";
    case 6:
      return "building";
    case 7:
      return "low_point";
    case 9:
      return "water";
    case 17:
      return "bridge_deck";
    default:
      return "class_" + std::to_string(code);
  }
}

ClassifyReport ClassifyReconstruction(sql::Connection& conn, const std::string& name,
                                      const ClassifyOptions& options) {
  options.Check();
  const auto t0 = std::chrono::steady_clock::now();
  const auto project = sql::LoadProject(conn);
  if (!project) Fail("the project has no CRS yet; ingest a map first");
  const ReconInfo recon = LoadRecon(conn, name);
  if (!recon.in_map && !recon.aligned) {
    Fail(
        "'{}' is not in the map frame yet: align it first (geolift align {} --gcp FILE.csv, or "
        "--from-georef), which classifies its points",
        name, name);
  }
  const Eigen::Vector2d origin =
      project->origin ? Eigen::Vector2d(project->origin->head<2>()) : Eigen::Vector2d::Zero();
  LoadedPoints points =
      recon.patches ? LoadPatches(conn, recon, name, origin) : LoadRows(conn, recon, origin);
  ClassifyReport report;
  report.name = name;
  report.recon_id = recon.id;
  report.points = static_cast<int64_t>(points.xyz.size());
  const bool has_classes = std::any_of(points.classification.begin(), points.classification.end(),
                                       [](int16_t c) { return c >= 0; });
  const bool source_state = has_classes && !recon.classified_by_geolift;
  // The source's own classes: those stored as they came, or those kept aside by an earlier run.
  const std::vector<int16_t>& source =
      source_state ? points.classification : points.source_classification;
  report.source_classes = Histogram(source);

  const bool keep = (source_state && !options.reclassify) ||
                    (recon.classified_by_geolift && !options.reclassify && !options.refresh);
  if (keep) {
    report.kept = source_state ? "source" : "geolift";
    report.classes = Histogram(points.classification);
    report.load_s = Since(t0);
    return report;
  }

  // The map over the points' extent.
  Eigen::Vector2d lo = Eigen::Vector2d::Zero(), hi = Eigen::Vector2d::Zero();
  if (!points.xyz.empty()) {
    lo = hi = points.xyz[0].head<2>();
    for (const auto& p : points.xyz) {
      lo = lo.cwiseMin(p.head<2>());
      hi = hi.cwiseMax(p.head<2>());
    }
  }
  ClassifyInput input;
  const Eigen::Vector2d margin = Eigen::Vector2d::Constant(options.filter.building_buffer_m + 1);
  input.buildings = LoadPolygons(conn, "building", lo - margin, hi + margin, origin, project->srid);
  input.water = LoadPolygons(conn, "water", lo - margin, hi + margin, origin, project->srid);
  input.vegetation = LoadPolygons(conn, "plants", lo - margin, hi + margin, origin, project->srid);
  report.buildings = static_cast<int64_t>(input.buildings.size());
  report.water = static_cast<int64_t>(input.water.size());
  report.vegetation = static_cast<int64_t>(input.vegetation.size());
  input.xyz = std::move(points.xyz);
  input.cameras = CameraCentres(conn, recon.id, origin);
  report.load_s = Since(t0);

  const auto t1 = std::chrono::steady_clock::now();
  GroundFilterOptions filter = options.filter;
  filter.ground_near_footprints = recon.in_map;  // lidar and clouds in map coordinates; not SfM
  const ClassifyResult result = ClassifyPoints(input, filter);
  report.filter_s = Since(t1);
  report.classified = true;
  report.ground_cells = result.ground_cells;
  report.ground_cameras = result.ground_cameras;
  report.band_points = result.band_points;
  report.object_cells = result.object_cells;
  report.cells = result.cells;
  if (!result.has_ground && report.points > 0)
    report.warnings.push_back("no cell could seed a ground surface: no point is ground");
  for (uint8_t c : result.classification) ++report.classes[c];
  if (!report.source_classes.empty())
    report.agreement_with_source = CompareGround(result.classification, source);

  const auto t2 = std::chrono::steady_clock::now();
  report.source_saved = source_state;
  if (recon.patches)
    StorePatches(conn, recon, points, result.classification);
  else
    StoreRows(conn, recon, points, result.classification, source_state);
  nlohmann::json record = ClassifyReportJson(report);
  record.erase("timings");
  conn.Query(
      "UPDATE point_classifications SET is_current = false WHERE recon_id = $1 AND is_current",
      recon.id);
  sql::Result inserted = conn.Query(
      "INSERT INTO point_classifications (recon_id, method, options, report, source_saved) VALUES "
      "($1, 'smrf-map', $2::jsonb, $3::jsonb, $4) RETURNING id",
      recon.id, OptionsJson(options.filter).dump(), record.dump(), report.source_saved);
  report.classification_id = inserted.Int(0, 0);
  report.store_s = Since(t2);
  spdlog::debug("classify {}: load {:.3f} s, filter {:.3f} s, store {:.3f} s", name, report.load_s,
                report.filter_s, report.store_s);
  return report;
}

nlohmann::json ClassifyReportJson(const ClassifyReport& r) {
  nlohmann::json out = {{"name", r.name},
                        {"points", r.points},
                        {"classified", r.classified},
                        {"classes", ClassesJson(r.classes)}};
  if (r.kept) out["kept"] = *r.kept;
  if (!r.source_classes.empty()) out["source_classes"] = ClassesJson(r.source_classes);
  if (r.agreement_with_source) {
    out["agreement_with_source"] = r.agreement_with_source->share();
    out["agreement_points"] = r.agreement_with_source->compared;
  }
  if (r.classified) {
    out["source_saved"] = r.source_saved;
    out["map"] = {{"buildings", r.buildings}, {"water", r.water}, {"plants", r.vegetation}};
    out["grid"] = {{"cells", r.cells},
                   {"ground_cells", r.ground_cells},
                   {"object_cells", r.object_cells},
                   {"ground_cameras", r.ground_cameras},
                   {"facade_band_points", r.band_points}};
    out["filter_points_per_s"] = r.filter_s > 0 ? r.points / r.filter_s : 0.0;
  }
  if (r.classification_id) out["classification_id"] = *r.classification_id;
  out["timings"] = {{"load_s", r.load_s}, {"filter_s", r.filter_s}, {"store_s", r.store_s}};
  out["warnings"] = r.warnings;
  return out;
}

}  // namespace geolift::ingest
