#include "lift/icp.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace geolift::lift {

void IcpOptions::Check() const {
  if (max_iterations < 1 || !(initial_distance_m > 0) || !(min_distance_m > 0) || !(huber_m > 0) ||
      !(convergence_m > 0) || min_points < 7) {
    FailUsage("ICP options must be positive (and at least 7 points)");
  }
}

namespace {

using K = CGAL::Simple_cartesian<double>;
using Triangle = K::Triangle_3;
using Iterator = std::vector<Triangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<K, Iterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

struct Match {
  Eigen::Vector3d x, p, n;
  double distance;
};

}  // namespace

IcpResult RefineByIcp(const LiftedModel& model, const std::vector<Eigen::Vector3d>& points_sfm,
                      const Sim3d& initial, const IcpOptions& options) {
  options.Check();
  std::vector<Triangle> triangles;
  std::vector<Eigen::Vector3d> normals;
  for (const FeatureMesh& m : model.meshes) {
    for (const auto& t : m.triangles) {
      const Eigen::Vector3d& a = m.vertices[t[0]];
      const Eigen::Vector3d& b = m.vertices[t[1]];
      const Eigen::Vector3d& c = m.vertices[t[2]];
      const Eigen::Vector3d n = (b - a).cross(c - a);
      if (n.norm() < 1e-12) continue;
      triangles.emplace_back(K::Point_3(a.x(), a.y(), a.z()), K::Point_3(b.x(), b.y(), b.z()),
                             K::Point_3(c.x(), c.y(), c.z()));
      normals.push_back(n.normalized());
    }
  }
  if (triangles.empty()) Fail("the lifted model is empty: run geolift lift first");
  Tree tree(triangles.begin(), triangles.end());
  tree.accelerate_distance_queries();

  // Work in the model's local frame: local = map - origin.
  Sim3d local_from_sfm = initial;
  local_from_sfm.translation -= model.origin;

  auto match_all = [&](const Sim3d& t) {
    std::vector<Match> out(points_sfm.size());
    for (size_t i = 0; i < points_sfm.size(); ++i) {
      const Eigen::Vector3d x = t * points_sfm[i];
      const auto [closest, primitive] =
          tree.closest_point_and_primitive(K::Point_3(x.x(), x.y(), x.z()));
      const Eigen::Vector3d p(closest.x(), closest.y(), closest.z());
      out[i] = {x, p, normals[primitive - triangles.begin()], (x - p).norm()};
    }
    return out;
  };
  auto summary = [&](const std::vector<Match>& m, double& median, double& rms) {
    std::vector<double> d;
    double sum2 = 0;
    int n = 0;
    for (const Match& x : m) {
      d.push_back(x.distance);
      if (x.distance < 4 * options.min_distance_m) {
        sum2 += x.distance * x.distance;
        ++n;
      }
    }
    median = Median(d);
    rms = n ? std::sqrt(sum2 / n) : 0;
  };

  IcpResult result;
  result.points = static_cast<int64_t>(points_sfm.size());
  std::vector<Match> matches = match_all(local_from_sfm);
  summary(matches, result.median_before_m, result.rms_before_m);
  double limit = options.initial_distance_m;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    result.iterations = iteration + 1;
    std::vector<const Match*> near;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const Match& m : matches) {
      if (m.distance < limit) {
        near.push_back(&m);
        centre += m.x;
      }
    }
    if (static_cast<int>(near.size()) < options.min_points) {
      Fail(
          "only {} of {} points lie within {:.2f} m of the lifted model: the alignment is too far "
          "off for ICP (or "
          "the model does not cover the reconstruction)",
          near.size(), points_sfm.size(), limit);
    }
    centre /= static_cast<double>(near.size());
    // Point-to-plane, linearised around the current fit: unknowns w (rotation), dt, ds.
    Eigen::Matrix<double, 7, 7> ata = Eigen::Matrix<double, 7, 7>::Zero();
    Eigen::Matrix<double, 7, 1> atb = Eigen::Matrix<double, 7, 1>::Zero();
    std::vector<double> residuals;
    for (const Match* m : near) {
      const Eigen::Vector3d x = m->x - centre;
      const double r = m->n.dot(m->x - m->p);
      residuals.push_back(std::abs(r));
      const double w = std::abs(r) <= options.huber_m ? 1.0 : options.huber_m / std::abs(r);
      Eigen::Matrix<double, 7, 1> j;
      j << x.cross(m->n), m->n, m->n.dot(x);
      ata += w * j * j.transpose();
      atb -= w * j * r;
    }
    const Eigen::Matrix<double, 7, 1> delta = ata.ldlt().solve(atb);
    if (!delta.allFinite())
      Fail("ICP is ill-conditioned: the points near the model do not pin the alignment down");
    const Eigen::Vector3d w = delta.head<3>();
    Sim3d update;
    update.scale = 1.0 + delta[6];
    update.rotation = w.norm() > 0 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix()
                                   : Eigen::Matrix3d::Identity();
    // x -> s R (x - c) + c + dt
    update.translation = centre + delta.segment<3>(3) - update.scale * (update.rotation * centre);
    local_from_sfm = update * local_from_sfm;
    local_from_sfm.rotation = NearestRotation(local_from_sfm.rotation);
    double moved = 0;
    for (const Match* m : near) moved = std::max(moved, (update * m->x - m->x).norm());
    matches = match_all(local_from_sfm);
    const double sigma = 1.4826 * Median(residuals);
    limit = std::clamp(3.0 * sigma, options.min_distance_m, limit);
    result.used = static_cast<int64_t>(near.size());
    if (moved < options.convergence_m) {
      result.converged = true;
      break;
    }
  }
  summary(matches, result.median_after_m, result.rms_after_m);
  result.map_from_sfm = local_from_sfm;
  result.map_from_sfm.translation += model.origin;
  return result;
}

}  // namespace geolift::lift
