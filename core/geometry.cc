#include "core/geometry.h"

#include <Eigen/SVD>
#include <cmath>

#include "core/error.h"

namespace geolift {

Rigid3d Rigid3d::Inverse() const {
  Rigid3d inv;
  inv.rotation = rotation.conjugate();
  inv.translation = inv.rotation * -translation;
  return inv;
}

Rigid3d operator*(const Rigid3d& a_from_b, const Rigid3d& b_from_c) {
  Rigid3d a_from_c;
  a_from_c.rotation = (a_from_b.rotation * b_from_c.rotation).normalized();
  a_from_c.translation = a_from_b.rotation * b_from_c.translation + a_from_b.translation;
  return a_from_c;
}

Sim3d Sim3d::Inverse() const {
  Sim3d inv;
  inv.scale = 1.0 / scale;
  inv.rotation = rotation.transpose();
  inv.translation = -inv.scale * (inv.rotation * translation);
  return inv;
}

Eigen::Matrix4d Sim3d::Matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = scale * rotation;
  m.topRightCorner<3, 1>() = translation;
  return m;
}

Sim3d operator*(const Sim3d& a_from_b, const Sim3d& b_from_c) {
  Sim3d a_from_c;
  a_from_c.scale = a_from_b.scale * b_from_c.scale;
  a_from_c.rotation = a_from_b.rotation * b_from_c.rotation;
  a_from_c.translation =
      a_from_b.scale * (a_from_b.rotation * b_from_c.translation) + a_from_b.translation;
  return a_from_c;
}

Rigid3d TransformPose(const Rigid3d& cam_from_old, const Sim3d& new_from_old) {
  // x_cam = R_c x_old + t_c and x_new = s R_s x_old + t_s, so x_old = R_s^T (x_new - t_s) / s and
  // s * x_cam = R_c R_s^T (x_new - t_s) + s t_c: a metric camera in the new world.
  Rigid3d out;
  const Eigen::Matrix3d r =
      cam_from_old.rotation.toRotationMatrix() * new_from_old.rotation.transpose();
  out.rotation = Eigen::Quaterniond(NearestRotation(r)).normalized();
  out.translation = new_from_old.scale * cam_from_old.translation - r * new_from_old.translation;
  return out;
}

namespace {

template <int D>
void EstimateSimilarity(const std::vector<Eigen::Matrix<double, D, 1>>& src,
                        const std::vector<Eigen::Matrix<double, D, 1>>& dst, double& scale,
                        Eigen::Matrix<double, D, D>& rotation,
                        Eigen::Matrix<double, D, 1>& translation) {
  if (src.size() != dst.size())
    Fail("similarity: {} source points but {} targets", src.size(), dst.size());
  if (src.size() < static_cast<size_t>(D == 3 ? 3 : 2))
    Fail("similarity: too few points ({})", src.size());
  Eigen::Matrix<double, D, Eigen::Dynamic> a(D, src.size()), b(D, dst.size());
  for (size_t i = 0; i < src.size(); ++i) {
    a.col(i) = src[i];
    b.col(i) = dst[i];
  }
  // Centre first: Eigen's umeyama is exact in double, but subtracting large map coordinates (UTM,
  // RD) before it keeps the covariance well conditioned.
  const Eigen::Matrix<double, D, 1> ca = a.rowwise().mean(), cb = b.rowwise().mean();
  a.colwise() -= ca;
  b.colwise() -= cb;
  const Eigen::Matrix<double, D + 1, D + 1> t = Eigen::umeyama(a, b, true);
  const Eigen::Matrix<double, D, D> sr = t.template topLeftCorner<D, D>();
  scale = std::pow(std::abs(sr.determinant()), 1.0 / D);
  rotation = sr / scale;
  translation = cb - scale * (rotation * ca) + t.template topRightCorner<D, 1>();
}

}  // namespace

Sim3d EstimateSim3(const std::vector<Eigen::Vector3d>& src,
                   const std::vector<Eigen::Vector3d>& dst) {
  Sim3d out;
  EstimateSimilarity<3>(src, dst, out.scale, out.rotation, out.translation);
  out.rotation = NearestRotation(out.rotation);
  return out;
}

Sim2d EstimateSim2(const std::vector<Eigen::Vector2d>& src,
                   const std::vector<Eigen::Vector2d>& dst) {
  Sim2d out;
  EstimateSimilarity<2>(src, dst, out.scale, out.rotation, out.translation);
  return out;
}

Rigid3d CamFromWorldLookingAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x;
  r.row(1) = y;
  r.row(2) = z;
  Rigid3d cam_from_world;
  cam_from_world.rotation = Eigen::Quaterniond(r);
  cam_from_world.translation = -(r * centre);
  return cam_from_world;
}

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) d(2, 2) = -1;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

Eigen::Vector3d SpreadSingularValues(const std::vector<Eigen::Vector3d>& points) {
  if (points.empty()) return Eigen::Vector3d::Zero();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  // The SVD of the centred points themselves (not of their covariance, whose square would lose
  // half the digits of a small singular value).
  Eigen::MatrixXd centred(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) centred.row(i) = (points[i] - mean).transpose();
  Eigen::Vector3d out = Eigen::Vector3d::Zero();
  const Eigen::VectorXd sv = Eigen::JacobiSVD<Eigen::MatrixXd>(centred).singularValues();
  for (int k = 0; k < std::min<int>(3, sv.size()); ++k) out[k] = sv[k];
  return out;
}

}  // namespace geolift
