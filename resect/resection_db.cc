#include "resect/resection_db.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <cstring>
#include <unordered_map>

#include "core/error.h"
#include "sql/point_descriptors.h"
#include "sql/posed_images.h"

namespace geolift::resect {
namespace {

int64_t ReconstructionId(sql::Connection& conn, const std::string& name) {
  const auto r = conn.Query("SELECT id FROM reconstructions WHERE name = $1", name);
  if (r.Rows() == 1) return r.Int(0, 0);
  const auto all = conn.Exec("SELECT string_agg(name, ', ' ORDER BY name) FROM reconstructions");
  Fail("no reconstruction named {} (the project has: {})", name,
       all.IsNull(0, 0) ? "none" : std::string(all.Text(0, 0)));
}

// x_map = scale R x_sfm + t, the reconstruction's current alignment.
struct Alignment {
  double scale = 1;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
};

Alignment CurrentAlignment(sql::Connection& conn, int64_t recon_id, const std::string& name) {
  const auto r = conn.Query(
      "SELECT scale, rotation, translation FROM alignments WHERE recon_id = $1 AND is_current",
      recon_id);
  if (r.Rows() != 1)
    Fail("reconstruction {} is not aligned to the map: run geolift align {} first", name, name);
  Alignment a;
  a.scale = r.Double(0, 0);
  const auto rot = r.DoubleArray(0, 1);
  const auto t = r.DoubleArray(0, 2);
  for (int i = 0; i < 9; ++i) a.rotation(i / 3, i % 3) = rot[i];
  a.translation = {t[0], t[1], t[2]};
  return a;
}

// The source of the reconstruction's descriptors; an Error saying how to get them when it has none.
std::string DescriptorSource(sql::Connection& conn, int64_t recon_id, const std::string& name) {
  const auto set =
      conn.Query("SELECT source FROM point_descriptor_sets WHERE recon_id = $1", recon_id);
  if (set.Rows() == 0) {
    Fail(
        "reconstruction {} has no descriptors: ingest it with its COLMAP database.db "
        "(geolift ingest sfm ... --database FILE), or compute them with geolift features {} "
        "--images DIR",
        name, name);
  }
  return std::string(set.Text(0, 0));
}

}  // namespace

int64_t CheckResectable(sql::Connection& conn, const std::string& name) {
  const int64_t recon_id = ReconstructionId(conn, name);
  DescriptorSource(conn, recon_id, name);
  CurrentAlignment(conn, recon_id, name);
  return recon_id;
}

ReconstructionPoints LoadReconstructionPoints(sql::Connection& conn, const std::string& name,
                                              const Eigen::Vector3d& origin_map) {
  ReconstructionPoints out;
  out.name = name;
  out.recon_id = ReconstructionId(conn, name);
  out.descriptor_source = DescriptorSource(conn, out.recon_id, name);
  const Alignment a = CurrentAlignment(conn, out.recon_id, name);

  // The cameras: the reconstruction's posed images, by sfm image id.
  std::unordered_map<int64_t, int> camera_of_image;
  const auto cams = conn.Query(
      "SELECT image_id, ST_X(center), ST_Y(center), ST_Z(center) FROM posed_images "
      "WHERE recon_id = $1 AND image_id IS NOT NULL ORDER BY image_id",
      out.recon_id);
  for (int i = 0; i < cams.Rows(); ++i) {
    camera_of_image[cams.Int(i, 0)] = i;
    out.image_ids.push_back(cams.Int(i, 0));
    out.points.camera_centres_local.push_back(
        Eigen::Vector3d(cams.Double(i, 1), cams.Double(i, 2), cams.Double(i, 3)) - origin_map);
  }
  if (cams.Rows() == 0)
    Fail("reconstruction {} has no posed images: run geolift images after aligning it", name);

  std::unordered_map<int64_t, Eigen::Vector3d> position;
  const auto pts =
      conn.Query("SELECT point_id, x, y, z FROM sfm_point_rows WHERE recon_id = $1", out.recon_id);
  position.reserve(static_cast<size_t>(pts.Rows()));
  for (int i = 0; i < pts.Rows(); ++i) {
    const Eigen::Vector3d sfm(pts.Double(i, 1), pts.Double(i, 2), pts.Double(i, 3));
    position[pts.Int(i, 0)] = a.scale * (a.rotation * sfm) + a.translation - origin_map;
  }

  const sql::PointDescriptors stored = sql::LoadPointDescriptors(conn, out.recon_id, name);
  for (size_t i = 0; i < stored.size(); ++i) {
    const auto p = position.find(stored.point_ids[i]);
    std::vector<int> cameras;
    for (const uint32_t image : stored.Images(i)) {
      const auto c = camera_of_image.find(image);
      if (c != camera_of_image.end()) cameras.push_back(c->second);
    }
    if (p == position.end() || cameras.empty()) {
      ++out.points_without_descriptor;
      continue;
    }
    out.point_ids.push_back(stored.point_ids[i]);
    out.points.points_local.push_back(p->second);
    out.points.cameras_of_point.push_back(std::move(cameras));
    out.points.descriptors.insert(out.points.descriptors.end(), stored.Descriptor(i),
                                  stored.Descriptor(i) + kSiftDims);
  }
  if (out.points.points_local.empty())
    Fail("reconstruction {}'s descriptors name no point the project has", name);
  return out;
}

Camera ReconstructionCamera(sql::Connection& conn, int64_t recon_id,
                            const std::string& image_name) {
  const auto r = conn.Query(
      "SELECT c.model, c.width, c.height, c.params FROM sfm_images i JOIN sfm_cameras c "
      "ON c.recon_id = i.recon_id AND c.camera_id = i.camera_id "
      "WHERE i.recon_id = $1 AND i.name = $2",
      recon_id, image_name);
  if (r.Rows() != 1)
    Fail("--same-camera {}: the reconstruction has no image of that name", image_name);
  Camera camera;
  const auto model = CameraModelFromName(std::string(r.Text(0, 0)));
  if (!model)
    Fail("--same-camera {}: its camera model {} is not one geolift renders", image_name,
         r.Text(0, 0));
  camera.model = *model;
  camera.width = static_cast<int>(r.Int(0, 1));
  camera.height = static_cast<int>(r.Int(0, 2));
  camera.params = r.DoubleArray(0, 3);
  camera.Check();
  return camera;
}

std::map<std::string, std::string> StoredResections(sql::Connection& conn, int64_t recon_id) {
  std::map<std::string, std::string> out;
  const auto r = conn.Query("SELECT photo, status FROM resections WHERE recon_id = $1", recon_id);
  for (int i = 0; i < r.Rows(); ++i) out[std::string(r.Text(i, 0))] = r.Text(i, 1);
  return out;
}

void StoreResection(sql::Connection& conn, int64_t recon_id, const std::string& photo_name,
                    const std::string& photo_path, const Camera& camera,
                    const ResectionResult& result, const Eigen::Vector3d& origin_map,
                    const std::string& crs, const nlohmann::json& report) {
  conn.Query("DELETE FROM resections WHERE recon_id = $1 AND photo = $2", recon_id, photo_name);
  conn.Query("DELETE FROM posed_images WHERE source = 'resection' AND name = $1 AND recon_id = $2",
             photo_name, recon_id);
  std::optional<int64_t> posed_id;
  if (result.posed) {
    PosedCamera posed;
    posed.name = photo_name;
    posed.camera = camera;
    posed.crs = crs;
    posed.cam_from_map.rotation = result.cam_from_local.rotation;
    // x_cam = R (x_map - o) + t_local, so t_map = t_local - R o.
    posed.cam_from_map.translation =
        result.cam_from_local.translation - result.cam_from_local.rotation * origin_map;
    sql::PosedImageLinks links;
    links.recon_id = recon_id;
    posed_id = sql::InsertPosedImage(conn, posed, "resection", links, /*replace=*/true);
  }
  conn.Query(
      "INSERT INTO resections (recon_id, photo, photo_path, posed_image_id, status, inliers, "
      "mean_error_px, cluster, keypoints, reason, report) "
      "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11::jsonb)",
      recon_id, photo_name, photo_path, posed_id, result.posed ? "posed" : "refused",
      result.posed ? std::optional<int64_t>(result.inliers) : std::nullopt,
      result.posed ? std::optional<double>(result.mean_error_px) : std::nullopt,
      result.posed ? std::optional<int64_t>(result.cluster) : std::nullopt,
      static_cast<int64_t>(result.keypoints),
      result.posed ? std::optional<std::string>() : std::optional<std::string>(result.reason),
      report.dump());
}

}  // namespace geolift::resect
