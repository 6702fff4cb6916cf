#include "lift/icp.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <map>
#include <optional>

#include "core/error.h"

namespace geolift::lift {

void IcpOptions::Check() const {
  if (max_iterations < 1 || !(initial_distance_m > 0) || !(min_distance_m > 0) || !(huber_m > 0) ||
      !(convergence_m > 0) || min_points < 7 || !(wall_foot_margin_m >= 0) ||
      !(roof_edge_margin_m >= 0)) {
    FailUsage("ICP options must be positive (and at least 7 points)");
  }
}

namespace {

bool StartsWith(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

// "NAME x 3 m" (levels times the level height), as the lifter writes a levels source.
bool IsLevelsSource(const std::string& s) {
  const size_t x = s.find(" x ");
  if (x == std::string::npos || x == 0 || s.size() < x + 6 || s.compare(s.size() - 2, 2, " m"))
    return false;
  const std::string number = s.substr(x + 3, s.size() - 2 - (x + 3));
  char* end = nullptr;
  std::strtod(number.c_str(), &end);
  return !number.empty() && end == number.c_str() + number.size();
}

}  // namespace

HeightOrigin HeightOriginOf(const std::string& s) {
  if (s == "override" || s == "height field" || StartsWith(s, "attribute ") || IsLevelsSource(s))
    return HeightOrigin::kMeasured;
  if (s == "default" || s == "terrain default" || StartsWith(s, "fallback"))
    return HeightOrigin::kDefault;
  return HeightOrigin::kPoints;
}

IcpTargets SelectIcpTargets(const LiftedModel& model, const std::string& recon,
                            const std::optional<std::vector<std::string>>& lift_point_sources) {
  IcpTargets out;
  out.lifted_from_recon =
      !lift_point_sources || std::find(lift_point_sources->begin(), lift_point_sources->end(),
                                       recon) != lift_point_sources->end();
  out.weights.reserve(model.meshes.size());
  for (const FeatureMesh& m : model.meshes) {
    const HeightOrigin origin = HeightOriginOf(m.height_source);
    const bool derived = origin == HeightOrigin::kPoints && out.lifted_from_recon;
    const bool building = m.solid || m.label == "building";
    std::vector<double>& w = out.weights.emplace_back(m.triangles.size(), 0.0);
    for (size_t t = 0; t < m.triangles.size(); ++t) {
      const SurfaceKind kind = t < m.kinds.size() ? m.kinds[t] : SurfaceKind::kGround;
      bool target = false;
      switch (kind) {
        case SurfaceKind::kWall:
          target = building || !derived;
          break;
        case SurfaceKind::kRoof:
          target = !derived && origin != HeightOrigin::kDefault;
          break;
        case SurfaceKind::kGround:
        case SurfaceKind::kTread:
        case SurfaceKind::kRiser:
          target = !derived;
          break;
        case SurfaceKind::kFloor:
          target = false;
          break;
      }
      w[t] = target ? 1.0 : 0.0;
      ++(target ? out.used : out.left_out)[SurfaceKindName(kind)];
    }
  }
  return out;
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

struct TriangleInfo {
  Eigen::Vector3d normal;
  double weight = 0;
  SurfaceKind kind = SurfaceKind::kGround;
  double min_z = 0;
};

struct Match {
  Eigen::Vector3d x, p, n;
  double distance = 0;
  double weight = 0;  // 0: the nearest triangle is no target (or the point is at a wall's foot)
  SurfaceKind kind = SurfaceKind::kGround;
};

// The minimum-norm least-squares solution of ata * delta = atb: columns scaled to a unit diagonal,
// directions with (relatively) no information left at zero. `constrained_z` tells whether the
// vertical translation (unknown 5) lies in the constrained subspace.
Eigen::Matrix<double, 7, 1> SolveMinimumNorm(const Eigen::Matrix<double, 7, 7>& ata,
                                             const Eigen::Matrix<double, 7, 1>& atb,
                                             bool& constrained_z) {
  Eigen::Matrix<double, 7, 1> d = ata.diagonal().cwiseMax(0).cwiseSqrt();
  const double d_max = d.maxCoeff();
  Eigen::Matrix<double, 7, 1> inv_d = Eigen::Matrix<double, 7, 1>::Zero();
  for (int j = 0; j < 7; ++j) {
    if (d[j] > 1e-9 * d_max) inv_d[j] = 1.0 / d[j];
  }
  const Eigen::Matrix<double, 7, 7> a = inv_d.asDiagonal() * ata * inv_d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 7, 7>> eig(a);
  const double e_max = eig.eigenvalues().maxCoeff();
  const Eigen::Matrix<double, 7, 1> b = inv_d.asDiagonal() * atb;
  Eigen::Matrix<double, 7, 1> y = Eigen::Matrix<double, 7, 1>::Zero();
  double z_share = 0;
  for (int k = 0; k < 7; ++k) {
    const double e = eig.eigenvalues()[k];
    if (!(e > 1e-9 * e_max)) continue;
    const auto v = eig.eigenvectors().col(k);
    y += v * (v.dot(b) / e);
    z_share += v[5] * v[5];
  }
  constrained_z = inv_d[5] > 0 && z_share > 0.5;
  return inv_d.asDiagonal() * y;
}

// The model's triangles as ICP targets, each with its weight, in AABB trees (the trees hold
// iterators into the vectors: neither copied nor moved).
class TargetSurfaces {
 public:
  TargetSurfaces(const LiftedModel& model, const std::vector<std::vector<double>>& weights) {
    if (weights.size() != model.meshes.size())
      Fail("ICP: {} weight lists for {} meshes", weights.size(), model.meshes.size());
    bool any_target = false;
    for (size_t mi = 0; mi < model.meshes.size(); ++mi) {
      const FeatureMesh& m = model.meshes[mi];
      if (weights[mi].size() != m.triangles.size())
        Fail("ICP: {} weights for the {} triangles of feature {}", weights[mi].size(),
             m.triangles.size(), m.feature_id);
      for (size_t ti = 0; ti < m.triangles.size(); ++ti) {
        const auto& t = m.triangles[ti];
        const Eigen::Vector3d& a = m.vertices[t[0]];
        const Eigen::Vector3d& b = m.vertices[t[1]];
        const Eigen::Vector3d& c = m.vertices[t[2]];
        const Eigen::Vector3d n = (b - a).cross(c - a);
        if (n.norm() < 1e-12) continue;
        triangles_.emplace_back(K::Point_3(a.x(), a.y(), a.z()), K::Point_3(b.x(), b.y(), b.z()),
                                K::Point_3(c.x(), c.y(), c.z()));
        const SurfaceKind kind = ti < m.kinds.size() ? m.kinds[ti] : SurfaceKind::kGround;
        info_.push_back({n.normalized(), weights[mi][ti], kind, std::min({a.z(), b.z(), c.z()})});
        any_target = any_target || weights[mi][ti] > 0;
      }
    }
    if (triangles_.empty()) Fail("the lifted model is empty: run geolift lift first");
    if (!any_target)
      Fail(
          "no surface of the lifted model is an ICP target (every one was lifted from the points "
          "being aligned)");
    tree_.insert(triangles_.begin(), triangles_.end());
    tree_.build();
    tree_.accelerate_distance_queries();
    // The walls alone, to tell a point on a roof from one at the top of a facade.
    for (size_t i = 0; i < triangles_.size(); ++i) {
      if (info_[i].kind == SurfaceKind::kWall) walls_.push_back(triangles_[i]);
    }
    if (!walls_.empty()) {
      wall_tree_.insert(walls_.begin(), walls_.end());
      wall_tree_.build();
      wall_tree_.accelerate_distance_queries();
    }
  }
  TargetSurfaces(const TargetSurfaces&) = delete;
  TargetSurfaces& operator=(const TargetSurfaces&) = delete;

  // The nearest surface to x (local frame), weighted 0 when it is no target: a wall at its foot
  // (the point may be ground) or a roof at its edge (the point may be facade).
  Match Nearest(const Eigen::Vector3d& x, const IcpOptions& options) const {
    const K::Point_3 q(x.x(), x.y(), x.z());
    const auto [closest, primitive] = tree_.closest_point_and_primitive(q);
    const Eigen::Vector3d p(closest.x(), closest.y(), closest.z());
    const TriangleInfo& tri = info_[primitive - triangles_.begin()];
    double w = tri.weight;
    if (tri.kind == SurfaceKind::kWall && x.z() < tri.min_z + options.wall_foot_margin_m) w = 0;
    if (w > 0 && tri.kind == SurfaceKind::kRoof && !walls_.empty() &&
        wall_tree_.squared_distance(q) < options.roof_edge_margin_m * options.roof_edge_margin_m) {
      w = 0;
    }
    return {x, p, tri.normal, (x - p).norm(), w, tri.kind};
  }

 private:
  std::vector<Triangle> triangles_, walls_;
  std::vector<TriangleInfo> info_;
  Tree tree_, wall_tree_;
};

std::vector<Match> MatchAll(const TargetSurfaces& targets,
                            const std::vector<Eigen::Vector3d>& points_sfm,
                            const Sim3d& local_from_sfm, const IcpOptions& options) {
  std::vector<Match> out;
  out.reserve(points_sfm.size());
  for (const Eigen::Vector3d& x : points_sfm)
    out.push_back(targets.Nearest(local_from_sfm * x, options));
  return out;
}

// The median distance of the targeted points, and the RMS of those within 4 min_distance_m.
void Summarise(const std::vector<Match>& matches, const IcpOptions& options, double& median_m,
               double& rms_m) {
  std::vector<double> d;
  double sum2 = 0;
  int n = 0;
  for (const Match& x : matches) {
    if (!(x.weight > 0)) continue;
    d.push_back(x.distance);
    if (x.distance < 4 * options.min_distance_m) {
      sum2 += x.distance * x.distance;
      ++n;
    }
  }
  median_m = Median(d);
  rms_m = n ? std::sqrt(sum2 / n) : 0;
}

// The ground under the points: the points nearest ground triangles within max_distance_m, their
// centroid at their median height; nullopt when there are none.
std::optional<Eigen::Vector3d> GroundPivot(const std::vector<Match>& matches,
                                           double max_distance_m) {
  std::vector<double> ground_z;
  Eigen::Vector2d ground_xy = Eigen::Vector2d::Zero();
  for (const Match& m : matches) {
    if (m.kind == SurfaceKind::kGround && m.distance < max_distance_m) {
      ground_z.push_back(m.x.z());
      ground_xy += m.x.head<2>();
    }
  }
  if (ground_z.empty()) return std::nullopt;
  const Eigen::Vector2d xy = ground_xy / static_cast<double>(ground_z.size());
  return Eigen::Vector3d(xy.x(), xy.y(), Median(ground_z));
}

// The targeted matches within `limit_m`. Horizontal targets count only with enough points on
// them: a handful of points on a small patch of independent ground would decide the vertical
// (and the tilt) alone.
std::vector<const Match*> NearMatches(const std::vector<Match>& matches, double limit_m,
                                      const IcpOptions& options) {
  std::vector<const Match*> near;
  for (const Match& m : matches) {
    if (m.weight > 0 && m.distance < limit_m) near.push_back(&m);
  }
  const auto fail_if_few = [&](const char* why) {
    if (static_cast<int>(near.size()) < options.min_points)
      Fail("only {} of {} points lie within {:.2f} m of the ICP targets{}", near.size(),
           matches.size(), limit_m, why);
  };
  fail_if_few(
      " (the model's surfaces not lifted from these points): the alignment is too far off for "
      "ICP, or the model does not cover the reconstruction");
  const auto horizontal = [](const Match* m) { return std::abs(m->n.z()) > 0.5; };
  const auto on_horizontal = std::count_if(near.begin(), near.end(), horizontal);
  if (on_horizontal > 0 && on_horizontal < options.min_points) {
    near.erase(std::remove_if(near.begin(), near.end(), horizontal), near.end());
    fail_if_few("");
  }
  return near;
}

// One Gauss-Newton step of robust (Huber) point-to-plane ICP, linearised about `centre`:
// unknowns w (rotation), dt, ds. Fills the step's residuals, matches per surface kind and
// whether the vertical is constrained.
Sim3d PointToPlaneStep(const std::vector<const Match*>& near, const Eigen::Vector3d& centre,
                       const IcpOptions& options, std::vector<double>& residuals,
                       std::map<std::string, int64_t>& per_kind, bool& constrained_z) {
  Eigen::Matrix<double, 7, 7> ata = Eigen::Matrix<double, 7, 7>::Zero();
  Eigen::Matrix<double, 7, 1> atb = Eigen::Matrix<double, 7, 1>::Zero();
  for (const Match* m : near) {
    const Eigen::Vector3d x = m->x - centre;
    const double r = m->n.dot(m->x - m->p);
    residuals.push_back(std::abs(r));
    const double w =
        m->weight * (std::abs(r) <= options.huber_m ? 1.0 : options.huber_m / std::abs(r));
    Eigen::Matrix<double, 7, 1> j;
    j << x.cross(m->n), m->n, m->n.dot(x);
    ata += w * j * j.transpose();
    atb -= w * j * r;
    ++per_kind[SurfaceKindName(m->kind)];
  }
  const Eigen::Matrix<double, 7, 1> delta = SolveMinimumNorm(ata, atb, constrained_z);
  if (!delta.allFinite())
    Fail("ICP is ill-conditioned: the points near the targets do not pin the alignment down");
  const Eigen::Vector3d w = delta.head<3>();
  Sim3d update;
  update.scale = 1.0 + delta[6];
  update.rotation = w.norm() > 0 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix()
                                 : Eigen::Matrix3d::Identity();
  // x -> s R (x - c) + c + dt
  update.translation = centre + delta.segment<3>(3) - update.scale * (update.rotation * centre);
  return update;
}

}  // namespace

IcpResult RefineByIcp(const LiftedModel& model, const std::vector<Eigen::Vector3d>& points_sfm,
                      const Sim3d& initial, const IcpOptions& options) {
  std::vector<std::vector<double>> weights;
  for (const FeatureMesh& m : model.meshes) weights.emplace_back(m.triangles.size(), 1.0);
  return RefineByIcp(model, weights, points_sfm, initial, options);
}

IcpResult RefineByIcp(const LiftedModel& model, const std::vector<std::vector<double>>& weights,
                      const std::vector<Eigen::Vector3d>& points_sfm, const Sim3d& initial,
                      const IcpOptions& options) {
  options.Check();
  const TargetSurfaces targets(model, weights);
  // Work in the model's local frame: local = map - origin.
  Sim3d initial_local = initial;
  initial_local.translation -= model.origin;
  Sim3d local_from_sfm = initial_local;

  IcpResult result;
  result.points = static_cast<int64_t>(points_sfm.size());
  std::vector<Match> matches = MatchAll(targets, points_sfm, local_from_sfm, options);
  Summarise(matches, options, result.median_before_m, result.rms_before_m);
  double limit = options.initial_distance_m;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    result.iterations = iteration + 1;
    const std::vector<const Match*> near = NearMatches(matches, limit, options);
    // The centre in the ground under the points: a direction the targets leave free (the
    // vertical offset, with walls only) then keeps the ground points' mean height where it was.
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const Match* m : near) centre += m->x;
    centre /= static_cast<double>(near.size());
    if (const auto pivot = GroundPivot(matches, options.initial_distance_m)) centre = *pivot;

    std::vector<double> residuals;
    std::map<std::string, int64_t> per_kind;
    bool constrained_z = false;
    const Sim3d update =
        PointToPlaneStep(near, centre, options, residuals, per_kind, constrained_z);
    local_from_sfm = update * local_from_sfm;
    local_from_sfm.rotation = NearestRotation(local_from_sfm.rotation);
    double moved = 0;
    for (const Match* m : near) moved = std::max(moved, (update * m->x - m->x).norm());
    matches = MatchAll(targets, points_sfm, local_from_sfm, options);
    const double sigma = 1.4826 * Median(residuals);
    limit = std::clamp(3.0 * sigma, options.min_distance_m, limit);
    result.used = static_cast<int64_t>(near.size());
    result.used_per_kind = per_kind;
    result.vertical_constrained = constrained_z;
    if (moved < options.convergence_m) {
      result.converged = true;
      break;
    }
  }
  if (!result.vertical_constrained) {
    // Nothing at the end pins the vertical down (walls only), so whatever early iterations did
    // to it (points at the foot of facades, nearest a ground target while the alignment was off,
    // lie above it) is undone: the ground under the points goes back to the height the initial
    // alignment gave it.
    if (const auto pivot_local = GroundPivot(matches, limit)) {
      const Eigen::Vector3d pivot_sfm = local_from_sfm.Inverse() * *pivot_local;
      local_from_sfm.translation.z() += (initial_local * pivot_sfm).z() - pivot_local->z();
      matches = MatchAll(targets, points_sfm, local_from_sfm, options);
    }
  }
  Summarise(matches, options, result.median_after_m, result.rms_after_m);
  result.map_from_sfm = local_from_sfm;
  result.map_from_sfm.translation += model.origin;
  return result;
}

}  // namespace geolift::lift
