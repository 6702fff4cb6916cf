#include "ingest/sfm_ingest.h"

#include <spdlog/spdlog.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string_view>

#include "core/error.h"
#include "core/hash.h"
#include "core/input_file.h"
#include "core/progress.h"
#include "ingest/crs.h"
#include "ingest/gis.h"
#include "ingest/point_descriptors.h"
#include "sql/locks.h"
#include "sql/point_descriptors.h"
#include "sql/project.h"
#include "sql/project_crs.h"

namespace fs = std::filesystem;

namespace geolift::ingest {

void SfmIngestOptions::Check() const {
  if (path.empty()) FailUsage("no input path given");
  if (name.empty()) FailUsage("--name is required: the reconstruction's name in the project");
  if (name.size() > 200) FailUsage("--name: at most 200 characters");
  for (unsigned char c : name) {
    if (c < 0x20 || c == 0x7f) FailUsage("--name: control characters are not allowed");
  }
  if (!IsValidUtf8(name)) FailUsage("--name: not valid UTF-8");
  if (crs) ParseEpsgCode(*crs);
  if (batch_points == 0) FailUsage("the point batch size must be positive");
  if (database && !descriptors) FailUsage("--database and --no-descriptors: give one or the other");
  if (database && format != SfmFormat::kAuto && format != SfmFormat::kColmap)
    FailUsage("--database: only a COLMAP model has a database.db");
}

namespace {

struct Bounds {
  Eigen::Vector3d min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d max = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  void Add(const Eigen::Vector3d& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
  bool empty() const { return !(min.x() <= max.x()); }
};

void CopyCameras(sql::Connection& conn, int64_t recon_id, const Reconstruction& rec) {
  sql::BinaryCopyWriter copy(conn,
                             "COPY sfm_cameras (recon_id, camera_id, model, width, height, params) "
                             "FROM STDIN (FORMAT binary)");
  for (const SfmCamera& c : rec.cameras) {
    copy.BeginRow(6);
    copy.Int32(static_cast<int32_t>(recon_id));
    copy.Int64(c.camera_id);
    copy.Text(c.model);
    if (c.width)
      copy.Int32(*c.width);
    else
      copy.Null();
    if (c.height)
      copy.Int32(*c.height);
    else
      copy.Null();
    copy.Float8Array(c.params);
  }
  copy.Finish();
}

void CopyImages(sql::Connection& conn, int64_t recon_id, const Reconstruction& rec) {
  sql::BinaryCopyWriter copy(
      conn,
      "COPY sfm_images (recon_id, image_id, name, camera_id, qw, qx, qy, qz, "
      "tx, ty, tz, gps_lat, gps_lon, gps_alt) FROM STDIN (FORMAT binary)");
  for (const SfmImage& im : rec.images) {
    copy.BeginRow(14);
    copy.Int32(static_cast<int32_t>(recon_id));
    copy.Int64(im.image_id);
    copy.Text(im.name);
    copy.Int64(im.camera_id);
    const Eigen::Quaterniond& q = im.cam_from_world_rotation;
    copy.Float8(q.w());
    copy.Float8(q.x());
    copy.Float8(q.y());
    copy.Float8(q.z());
    const Eigen::Vector3d& t = im.cam_from_world_translation;
    copy.Float8(t.x());
    copy.Float8(t.y());
    copy.Float8(t.z());
    if (im.gps_lat_lon_alt) {
      copy.Float8(im.gps_lat_lon_alt->x());
      copy.Float8(im.gps_lat_lon_alt->y());
      copy.Float8(im.gps_lat_lon_alt->z());
    } else {
      copy.Null();
      copy.Null();
      copy.Null();
    }
  }
  copy.Finish();
}

void CopyObservations(sql::Connection& conn, const std::string& table, const Reconstruction& rec) {
  // recon_id comes from the partition's default.
  sql::BinaryCopyWriter copy(conn, "COPY " + conn.QuoteIdentifier(table) +
                                       " (image_id, point2d_idx, x_px, y_px, point_id) "
                                       "FROM STDIN (FORMAT binary, FREEZE)");
  for (const SfmObservation& o : rec.observations) {
    copy.BeginRow(5);
    copy.Int64(o.image_id);
    copy.Int32(o.point2d_idx);
    copy.Float8(o.x_px);
    copy.Float8(o.y_px);
    copy.Int64(o.point_id);
  }
  copy.Finish();
}

// The transformation of a cloud's map coordinates to the project CRS; null when the cloud is in
// the project CRS already (a compound CRS whose horizontal part is the project CRS keeps its
// heights as they are).
TransformPtr CloudToProject(const OGRSpatialReference& cloud_srs, int project_srid,
                            const std::string& what) {
  SrsPtr project_srs = SrsFromEpsg(project_srid);
  SrsPtr horizontal = CloneSrs(cloud_srs);
  if (horizontal->IsCompound()) horizontal->StripVertical();
  if (HorizontalEpsg(*horizontal) == project_srid) return nullptr;
  return MakeTransform(cloud_srs, *project_srs, what);
}

// The EPSG code of `srs` as a whole when it is a compound (horizontal + vertical) CRS with one
// (EPSG:7415, RD New + NAP height); nullopt for 2D CRSs and compound ones without a code.
std::optional<int> CompoundEpsg(const OGRSpatialReference& srs) {
  if (!srs.IsCompound()) return std::nullopt;
  GdalErrorCapture capture;
  SrsPtr copy = CloneSrs(srs);
  const char* name = copy->GetAuthorityName(nullptr);
  const char* code = copy->GetAuthorityCode(nullptr);
  if (!name || !code) {
    if (copy->AutoIdentifyEPSG() != OGRERR_NONE) return std::nullopt;
    name = copy->GetAuthorityName(nullptr);
    code = copy->GetAuthorityCode(nullptr);
  }
  if (name && code && std::string_view(name) == "EPSG") return std::atoi(code);
  return std::nullopt;
}

// A cloud kept in the project CRS whose CRS is compound (EPSG:7415 over EPSG:28992) has its
// heights in that compound CRS: the project records it (the first one; another is a warning).
void RecordHeightCrs(sql::Connection& conn, const OGRSpatialReference& cloud_srs,
                     const std::string& what) {
  const std::optional<int> compound = CompoundEpsg(cloud_srs);
  if (!compound) return;
  const std::string crs = "EPSG:" + std::to_string(*compound);
  const std::string in_force = sql::RecordProjectCrs3d(conn, crs);
  if (in_force != crs) {
    spdlog::warn("{}: its heights are in {}, but the project's heights are in {} (kept)", what, crs,
                 in_force);
  }
}

// Reprojects a batch in place (when `to_project` is set) and checks that every point is finite.
class BatchReprojector {
 public:
  BatchReprojector(OGRCoordinateTransformation* to_project, const fs::path& path)
      : to_project_(to_project), path_(path) {}

  void operator()(std::vector<SfmPoint>& batch) {
    if (to_project_) {
      const size_t n = batch.size();
      xs_.resize(n);
      ys_.resize(n);
      zs_.resize(n);
      ok_.resize(n);
      for (size_t i = 0; i < n; ++i) {
        xs_[i] = batch[i].xyz.x();
        ys_[i] = batch[i].xyz.y();
        zs_[i] = batch[i].xyz.z();
      }
      if (!to_project_->Transform(static_cast<int>(n), xs_.data(), ys_.data(), zs_.data(),
                                  ok_.data())) {
        for (size_t i = 0; i < n; ++i) {
          if (!ok_[i]) {
            Fail("{}: point {} cannot be reprojected to the project CRS", path_.string(),
                 batch[i].point_id);
          }
        }
      }
      for (size_t i = 0; i < n; ++i) batch[i].xyz = {xs_[i], ys_[i], zs_[i]};
    }
    for (const SfmPoint& p : batch) {
      if (!p.xyz.allFinite()) {
        Fail("{}: point {} has a non-finite coordinate", path_.string(), p.point_id);
      }
    }
  }

 private:
  OGRCoordinateTransformation* to_project_;
  const fs::path& path_;
  std::vector<double> xs_, ys_, zs_;
  std::vector<int> ok_;
};

// Reads the reconstruction's points a batch at a time, reprojected (when `to_project` is set) and
// checked, with progress: `store(batch)` for each, then `on_points`. Returns the number of points.
template <typename F>
int64_t ForEachPointBatch(Reconstruction& rec, OGRCoordinateTransformation* to_project,
                          const SfmIngestOptions& options, const PointBatchSink& on_points,
                          F&& store) {
  const std::optional<uint64_t> total = rec.points->TotalHint();
  Progress progress("ingest " + options.name, total.value_or(0), "points");
  std::vector<SfmPoint> batch;
  batch.reserve(options.batch_points);
  BatchReprojector reproject(to_project, options.path);
  int64_t count = 0;
  while (true) {
    batch.clear();
    if (rec.points->Read(batch, options.batch_points) == 0) break;
    reproject(batch);
    store(batch);
    if (on_points) on_points(batch, total.value_or(0));
    count += static_cast<int64_t>(batch.size());
    progress.Set(static_cast<uint64_t>(count));
  }
  return count;
}

// Streams the points into the reconstruction's partition; reprojects them when `to_project` is set.
int64_t CopyPoints(sql::Connection& conn, const std::string& table, Reconstruction& rec,
                   OGRCoordinateTransformation* to_project, const SfmIngestOptions& options,
                   const PointBatchSink& on_points, Bounds& bounds) {
  if (!rec.points) return 0;
  // Narrow rows load faster: recon_id comes from the partition's default, and a point cloud sends
  // no SfM fields (error, track) while an SfM model sends no lidar fields.
  const bool cloud = rec.images.empty();
  sql::BinaryCopyWriter copy(conn,
                             "COPY " + conn.QuoteIdentifier(table) +
                                 (cloud ? " (point_id, x, y, z, rgb, classification, intensity)"
                                        : " (point_id, x, y, z, rgb, error, track_length)") +
                                 " FROM STDIN (FORMAT binary, FREEZE)",
                             /*background_send=*/true);
  const int64_t count =
      ForEachPointBatch(rec, to_project, options, on_points, [&](const auto& batch) {
        for (const SfmPoint& p : batch) {
          bounds.Add(p.xyz);
          copy.BeginRow(7);
          copy.Int64(p.point_id);
          copy.Float8(p.xyz.x());
          copy.Float8(p.xyz.y());
          copy.Float8(p.xyz.z());
          if (p.rgb) {
            copy.Int32(((*p.rgb)[0] << 16) | ((*p.rgb)[1] << 8) | (*p.rgb)[2]);
          } else {
            copy.Null();
          }
          if (cloud) {
            if (p.classification)
              copy.Int16(*p.classification);
            else
              copy.Null();
            if (p.intensity)
              copy.Int32(*p.intensity);
            else
              copy.Null();
          } else {
            if (p.error && std::isfinite(*p.error))
              copy.Float4(*p.error);
            else
              copy.Null();
            copy.Int32(p.track_length);
          }
        }
      });
  copy.Finish();
  return count;
}

// Streams a cloud in map coordinates into its partition of point_patches: up to kPatchPoints
// consecutive points per row (a new patch also starts where the point ids stop running on or the
// attributes a point carries change, so that nothing is lost).
constexpr size_t kPatchPoints = 200;

static_assert(std::endian::native == std::endian::little, "patches are written little-endian");
template <typename T>
void PutLe(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

int64_t CopyPatches(sql::Connection& conn, const std::string& table, Reconstruction& rec,
                    OGRCoordinateTransformation* to_project, const SfmIngestOptions& options,
                    const PointBatchSink& on_points, Bounds& bounds) {
  if (!rec.points) return 0;
  sql::BinaryCopyWriter copy(conn,
                             "COPY " + conn.QuoteIdentifier(table) +
                                 " (patch, first_point_id, point_count, min_x, min_y, max_x, "
                                 "max_y, xyz, classification, intensity, rgb) FROM STDIN (FORMAT "
                                 "binary, FREEZE)",
                             /*background_send=*/true);
  int32_t patches = 0;
  std::string xyz, cls, intensity, rgb;
  auto signature = [](const SfmPoint& p) {
    return (p.classification ? 1 : 0) | (p.intensity ? 2 : 0) | (p.rgb ? 4 : 0);
  };
  auto emit = [&](const SfmPoint* first, size_t n) {
    const int sig = signature(*first);
    xyz.clear();
    cls.clear();
    intensity.clear();
    rgb.clear();
    xyz.push_back(1);
    PutLe<uint32_t>(xyz, 4u | 0x80000000u);  // MultiPoint Z (EWKB flag)
    PutLe<uint32_t>(xyz, static_cast<uint32_t>(n));
    Bounds box;
    for (size_t k = 0; k < n; ++k) {
      const SfmPoint& p = first[k];
      xyz.push_back(1);
      PutLe<uint32_t>(xyz, 1u | 0x80000000u);
      PutLe<double>(xyz, p.xyz.x());
      PutLe<double>(xyz, p.xyz.y());
      PutLe<double>(xyz, p.xyz.z());
      box.Add(p.xyz);
      if (sig & 1) cls.push_back(static_cast<char>(*p.classification));
      if (sig & 2) PutLe<uint16_t>(intensity, *p.intensity);
      if (sig & 4) {
        for (uint8_t c : *p.rgb) rgb.push_back(static_cast<char>(c));
      }
    }
    copy.BeginRow(11);
    copy.Int32(patches++);
    copy.Int64(first->point_id);
    copy.Int32(static_cast<int32_t>(n));
    copy.Float8(box.min.x());
    copy.Float8(box.min.y());
    copy.Float8(box.max.x());
    copy.Float8(box.max.y());
    copy.Bytes(xyz.data(), xyz.size());
    for (const auto& [column, bit] : {std::pair{&cls, 1}, {&intensity, 2}, {&rgb, 4}}) {
      if (sig & bit)
        copy.Bytes(column->data(), column->size());
      else
        copy.Null();
    }
  };
  std::vector<SfmPoint> pending;  // the open patch
  pending.reserve(kPatchPoints);
  const int64_t count =
      ForEachPointBatch(rec, to_project, options, on_points, [&](const auto& batch) {
        for (const SfmPoint& p : batch) {
          bounds.Add(p.xyz);
          if (!pending.empty() &&
              (pending.size() == kPatchPoints || p.point_id != pending.back().point_id + 1 ||
               signature(p) != signature(pending.back()))) {
            emit(pending.data(), pending.size());
            pending.clear();
          }
          pending.push_back(p);
        }
      });
  if (!pending.empty()) emit(pending.data(), pending.size());
  copy.Finish();
  return count;
}

// COLMAP: the points' descriptors from the model's database.db (the one named, or the one found
// beside the model), stored in the ingest's transaction.
std::optional<SfmDescriptorReport> IngestDescriptors(sql::Connection& conn, int64_t recon_id,
                                                     const Reconstruction& rec,
                                                     const SfmIngestOptions& options) {
  if (!options.descriptors) return std::nullopt;
  if (rec.format != "colmap") {
    if (options.database)
      Fail("{}: a {} model, which has no COLMAP database: --database is for COLMAP models",
           options.path.string(), rec.format);
    return std::nullopt;
  }
  std::optional<fs::path> database = options.database;
  if (database) {
    RequireRegularFile(*database);
  } else {
    database = FindColmapDatabase(options.path, rec.model_dir);
    if (!database) {
      spdlog::info(
          "{}: no database.db beside the model: its points get no descriptors (--database FILE "
          "names one; geolift features {} --images DIR computes them)",
          options.path.string(), options.name);
      return std::nullopt;
    }
  }
  spdlog::info("descriptors: reading {}", database->string());
  SfmDescriptorReport report;
  report.database = fs::absolute(*database).lexically_normal().string();
  CheckUtf8Text(report.database, "the file name", database->string());
  const sql::PointDescriptors points =
      DescriptorsFromColmapDatabase(rec, *database, report.averaged);
  sql::DescriptorSetInfo info;
  info.source = "colmap-database";
  info.source_path = report.database;
  info.descriptor_count = report.averaged;
  sql::StorePointDescriptors(conn, recon_id, points, info);
  report.points = static_cast<int64_t>(points.size());
  return report;
}

// The source path and the image names go into text columns: they must be UTF-8 without NUL.
void CheckNames(const Reconstruction& rec, const fs::path& path) {
  const std::string where = path.string();
  CheckUtf8Text(fs::absolute(path).lexically_normal().string(), "the file name", where);
  for (const SfmImage& im : rec.images)
    CheckUtf8Text(im.name, fmt::format("image {}: its name", im.image_id), where);
}

}  // namespace

SfmIngestReport IngestSfm(sql::Connection& conn, const SfmIngestOptions& options,
                          const PointBatchSink& on_points) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  if (!fs::exists(options.path)) Fail("{}: no such file or directory", options.path.string());
  RequireRegularFileOrDirectory(options.path);
  auto phase = [&, last = start](const char* what) mutable {
    const auto now = std::chrono::steady_clock::now();
    spdlog::debug("ingest sfm: {} took {:.3f} s", what,
                  std::chrono::duration<double>(now - last).count());
    last = now;
  };
  Reconstruction rec = ReadReconstruction(options.path, options.format);
  phase("reading the model (points stream later)");
  CheckNames(rec, options.path);
  SfmIngestReport report;
  report.name = options.name;
  report.format = rec.format;
  report.warnings = rec.warnings;
  for (const auto& w : rec.warnings) spdlog::warn("{}", w);  // readers name the file
  // Hashing in a thread beside the load was tried: on two cores it slows the load more than it
  // saves, so it runs first.
  const std::string hash = ContentHashOfFiles(rec.source_files);
  phase("hashing the source");
  const std::string source = fs::absolute(options.path).lexically_normal().string();

  // Same name or same content: refuse, or replace. Concurrent ingests take turns from here (the
  // second then finds the first's reconstruction, and its project CRS).
  sql::LockProjectCreation(conn);
  sql::Result earlier = conn.Query(
      "SELECT id, name, content_hash = $1 FROM reconstructions WHERE content_hash = $1 OR name = "
      "$2 "
      "ORDER BY id",
      hash, options.name);
  if (earlier.Rows() > 0) {
    if (!options.replace) {
      if (earlier.Text(0, 1) == options.name) {
        Fail(
            "a reconstruction named '{}' exists already (id {}); use --replace to swap it, or "
            "another --name",
            options.name, earlier.Int(0, 0));
      }
      Fail("{}: this content was ingested before as '{}' (id {}); use --replace to swap it",
           options.path.string(), earlier.Text(0, 1), earlier.Int(0, 0));
    }
    report.replaced_id = earlier.Int(0, 0);
    for (int i = 0; i < earlier.Rows(); ++i) {
      conn.Query("DELETE FROM reconstructions WHERE id = $1", earlier.Int(i, 0));
    }
  }

  // Map coordinates: --crs, or a CRS the file declares.
  std::optional<std::string> crs_text = options.crs;
  if (!crs_text && rec.declared_crs) {
    crs_text = rec.declared_crs;
    spdlog::info("{}: the file declares its CRS; its points are taken as map coordinates",
                 options.path.string());
  }
  TransformPtr to_project;
  if (crs_text) {
    SrsPtr cloud_srs = SrsFromUserText(*crs_text);
    auto project = sql::LoadProject(conn);
    if (!project) {
      const std::optional<int> epsg = HorizontalEpsg(*cloud_srs);
      if (!epsg)
        Fail("{}: its CRS has no EPSG code; set the project CRS first with geolift init --crs",
             options.path.string());
      InitProject(conn, *epsg);
      project = sql::LoadProject(conn);
      spdlog::info("project CRS set to {} from {}", project->crs, options.path.string());
    }
    to_project = CloudToProject(*cloud_srs, project->srid, options.path.string());
    if (!to_project) RecordHeightCrs(conn, *cloud_srs, options.path.string());
    report.crs = DescribeSrs(*cloud_srs);
    if (report.crs->size() > 40) report.crs = "custom";
  }

  nlohmann::json metadata = nlohmann::json::object();
  if (!rec.warnings.empty()) metadata["warnings"] = rec.warnings;
  sql::Result inserted = conn.Query(
      "INSERT INTO reconstructions (name, format, source_path, content_hash, crs, reference_lat, "
      "reference_lon, reference_alt, metadata) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9::jsonb) "
      "RETURNING id",
      options.name, rec.format, source, hash, report.crs,
      rec.reference_lla ? std::optional<double>(rec.reference_lla->latitude_deg) : std::nullopt,
      rec.reference_lla ? std::optional<double>(rec.reference_lla->longitude_deg) : std::nullopt,
      rec.reference_lla ? std::optional<double>(rec.reference_lla->altitude_m) : std::nullopt,
      metadata.dump());
  report.recon_id = inserted.Int(0, 0);
  const std::string id = std::to_string(report.recon_id);
  const std::string points_table = "sfm_points_" + id;
  const std::string observations_table = "sfm_observations_" + id;
  // Partitions created in this transaction: COPY FREEZE, and no WAL with wal_level = minimal.
  // A cloud in map coordinates (lidar) is stored in patches, anything else a row per point.
  const bool patches = report.crs.has_value() && rec.images.empty() && rec.observations.empty();
  const std::string patches_table = "point_patches_" + id;
  conn.Exec("CREATE TABLE " + conn.QuoteIdentifier(patches ? patches_table : points_table) +
            " PARTITION OF " + (patches ? "point_patches" : "sfm_point_rows") + " FOR VALUES IN (" +
            id + ")");
  conn.Exec("ALTER TABLE " + conn.QuoteIdentifier(patches ? patches_table : points_table) +
            " ALTER COLUMN recon_id SET DEFAULT " + id);
  if (patches) {
    conn.Query("UPDATE reconstructions SET point_storage = 'patches' WHERE id = $1",
               report.recon_id);
  }
  conn.Exec("CREATE TABLE " + conn.QuoteIdentifier(observations_table) +
            " PARTITION OF sfm_observations FOR VALUES IN (" + id + ")");
  conn.Exec("ALTER TABLE " + conn.QuoteIdentifier(observations_table) +
            " ALTER COLUMN recon_id SET DEFAULT " + id);

  phase("checks and partitions");
  if (!rec.cameras.empty()) CopyCameras(conn, report.recon_id, rec);
  if (!rec.images.empty()) CopyImages(conn, report.recon_id, rec);
  if (!rec.observations.empty()) CopyObservations(conn, observations_table, rec);
  phase("cameras, images, observations");
  report.descriptors = IngestDescriptors(conn, report.recon_id, rec, options);
  phase("descriptors");
  Bounds bounds;
  report.points =
      patches ? CopyPatches(conn, patches_table, rec, to_project.get(), options, on_points, bounds)
              : CopyPoints(conn, points_table, rec, to_project.get(), options, on_points, bounds);
  phase("points");
  report.cameras = static_cast<int64_t>(rec.cameras.size());
  report.images = static_cast<int64_t>(rec.images.size());
  report.observations = static_cast<int64_t>(rec.observations.size());

  std::optional<double> bmin[3], bmax[3];
  if (!bounds.empty()) {
    for (int k = 0; k < 3; ++k) {
      bmin[k] = bounds.min[k];
      bmax[k] = bounds.max[k];
    }
  }
  conn.Query(
      "UPDATE reconstructions SET camera_count = $2, image_count = $3, point_count = $4, "
      "observation_count = $5, min_x = $6, min_y = $7, min_z = $8, max_x = $9, max_y = $10, "
      "max_z = $11 WHERE id = $1",
      report.recon_id, report.cameras, report.images, report.points, report.observations, bmin[0],
      bmin[1], bmin[2], bmax[0], bmax[1], bmax[2]);
  if (report.crs && !bounds.empty()) {
    sql::EnsureProjectOrigin(conn, sql::RoundedOrigin((bounds.min + bounds.max) / 2));
  }
  // No ANALYZE here: it would add ~30 ms per million points to every ingest; autovacuum analyzes
  // the new partition shortly after the commit.
  report.read_and_load_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace geolift::ingest
