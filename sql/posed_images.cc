#include "sql/posed_images.h"

#include "core/error.h"
#include "sql/project.h"

namespace geolift::sql {
namespace {

constexpr const char* kColumns =
    "id, source, name, model, width, height, params, qw, qx, qy, qz, tx, ty, tz, recon_id, "
    "image_id, ST_X(center), ST_Y(center), ST_Z(center)";

PosedImageRecord FromRow(const Result& r, int i, const Project& project) {
  PosedImageRecord rec;
  rec.id = r.Int(i, 0);
  rec.source = std::string(r.Text(i, 1));
  rec.camera.name = std::string(r.Text(i, 2));
  const auto model = CameraModelFromName(std::string(r.Text(i, 3)));
  if (!model) Fail("posed image {}: unknown camera model {}", rec.camera.name, r.Text(i, 3));
  rec.camera.camera.model = *model;
  rec.camera.camera.width = static_cast<int>(r.Int(i, 4));
  rec.camera.camera.height = static_cast<int>(r.Int(i, 5));
  rec.camera.camera.params = r.DoubleArray(i, 6);
  Rigid3d cam_from_local;
  cam_from_local.rotation =
      Eigen::Quaterniond(r.Double(i, 7), r.Double(i, 8), r.Double(i, 9), r.Double(i, 10));
  cam_from_local.translation = {r.Double(i, 11), r.Double(i, 12), r.Double(i, 13)};
  // x_cam = R (x_map - o) + t_local, so t_map = t_local - R o.
  const Eigen::Vector3d origin = project.origin.value_or(Eigen::Vector3d::Zero());
  rec.camera.cam_from_map.rotation = cam_from_local.rotation;
  rec.camera.cam_from_map.translation =
      cam_from_local.translation - (cam_from_local.rotation * origin);
  rec.camera.crs = project.crs;
  rec.recon_id = r.OptInt(i, 14);
  rec.image_id = r.OptInt(i, 15);
  rec.center_map = {r.Double(i, 16), r.Double(i, 17), r.Double(i, 18)};
  return rec;
}

Project RequireProject(Connection& conn) {
  auto project = LoadProject(conn);
  if (!project)
    Fail("the project has no CRS yet; ingest a map or run geolift init --crs EPSG:N first");
  return *project;
}

}  // namespace

int64_t InsertPosedImage(Connection& conn, const PosedCamera& camera, const std::string& source,
                         const PosedImageLinks& links, bool replace) {
  Project project = RequireProject(conn);
  if (!project.origin)
    project.origin = EnsureProjectOrigin(conn, RoundedOrigin(camera.cam_from_map.Origin()));
  camera.camera.Check();
  Result existing = conn.Query("SELECT id FROM posed_images WHERE source = $1 AND name = $2",
                               source, camera.name);
  if (existing.Rows() > 0) {
    if (!replace) {
      Fail("a posed image {}/{} exists already (id {}); use --replace to swap it", source,
           camera.name, existing.Int(0, 0));
    }
    conn.Query("DELETE FROM posed_images WHERE id = $1", existing.Int(0, 0));
  }
  const Eigen::Vector3d& o = *project.origin;
  const Eigen::Quaterniond q = camera.cam_from_map.rotation.normalized();
  const Eigen::Vector3d t_local = camera.cam_from_map.translation + q * o;
  const Eigen::Vector3d centre = camera.cam_from_map.Origin();
  std::string params = "{";
  for (size_t k = 0; k < camera.camera.params.size(); ++k) {
    params += (k ? "," : "") + *ToParam(camera.camera.params[k]);
  }
  params += "}";
  Result id = conn.Query(
      "INSERT INTO posed_images (name, source, recon_id, image_id, alignment_id, model, width, "
      "height, "
      "params, qw, qx, qy, qz, tx, ty, tz, center) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, "
      "$9::float8[], "
      "$10, $11, $12, $13, $14, $15, $16, ST_SetSRID(ST_MakePoint($17, $18, $19), $20)) RETURNING "
      "id",
      camera.name, source, links.recon_id, links.image_id, links.alignment_id,
      std::string(CameraModelName(camera.camera.model)), camera.camera.width, camera.camera.height,
      params, q.w(), q.x(), q.y(), q.z(), t_local.x(), t_local.y(), t_local.z(), centre.x(),
      centre.y(), centre.z(), project.srid);
  return id.Int(0, 0);
}

std::vector<PosedImageRecord> ListPosedImages(Connection& conn) {
  const auto project = LoadProject(conn);
  std::vector<PosedImageRecord> out;
  if (!project) return out;
  Result r =
      conn.Exec(std::string("SELECT ") + kColumns + " FROM posed_images ORDER BY source, name");
  for (int i = 0; i < r.Rows(); ++i) out.push_back(FromRow(r, i, *project));
  return out;
}

PosedImageRecord FindPosedImage(Connection& conn, const std::string& name) {
  const Project project = RequireProject(conn);
  Result r = conn.Query(
      std::string("SELECT ") + kColumns +
          " FROM posed_images WHERE name = $1 OR source || '/' || name = $1 ORDER BY source",
      name);
  if (r.Rows() == 1) return FromRow(r, 0, project);
  if (r.Rows() == 0) {
    Result count = conn.Exec("SELECT count(*) FROM posed_images");
    Fail("no posed image named '{}' ({} posed images; geolift images lists them)", name,
         count.Int(0, 0));
  }
  std::string candidates;
  for (int i = 0; i < r.Rows(); ++i)
    candidates += (i ? ", " : "") + std::string(r.Text(i, 1)) + "/" + std::string(r.Text(i, 2));
  Fail("the name '{}' is ambiguous; say which: {}", name, candidates);
}

std::vector<PosedImageRecord> SelectPosedImages(Connection& conn, bool all,
                                                const std::vector<std::string>& names) {
  std::vector<PosedImageRecord> records;
  if (all) {
    records = ListPosedImages(conn);
    if (records.empty())
      Fail("there are no posed images: align a reconstruction or add images (geolift image add)");
  } else {
    for (const std::string& name : names) records.push_back(FindPosedImage(conn, name));
  }
  return records;
}

}  // namespace geolift::sql
