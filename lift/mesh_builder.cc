#include "lift/mesh_builder.h"

namespace geolift::lift {

void AddWall(MeshBuilder& b, const Eigen::Vector2d& u, const Eigen::Vector2d& v, double h1u,
             double h2u, double h1v, double h2v, const std::vector<double>& mid_u,
             const std::vector<double>& mid_v) {
  // A strip between the vertical columns at s and e, facing the right of s -> e.
  auto strip = [&](const Eigen::Vector2d& s, double s_lo, double s_hi,
                   const std::vector<double>& s_mid, const Eigen::Vector2d& e, double e_lo,
                   double e_hi, const std::vector<double>& e_mid) {
    auto column = [&](const Eigen::Vector2d& p, double lo, double hi,
                      const std::vector<double>& mid) {
      std::vector<int> ids = {b.Vertex({p.x(), p.y(), lo})};
      for (double h : mid) {
        if (h > lo + 1e-9 && h < hi - 1e-9) ids.push_back(b.Vertex({p.x(), p.y(), h}));
      }
      if (hi > lo + 1e-12) ids.push_back(b.Vertex({p.x(), p.y(), hi}));
      return ids;
    };
    const std::vector<int> left = column(s, s_lo, s_hi, s_mid),
                           right = column(e, e_lo, e_hi, e_mid);
    size_t i = 0, j = 0;
    while (i + 1 < left.size() || j + 1 < right.size()) {
      const bool advance_right =
          i + 1 >= left.size() ||
          (j + 1 < right.size() && b.Z(right[j + 1]) - e_lo <= b.Z(left[i + 1]) - s_lo);
      if (advance_right) {
        b.Triangle(left[i], right[j], right[j + 1], SurfaceKind::kWall);
        ++j;
      } else {
        b.Triangle(left[i], right[j], left[i + 1], SurfaceKind::kWall);
        ++i;
      }
    }
  };
  // Facing the right of p -> q when the first profile is the higher one, else the left.
  auto wall = [&](const Eigen::Vector2d& p, double p1, double p2, const std::vector<double>& pm,
                  const Eigen::Vector2d& q, double q1, double q2, const std::vector<double>& qm,
                  bool first_higher) {
    if (first_higher) {
      strip(p, p2, p1, pm, q, q2, q1, qm);
    } else {
      strip(q, q1, q2, qm, p, p1, p2, pm);
    }
  };
  const double du = h1u - h2u, dv = h1v - h2v;
  if (du >= -1e-12 && dv >= -1e-12) {
    wall(u, h1u, h2u, mid_u, v, h1v, h2v, mid_v, true);
  } else if (du <= 1e-12 && dv <= 1e-12) {
    wall(u, h1u, h2u, mid_u, v, h1v, h2v, mid_v, false);
  } else {
    const double t = du / (du - dv);
    const Eigen::Vector2d x = u + t * (v - u);
    const double hx = h1u + t * (h1v - h1u);
    wall(u, h1u, h2u, mid_u, x, hx, hx, {}, du > 0);
    wall(x, hx, hx, {}, v, h1v, h2v, mid_v, dv > 0);
  }
}

}  // namespace geolift::lift
