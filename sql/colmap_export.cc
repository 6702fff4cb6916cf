#include "sql/colmap_export.h"

#include <Eigen/Geometry>
#include <map>
#include <utility>

#include "core/error.h"
#include "sql/project.h"

namespace geolift::sql {

namespace {

int64_t ReconstructionId(Connection& conn, const std::string& name) {
  Result r = conn.Query("SELECT id FROM reconstructions WHERE name = $1", name);
  if (r.Rows() == 0) Fail("there is no reconstruction named '{}' (geolift info lists them)", name);
  const int64_t id = r.Int(0, 0);
  Result aligned = conn.Query("SELECT 1 FROM alignments WHERE recon_id = $1 AND is_current", id);
  if (aligned.Rows() == 0)
    Fail("reconstruction '{}' is not aligned to the map: run geolift align {} first", name, name);
  return id;
}

std::vector<ColmapCameraRow> LoadCameras(Connection& conn, int64_t recon_id,
                                         const std::string& name) {
  // A camera without a size (Bundler) takes it from its posed images.
  Result r = conn.Query(
      "SELECT c.camera_id, c.model, coalesce(c.width, (SELECT min(p.width) FROM posed_images p "
      "JOIN sfm_images i ON i.recon_id = p.recon_id AND i.image_id = p.image_id WHERE "
      "i.recon_id = c.recon_id AND i.camera_id = c.camera_id)), coalesce(c.height, (SELECT "
      "min(p.height) FROM posed_images p JOIN sfm_images i ON i.recon_id = p.recon_id AND "
      "i.image_id = p.image_id WHERE i.recon_id = c.recon_id AND i.camera_id = c.camera_id)), "
      "c.params FROM sfm_cameras c WHERE c.recon_id = $1 ORDER BY c.camera_id",
      recon_id);
  std::vector<ColmapCameraRow> cameras;
  for (int i = 0; i < r.Rows(); ++i) {
    ColmapCameraRow c;
    c.camera_id = r.Int(i, 0);
    c.model = std::string(r.Text(i, 1));
    if (r.IsNull(i, 2) || r.IsNull(i, 3))
      Fail("reconstruction '{}': camera {} has no image size, which COLMAP needs", name,
           c.camera_id);
    c.width_px = static_cast<int>(r.Int(i, 2));
    c.height_px = static_cast<int>(r.Int(i, 3));
    c.params = r.DoubleArray(i, 4);
    cameras.push_back(std::move(c));
  }
  return cameras;
}

// The posed images' cam_from_local, moved to the export frame: with x_local = x_map - origin,
// x_cam = R x_local + t = R x_map + (t - R origin).
std::vector<ColmapImageRow> LoadImages(Connection& conn, int64_t recon_id,
                                       const Eigen::Vector3d& origin, ColmapExportFrame frame) {
  Result r = conn.Query(
      "SELECT i.image_id, p.qw, p.qx, p.qy, p.qz, p.tx, p.ty, p.tz, i.camera_id, i.name "
      "FROM sfm_images i JOIN posed_images p ON p.recon_id = i.recon_id AND p.image_id = "
      "i.image_id WHERE i.recon_id = $1 ORDER BY i.image_id",
      recon_id);
  std::vector<ColmapImageRow> images;
  for (int i = 0; i < r.Rows(); ++i) {
    ColmapImageRow image;
    image.image_id = r.Int(i, 0);
    image.qvec = {r.Double(i, 1), r.Double(i, 2), r.Double(i, 3), r.Double(i, 4)};
    image.tvec = {r.Double(i, 5), r.Double(i, 6), r.Double(i, 7)};
    if (frame == ColmapExportFrame::kCrs) {
      const Eigen::Quaterniond q(image.qvec[0], image.qvec[1], image.qvec[2], image.qvec[3]);
      image.tvec -= q.normalized().toRotationMatrix() * origin;
    }
    image.camera_id = r.Int(i, 8);
    image.name = std::string(r.Text(i, 9));
    images.push_back(std::move(image));
  }
  return images;
}

// Map-frame points (aligned SfM points have geom) in the export frame.
std::vector<ColmapPoint3DRow> LoadPoints(Connection& conn, int64_t recon_id,
                                         const Eigen::Vector3d& subtract) {
  Result r = conn.Query(
      "SELECT point_id, ST_X(geom), ST_Y(geom), ST_Z(geom), rgb, error FROM sfm_point_rows "
      "WHERE recon_id = $1 AND geom IS NOT NULL ORDER BY point_id",
      recon_id);
  std::vector<ColmapPoint3DRow> points(static_cast<size_t>(r.Rows()));
  for (int i = 0; i < r.Rows(); ++i) {
    ColmapPoint3DRow& p = points[static_cast<size_t>(i)];
    p.point_id = r.Int(i, 0);
    p.xyz = Eigen::Vector3d(r.Double(i, 1), r.Double(i, 2), r.Double(i, 3)) - subtract;
    if (const std::optional<int64_t> rgb = r.OptInt(i, 4)) {
      p.rgb = {static_cast<uint8_t>(*rgb >> 16 & 255), static_cast<uint8_t>(*rgb >> 8 & 255),
               static_cast<uint8_t>(*rgb & 255)};
    }
    p.error_px = r.OptDouble(i, 5).value_or(-1.0);
  }
  return points;
}

// Each image's observations of exported points, renumbered 0..n-1 in keypoint order, and the
// tracks with the new numbers. Returns how many observations were left out.
int64_t AttachObservations(Connection& conn, int64_t recon_id, ColmapTextModel& model) {
  std::map<int64_t, size_t> image_index, point_index;
  for (size_t i = 0; i < model.images.size(); ++i) image_index[model.images[i].image_id] = i;
  for (size_t i = 0; i < model.points.size(); ++i) point_index[model.points[i].point_id] = i;
  Result r = conn.Query(
      "SELECT image_id, x_px, y_px, point_id FROM sfm_observations WHERE recon_id = $1 "
      "ORDER BY image_id, point2d_idx",
      recon_id);
  int64_t dropped = 0;
  for (int i = 0; i < r.Rows(); ++i) {
    auto image = image_index.find(r.Int(i, 0));
    auto point = point_index.find(r.Int(i, 3));
    if (image == image_index.end() || point == point_index.end()) {
      ++dropped;
      continue;
    }
    ColmapImageRow& img = model.images[image->second];
    const auto idx = static_cast<int32_t>(img.points2d.size());
    img.points2d.push_back({r.Double(i, 1), r.Double(i, 2), point->first});
    model.points[point->second].track.push_back({img.image_id, idx});
  }
  return dropped;
}

}  // namespace

void ColmapExportOptions::Check() const {
  if (reconstruction.empty()) FailUsage("--reconstruction names no reconstruction");
}

ColmapExport LoadColmapExport(Connection& conn, const ColmapExportOptions& options) {
  options.Check();
  const int64_t recon_id = ReconstructionId(conn, options.reconstruction);
  const std::optional<Project> project = LoadProject(conn);
  if (!project || !project->origin) Fail("the project has no CRS and origin yet");
  ColmapExport out;
  out.crs = project->crs;
  const bool local = options.frame == ColmapExportFrame::kLocal;
  out.origin_m = local ? *project->origin : Eigen::Vector3d::Zero();
  out.model.cameras = LoadCameras(conn, recon_id, options.reconstruction);
  out.model.images = LoadImages(conn, recon_id, *project->origin, options.frame);
  out.model.points = LoadPoints(conn, recon_id, out.origin_m);
  out.observations_dropped = AttachObservations(conn, recon_id, out.model);
  return out;
}

}  // namespace geolift::sql
