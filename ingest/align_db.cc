#include "ingest/align_db.h"

#include <spdlog/spdlog.h>

#include <GeographicLib/LocalCartesian.hpp>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <random>

#include "core/camera_file.h"
#include "core/error.h"
#include "ingest/crs.h"
#include "ingest/gdal_util.h"
#include "sql/posed_images.h"
#include "sql/project.h"

namespace fs = std::filesystem;

namespace geolift::ingest {

void AlignRequest::Check() const {
  if (name.empty()) FailUsage("name the reconstruction to align");
  if (gcp.has_value() == from_georef)
    FailUsage("give exactly one of --gcp FILE.csv and --from-georef");
  if (gps && !from_georef) FailUsage("--gps goes with --from-georef");
  if (images_dir && !from_georef) FailUsage("--images goes with --from-georef");
  options.Check();
}

namespace {

struct ReconRow {
  int64_t id = 0;
  std::string name;
  std::string source_path;
  std::optional<std::string> crs;
  std::optional<Eigen::Vector3d> reference_lla;
  int64_t points = 0;
};

ReconRow LoadRecon(sql::Connection& conn, const std::string& name) {
  sql::Result r = conn.Query(
      "SELECT id, name, source_path, crs, reference_lat, reference_lon, reference_alt, point_count "
      "FROM reconstructions WHERE name = $1",
      name);
  if (r.Rows() == 0) {
    sql::Result all = conn.Exec("SELECT string_agg(name, ', ' ORDER BY id) FROM reconstructions");
    Fail("no reconstruction named '{}' (there are: {})", name,
         all.IsNull(0, 0) ? "none" : std::string(all.Text(0, 0)));
  }
  ReconRow row;
  row.id = r.Int(0, 0);
  row.name = std::string(r.Text(0, 1));
  row.source_path = std::string(r.Text(0, 2));
  row.crs = r.OptText(0, 3);
  if (!r.IsNull(0, 4))
    row.reference_lla = Eigen::Vector3d(r.Double(0, 4), r.Double(0, 5), r.Double(0, 6));
  row.points = r.Int(0, 7);
  return row;
}

struct ImageRow {
  int64_t image_id = 0;
  std::string name;
  int64_t camera_id = 0;
  Rigid3d cam_from_sfm;
  std::optional<Eigen::Vector3d> gps_lla;
};

std::vector<ImageRow> LoadImages(sql::Connection& conn, int64_t recon_id) {
  sql::Result r = conn.Query(
      "SELECT image_id, name, camera_id, qw, qx, qy, qz, tx, ty, tz, gps_lat, gps_lon, gps_alt "
      "FROM sfm_images WHERE recon_id = $1 ORDER BY image_id",
      recon_id);
  std::vector<ImageRow> out;
  for (int i = 0; i < r.Rows(); ++i) {
    ImageRow im;
    im.image_id = r.Int(i, 0);
    im.name = std::string(r.Text(i, 1));
    im.camera_id = r.Int(i, 2);
    im.cam_from_sfm.rotation =
        Eigen::Quaterniond(r.Double(i, 3), r.Double(i, 4), r.Double(i, 5), r.Double(i, 6))
            .normalized();
    im.cam_from_sfm.translation = {r.Double(i, 7), r.Double(i, 8), r.Double(i, 9)};
    if (!r.IsNull(i, 10))
      im.gps_lla =
          Eigen::Vector3d(r.Double(i, 10), r.Double(i, 11), r.OptDouble(i, 12).value_or(0));
    out.push_back(im);
  }
  return out;
}

std::vector<Eigen::Vector3d> LoadPointSample(sql::Connection& conn, int64_t recon_id,
                                             int64_t count) {
  const int64_t step = std::max<int64_t>(1, count / 50000);
  sql::Result r =
      conn.Query("SELECT x, y, z FROM sfm_point_rows WHERE recon_id = $1 AND point_id % $2 = 0",
                 recon_id, step);
  std::vector<Eigen::Vector3d> out;
  out.reserve(r.Rows());
  for (int i = 0; i < r.Rows(); ++i)
    out.emplace_back(r.Double(i, 0), r.Double(i, 1), r.Double(i, 2));
  return out;
}

// Latitude, longitude (degrees), height (metres) to project CRS coordinates; the height is kept.
class GeoToMap {
 public:
  explicit GeoToMap(int project_srid)
      : geographic_(SrsFromEpsg(4979)),
        project_(SrsFromEpsg(project_srid)),
        transform_(MakeTransform(*geographic_, *project_, "GPS positions")) {}
  Eigen::Vector3d operator()(const Eigen::Vector3d& lat_lon_h) const {
    double x = lat_lon_h.y(), y = lat_lon_h.x(), z = lat_lon_h.z();
    if (transform_ && !transform_->Transform(1, &x, &y, &z)) {
      Fail("cannot project ({}, {}) into the project CRS", lat_lon_h.x(), lat_lon_h.y());
    }
    return {x, y, lat_lon_h.z()};
  }

 private:
  SrsPtr geographic_, project_;
  TransformPtr transform_;
};

// The similarity that best matches the nonlinear local-ENU -> map mapping over the reconstruction.
Alignment AlignFromReferenceLla(const Eigen::Vector3d& lla, const std::vector<ImageRow>& images,
                                const std::vector<Eigen::Vector3d>& points,
                                const GeoToMap& to_map) {
  const GeographicLib::LocalCartesian enu(lla.x(), lla.y(), lla.z());
  std::vector<Eigen::Vector3d> sample;
  for (const ImageRow& im : images) sample.push_back(im.cam_from_sfm.Origin());
  const size_t step = std::max<size_t>(1, points.size() / 5000);
  for (size_t i = 0; i < points.size(); i += step) sample.push_back(points[i]);
  // The corners of the bounding box pin the fit over the whole extent.
  if (!sample.empty()) {
    Eigen::Vector3d lo = sample[0], hi = sample[0];
    for (const auto& p : sample) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    for (int c = 0; c < 8; ++c)
      sample.emplace_back(c & 1 ? hi.x() : lo.x(), c & 2 ? hi.y() : lo.y(),
                          c & 4 ? hi.z() : lo.z());
  }
  if (sample.size() < 3) {
    sample = {{0, 0, 0}, {100, 0, 0}, {0, 100, 0}, {0, 0, 100}};
  }
  std::vector<Eigen::Vector3d> mapped;
  for (const auto& p : sample) {
    double lat, lon, h;
    enu.Reverse(p.x(), p.y(), p.z(), lat, lon, h);
    mapped.push_back(to_map({lat, lon, h}));
  }
  Alignment out;
  out.method = "georef-lla";
  out.map_from_sfm = EstimateSim3(sample, mapped);
  double sum2 = 0, worst = 0;
  for (size_t i = 0; i < sample.size(); ++i) {
    const double e = (out.map_from_sfm * sample[i] - mapped[i]).norm();
    sum2 += e * e;
    worst = std::max(worst, e);
  }
  out.rms_m = std::sqrt(sum2 / sample.size());
  out.details["reference_lla"] = {lla.x(), lla.y(), lla.z()};
  out.details["samples"] = sample.size();
  out.details["max_departure_m"] = worst;
  out.details["note"] =
      "the reconstruction's frame is east-north-up at reference_lla (GeographicLib "
      "LocalCartesian); "
      "rms_m is how far that frame departs from a similarity of the project CRS over the site";
  return out;
}

// A robust similarity of camera centres to their GPS positions: least median of squares over
// triplets, then least squares on the inliers.
Alignment AlignFromGps(const std::vector<Eigen::Vector3d>& centres_sfm,
                       const std::vector<Eigen::Vector3d>& gps_map, std::vector<bool>& used) {
  const size_t n = centres_sfm.size();
  if (n < 3) Fail("{} camera(s) with GPS: at least 3 are needed for a similarity", n);
  auto residuals_of = [&](const Sim3d& s) {
    std::vector<double> r(n);
    for (size_t i = 0; i < n; ++i) r[i] = (s * centres_sfm[i] - gps_map[i]).norm();
    return r;
  };
  Sim3d best = EstimateSim3(centres_sfm, gps_map);
  if (n >= 4) {
    double best_median = std::numeric_limits<double>::infinity();
    std::mt19937_64 rng(42);
    std::vector<std::array<size_t, 3>> triplets;
    if (n <= 25) {
      for (size_t a = 0; a < n; ++a)
        for (size_t b = a + 1; b < n; ++b)
          for (size_t c = b + 1; c < n; ++c) triplets.push_back({a, b, c});
    } else {
      for (int k = 0; k < 2000; ++k) triplets.push_back({rng() % n, rng() % n, rng() % n});
    }
    for (const auto& t : triplets) {
      if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;
      const std::vector<Eigen::Vector3d> s = {centres_sfm[t[0]], centres_sfm[t[1]],
                                              centres_sfm[t[2]]};
      const std::vector<Eigen::Vector3d> d = {gps_map[t[0]], gps_map[t[1]], gps_map[t[2]]};
      const Eigen::Vector3d spread = SpreadSingularValues(s);
      if (!(spread[1] > 1e-3 * spread[0])) continue;
      const Sim3d model = EstimateSim3(s, d);
      std::vector<double> r = residuals_of(model);
      std::nth_element(r.begin(), r.begin() + n / 2, r.end());
      if (r[n / 2] < best_median) {
        best_median = r[n / 2];
        best = model;
      }
    }
  }
  // Inliers: within 2.5 robust standard deviations (and at least 1 m: consumer GPS is metres off).
  std::vector<double> r = residuals_of(best);
  std::vector<double> sorted = r;
  std::sort(sorted.begin(), sorted.end());
  const double sigma = 1.4826 * sorted[n / 2];
  const double threshold = std::max(2.5 * sigma, 1.0);
  std::vector<Eigen::Vector3d> s, d;
  used.assign(n, false);
  for (size_t i = 0; i < n; ++i) {
    if (r[i] <= threshold || n == 3) {
      used[i] = true;
      s.push_back(centres_sfm[i]);
      d.push_back(gps_map[i]);
    }
  }
  if (s.size() >= 3 && SpreadSingularValues(s)[1] > 1e-3 * SpreadSingularValues(s)[0])
    best = EstimateSim3(s, d);
  Alignment out;
  out.method = "georef-gps";
  out.map_from_sfm = best;
  double sum2 = 0;
  for (size_t i = 0; i < n; ++i) {
    if (used[i]) sum2 += (best * centres_sfm[i] - gps_map[i]).squaredNorm();
  }
  out.rms_m = std::sqrt(sum2 / std::max<size_t>(1, s.size()));
  out.details["inlier_threshold_m"] = threshold;
  return out;
}

// Replaces the partition of the reconstruction's points by one with the map-frame geometry filled
// in (a fresh table, so no dead rows and no WAL under wal_level = minimal), then indexes it.
int64_t PositionPoints(sql::Connection& conn, int64_t recon_id, const Sim3d& map_from_sfm,
                       int srid) {
  const std::string id = std::to_string(recon_id);
  const std::string table = conn.QuoteIdentifier("sfm_points_" + id);
  const std::string fresh = conn.QuoteIdentifier("sfm_points_" + id + "_aligned");
  const Eigen::Matrix3d m = map_from_sfm.scale * map_from_sfm.rotation;
  const Eigen::Vector3d& t = map_from_sfm.translation;
  conn.Exec("CREATE TABLE " + fresh + " (LIKE sfm_point_rows INCLUDING DEFAULTS)");
  conn.Exec("ALTER TABLE " + fresh + " ADD CONSTRAINT " +
            conn.QuoteIdentifier("sfm_points_" + id + "_recon") + " CHECK (recon_id = " + id + ")");
  sql::Result moved = conn.Query(
      "INSERT INTO " + fresh +
          " (recon_id, point_id, x, y, z, rgb, error, track_length, classification, intensity, "
          "source_classification, geom) "
          "SELECT recon_id, point_id, x, y, z, rgb, error, track_length, classification, "
          "intensity, source_classification, "
          "ST_SetSRID(ST_MakePoint($1 * x + $2 * y + $3 * z + $10, $4 * x + $5 * y + $6 * z + $11, "
          "$7 * x + $8 * y + $9 * z + $12), $13) FROM " +
          table,
      m(0, 0), m(0, 1), m(0, 2), m(1, 0), m(1, 1), m(1, 2), m(2, 0), m(2, 1), m(2, 2), t.x(), t.y(),
      t.z(), srid);
  conn.Exec("DROP TABLE " + table);
  conn.Exec("ALTER TABLE " + fresh + " RENAME TO " + table);
  conn.Exec("ALTER TABLE " + table + " ALTER COLUMN recon_id SET DEFAULT " + id);
  conn.Exec("ALTER TABLE sfm_point_rows ATTACH PARTITION " + table + " FOR VALUES IN (" + id + ")");
  conn.Exec("CREATE INDEX " + conn.QuoteIdentifier("sfm_points_" + id + "_geom_idx") + " ON " +
            table + " USING gist (geom)");
  return moved.Affected();
}

std::map<std::string, Eigen::Vector3d> GatherGps(const AlignRequest& request, const ReconRow& recon,
                                                 const std::vector<ImageRow>& images) {
  std::map<std::string, Eigen::Vector3d> gps;
  for (const ImageRow& im : images) {
    if (im.gps_lla) gps[im.name] = *im.gps_lla;
  }
  // EXIF of the image files: --images DIR, else an images/ folder beside the reconstruction.
  std::optional<fs::path> dir = request.images_dir;
  if (!dir) {
    const fs::path source(recon.source_path);
    for (const fs::path& candidate : {source.parent_path() / "images", source / "images",
                                      source.parent_path().parent_path() / "images"}) {
      if (fs::is_directory(candidate)) {
        dir = candidate;
        break;
      }
    }
  }
  if (dir) {
    for (const ImageRow& im : images) {
      const fs::path file = *dir / im.name;
      if (!gps.count(im.name) && fs::exists(file)) {
        if (auto g = ReadExifGps(file)) gps[im.name] = *g;
      }
    }
  }
  if (request.gps) {
    for (const auto& [name, lla] : ReadGpsCsv(*request.gps)) gps[name] = lla;
  }
  return gps;
}

// Stores report.alignment as the reconstruction's current alignment (earlier ones stay as
// history), poses its images in the map frame and gives its points their map-frame geometry.
void FinishAlignment(sql::Connection& conn, sql::Project project_row, const ReconRow& recon,
                     const std::vector<ImageRow>& images, AlignReport& report) {
  auto* project = &project_row;
  const Sim3d& s = report.alignment.map_from_sfm;
  std::string rotation = "{", translation = "{";
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) rotation += (r || c ? "," : "") + *sql::ToParam(s.rotation(r, c));
    translation += (r ? "," : "") + *sql::ToParam(s.translation[r]);
  }
  rotation += "}";
  translation += "}";
  nlohmann::json stored = report.alignment.details;
  nlohmann::json gcps = nlohmann::json::array();
  for (const GcpResidual& g : report.alignment.gcps) {
    auto optional = [](const std::optional<double>& v) {
      return v ? nlohmann::json(*v) : nlohmann::json();
    };
    gcps.push_back({{"line", g.line},
                    {"residual_m", {g.residual_m.x(), g.residual_m.y(), g.residual_m.z()}},
                    {"error_m", g.residual_m.norm()},
                    {"used", g.used},
                    {"leverage", g.leverage},
                    {"normalised_residual", optional(g.normalised_residual)},
                    {"p_value", optional(g.p_value)}});
  }
  stored["gcps"] = gcps;
  if (report.alignment.dropped_line) stored["dropped_line"] = *report.alignment.dropped_line;
  if (!report.alignment.warnings.empty()) stored["warnings"] = report.alignment.warnings;
  conn.Query("UPDATE alignments SET is_current = false WHERE recon_id = $1 AND is_current",
             recon.id);
  sql::Result inserted = conn.Query(
      "INSERT INTO alignments (recon_id, method, scale, rotation, translation, rms_m, report) "
      "VALUES ($1, $2, $3, $4::float8[], $5::float8[], $6, $7::jsonb) RETURNING id",
      recon.id, report.alignment.method, s.scale, rotation, translation, report.alignment.rms_m,
      stored.dump());
  report.alignment_id = inserted.Int(0, 0);

  // Posed images: every registered image whose camera geolift can project with.
  conn.Query("DELETE FROM posed_images WHERE recon_id = $1", recon.id);
  sql::Result cams = conn.Query(
      "SELECT camera_id, model, width, height, params FROM sfm_cameras WHERE recon_id = $1",
      recon.id);
  std::map<int64_t, std::optional<Camera>> cameras;
  for (int i = 0; i < cams.Rows(); ++i) {
    const auto model = CameraModelFromName(std::string(cams.Text(i, 1)));
    if (!model || cams.IsNull(i, 2) || cams.IsNull(i, 3)) {
      cameras[cams.Int(i, 0)] = std::nullopt;
      continue;
    }
    Camera c;
    c.model = *model;
    c.width = static_cast<int>(cams.Int(i, 2));
    c.height = static_cast<int>(cams.Int(i, 3));
    c.params = cams.DoubleArray(i, 4);
    cameras[cams.Int(i, 0)] = c;
  }
  if (!project->origin)
    project->origin =
        sql::EnsureProjectOrigin(conn, sql::RoundedOrigin(s * Eigen::Vector3d::Zero()));
  for (const ImageRow& im : images) {
    const auto& camera = cameras[im.camera_id];
    if (!camera) {
      report.skipped_images.push_back(im.name);
      continue;
    }
    PosedCamera posed;
    posed.name = im.name;
    posed.camera = *camera;
    posed.cam_from_map = TransformPose(im.cam_from_sfm, s);
    posed.crs = project->crs;
    sql::InsertPosedImage(conn, posed, "sfm:" + recon.name,
                          {recon.id, im.image_id, report.alignment_id}, true);
    ++report.posed_images;
  }
  if (!report.skipped_images.empty()) {
    spdlog::warn(
        "{} image(s) not posed: their camera model is not one geolift projects with, or their "
        "size is unknown (first: {})",
        report.skipped_images.size(), report.skipped_images.front());
  }
  report.points_positioned = PositionPoints(conn, recon.id, s, project->srid);
}

}  // namespace

std::optional<Eigen::Vector3d> ReadExifGps(const fs::path& image) {
  InitGdal();
  GdalErrorCapture capture;
  DatasetPtr ds(GDALDataset::Open(image.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) return std::nullopt;
  auto item = [&](const char* key) -> std::string {
    const char* v = ds->GetMetadataItem(key);
    return v ? v : "";
  };
  // EXIF rationals come as "(52) (31) (8.1)": degrees, minutes, seconds.
  auto dms = [](const std::string& text) -> std::optional<double> {
    std::vector<double> parts;
    for (size_t open = text.find('('); open != std::string::npos; open = text.find('(', open + 1)) {
      parts.push_back(std::strtod(text.c_str() + open + 1, nullptr));
    }
    if (parts.empty()) return std::nullopt;
    double value = parts[0];
    if (parts.size() > 1) value += parts[1] / 60.0;
    if (parts.size() > 2) value += parts[2] / 3600.0;
    return value;
  };
  auto lat = dms(item("EXIF_GPSLatitude"));
  auto lon = dms(item("EXIF_GPSLongitude"));
  if (!lat || !lon) return std::nullopt;
  if (item("EXIF_GPSLatitudeRef") == "S") *lat = -*lat;
  if (item("EXIF_GPSLongitudeRef") == "W") *lon = -*lon;
  double alt = dms(item("EXIF_GPSAltitude")).value_or(0.0);
  if (item("EXIF_GPSAltitudeRef") == "1" || item("EXIF_GPSAltitudeRef") == "0x01") alt = -alt;
  return Eigen::Vector3d(*lat, *lon, alt);
}

AlignReport AlignReconstruction(sql::Connection& conn, const AlignRequest& request) {
  request.Check();
  auto project = sql::LoadProject(conn);
  if (!project)
    Fail("the project has no CRS yet; ingest a map or run geolift init --crs EPSG:N first");
  const ReconRow recon = LoadRecon(conn, request.name);
  if (recon.crs) {
    Fail("'{}' was ingested in map coordinates ({}); it needs no alignment", recon.name,
         *recon.crs);
  }
  const std::vector<ImageRow> images = LoadImages(conn, recon.id);
  SfmFrameHints hints;
  for (const ImageRow& im : images) hints.cam_from_sfm.push_back(im.cam_from_sfm);
  hints.points_sfm = LoadPointSample(conn, recon.id, recon.points);

  AlignReport report;
  const GeoToMap to_map(project->srid);
  std::map<std::string, Eigen::Vector3d> gps;
  if (request.gcp) {
    const std::vector<Gcp> gcps = ReadGcpCsv(*request.gcp);  // its errors name the file
    try {
      report.alignment = AlignWithGcps(gcps, hints, request.options);
    } catch (const UsageError&) {
      throw;
    } catch (const Error& e) {
      Fail("{}: {}", request.gcp->string(), e.what());  // "the GCPs on lines 3 and 5 ..."
    }
  } else {
    gps = GatherGps(request, recon, images);
    if (recon.reference_lla) {
      report.alignment =
          AlignFromReferenceLla(*recon.reference_lla, images, hints.points_sfm, to_map);
    } else {
      std::vector<Eigen::Vector3d> centres, targets;
      for (const ImageRow& im : images) {
        if (auto it = gps.find(im.name); it != gps.end()) {
          centres.push_back(im.cam_from_sfm.Origin());
          targets.push_back(to_map(it->second));
        }
      }
      if (centres.empty()) {
        Fail(
            "'{}' has no geographic reference: no reference_lla, and none of its {} images has GPS "
            "(in "
            "the model, in EXIF, or in a --gps name,lat,lon,alt file)",
            recon.name, images.size());
      }
      std::vector<bool> used;
      report.alignment = AlignFromGps(centres, targets, used);
    }
  }
  // Per-camera GPS residuals against the alignment, whichever way it was found.
  for (const ImageRow& im : images) {
    auto it = gps.find(im.name);
    if (it == gps.end()) continue;
    CameraResidual c;
    c.image = im.name;
    c.gps_map = to_map(it->second);
    c.centre_map = report.alignment.map_from_sfm * im.cam_from_sfm.Origin();
    c.error_m = (c.centre_map - c.gps_map).norm();
    report.cameras.push_back(c);
  }
  if (report.alignment.method == "georef-gps") {
    double threshold = report.alignment.details.value("inlier_threshold_m", 1.0);
    for (auto& c : report.cameras) c.used = c.error_m <= threshold + 1e-9;
  }

  FinishAlignment(conn, *project, recon, images, report);
  return report;
}

}  // namespace geolift::ingest

namespace geolift::ingest {

CurrentAlignment LoadCurrentAlignment(sql::Connection& conn, const std::string& name) {
  const ReconRow recon = LoadRecon(conn, name);
  sql::Result a = conn.Query(
      "SELECT method, scale, rotation, translation FROM alignments WHERE recon_id = $1 AND "
      "is_current",
      recon.id);
  if (a.Rows() == 0)
    Fail(
        "'{}' has no alignment yet: align it first (--gcp or --from-georef), then refine with "
        "--icp",
        name);
  CurrentAlignment out;
  out.recon_id = recon.id;
  out.method = std::string(a.Text(0, 0));
  out.map_from_sfm.scale = a.Double(0, 1);
  const std::vector<double> r = a.DoubleArray(0, 2), t = a.DoubleArray(0, 3);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out.map_from_sfm.rotation(i, j) = r.at(3 * i + j);
    out.map_from_sfm.translation[i] = t.at(i);
  }
  out.points_sfm = LoadPointSample(conn, recon.id, recon.points);
  return out;
}

AlignReport StoreAlignment(sql::Connection& conn, const std::string& name,
                           const Alignment& alignment) {
  auto project = sql::LoadProject(conn);
  if (!project) Fail("the project has no CRS yet");
  const ReconRow recon = LoadRecon(conn, name);
  AlignReport report;
  report.alignment = alignment;
  FinishAlignment(conn, *project, recon, LoadImages(conn, recon.id), report);
  return report;
}

}  // namespace geolift::ingest
