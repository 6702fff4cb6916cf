#include "lift/weld.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>
#include <vector>

namespace geolift::lift {

namespace {

struct CellHash {
  size_t operator()(const std::array<int64_t, 3>& c) const {
    return static_cast<size_t>(c[0] * 73856093) ^ static_cast<size_t>(c[1] * 19349663) ^
           static_cast<size_t>(c[2] * 83492791);
  }
};
using Cell = std::array<int64_t, 3>;

Cell CellOf(const Eigen::Vector3d& p, double size) {
  return {static_cast<int64_t>(std::floor(p.x() / size)),
          static_cast<int64_t>(std::floor(p.y() / size)),
          static_cast<int64_t>(std::floor(p.z() / size))};
}

// For every vertex the vertex that replaces it (itself when kept).
std::vector<int> Representatives(const std::vector<Eigen::Vector3d>& vertices, double tolerance) {
  std::vector<int> order(vertices.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const Eigen::Vector3d &p = vertices[a], &q = vertices[b];
    if (p.x() != q.x()) return p.x() < q.x();
    if (p.y() != q.y()) return p.y() < q.y();
    if (p.z() != q.z()) return p.z() < q.z();
    return a < b;
  });
  std::vector<int> rep(vertices.size());
  std::unordered_map<Cell, std::vector<int>, CellHash> kept;  // cells of size `tolerance`
  const double tolerance2 = tolerance * tolerance;
  for (int v : order) {
    const Cell c = CellOf(vertices[v], tolerance);
    int found = -1;
    double best = tolerance2;
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dz = -1; dz <= 1; ++dz) {
          auto it = kept.find({c[0] + dx, c[1] + dy, c[2] + dz});
          if (it == kept.end()) continue;
          for (int k : it->second) {
            const double d2 = (vertices[k] - vertices[v]).squaredNorm();
            if (d2 < best) best = d2, found = k;
          }
        }
      }
    }
    if (found >= 0) {
      rep[v] = found;
    } else {
      rep[v] = v;
      kept[c].push_back(v);
    }
  }
  return rep;
}

}  // namespace

WeldReport WeldMesh(FeatureMesh& mesh, double tolerance_m) {
  WeldReport report;
  if (mesh.triangles.empty() || tolerance_m <= 0) return report;
  const std::vector<int> rep = Representatives(mesh.vertices, tolerance_m);
  std::vector<char> used(mesh.vertices.size(), 0);
  for (const auto& t : mesh.triangles)
    for (int v : t) used[v] = 1;
  for (size_t v = 0; v < rep.size(); ++v)
    report.merged_vertices += used[v] && rep[v] != static_cast<int>(v);
  size_t out = 0;
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    const std::array<int, 3> t = {rep[mesh.triangles[i][0]], rep[mesh.triangles[i][1]],
                                  rep[mesh.triangles[i][2]]};
    const Eigen::Vector3d& a = mesh.vertices[t[0]];
    const bool collapsed = t[0] == t[1] || t[1] == t[2] || t[0] == t[2] ||
                           (mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a).norm() < 1e-12;
    if (collapsed) {
      ++report.dropped_triangles;
      continue;
    }
    mesh.triangles[out] = t;
    mesh.kinds[out] = mesh.kinds[i];
    ++out;
  }
  mesh.triangles.resize(out);
  mesh.kinds.resize(out);
  return report;
}

}  // namespace geolift::lift
