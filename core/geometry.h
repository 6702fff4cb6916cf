// Rigid and similarity transforms, named by what they map: `cam_from_world` takes world
// coordinates to camera coordinates. Doubles throughout.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

namespace geolift {

// x_to = rotation * x_from + translation.
struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // unit
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  Rigid3d Inverse() const;
  // The origin of the "to" frame expressed in the "from" frame; for cam_from_world, the camera
  // centre in the world: -R^T t.
  Eigen::Vector3d Origin() const { return rotation.conjugate() * -translation; }
};
Rigid3d operator*(const Rigid3d& a_from_b, const Rigid3d& b_from_c);

// x_to = scale * rotation * x_from + translation.
struct Sim3d {
  double scale = 1.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const {
    return scale * (rotation * x) + translation;
  }
  Sim3d Inverse() const;
  Eigen::Matrix4d Matrix() const;
};
Sim3d operator*(const Sim3d& a_from_b, const Sim3d& b_from_c);

// A camera pose after a similarity of its world: cam_from_new = cam_from_old * old_from_new with
// the scale absorbed into the translation (the camera frame stays metric in the new world):
// for new_from_old = S, R_new = R_old * R_S^T and t_new = s * t_old - R_new * t_S.
Rigid3d TransformPose(const Rigid3d& cam_from_old, const Sim3d& new_from_old);

// The least-squares similarity dst ≈ s R src + t (Umeyama), for 3 or more point pairs.
Sim3d EstimateSim3(const std::vector<Eigen::Vector3d>& src,
                   const std::vector<Eigen::Vector3d>& dst);

// 2D: dst ≈ s R src + t with a 2x2 rotation, for 2 or more point pairs.
struct Sim2d {
  double scale = 1.0;
  Eigen::Matrix2d rotation = Eigen::Matrix2d::Identity();
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();
  Eigen::Vector2d operator*(const Eigen::Vector2d& x) const {
    return scale * (rotation * x) + translation;
  }
};
Sim2d EstimateSim2(const std::vector<Eigen::Vector2d>& src,
                   const std::vector<Eigen::Vector2d>& dst);

// The pose of a camera at `centre` looking at `target` (world coordinates, z up), in COLMAP's
// convention: x right, y down, the image's up as near the world's +z as it can be. Not for a view
// straight up or down.
Rigid3d CamFromWorldLookingAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target);

// The rotation (a proper one) closest to `m` in the Frobenius norm.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m);

// Singular values of the centred point set, largest first: a measure of how spread, planar or
// collinear the points are.
Eigen::Vector3d SpreadSingularValues(const std::vector<Eigen::Vector3d>& points);

}  // namespace geolift
