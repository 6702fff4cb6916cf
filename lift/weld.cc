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

// Drops the triangles (and their kinds) that have a repeated vertex or no area.
int64_t DropCollapsed(FeatureMesh& mesh) {
  int64_t dropped = 0;
  size_t out = 0;
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    const std::array<int, 3>& t = mesh.triangles[i];
    const Eigen::Vector3d& a = mesh.vertices[t[0]];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2] ||
        (mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a).norm() < 1e-12) {
      ++dropped;
      continue;
    }
    mesh.triangles[out] = t;
    mesh.kinds[out] = mesh.kinds[i];
    ++out;
  }
  mesh.triangles.resize(out);
  mesh.kinds.resize(out);
  return dropped;
}

}  // namespace

WeldReport WeldMeshes(std::vector<FeatureMesh>& meshes, double tolerance_m) {
  WeldReport report;
  if (tolerance_m <= 0) return report;
  std::vector<Eigen::Vector3d> all;
  std::vector<size_t> first(meshes.size() + 1, 0);
  for (size_t m = 0; m < meshes.size(); ++m) {
    first[m] = all.size();
    all.insert(all.end(), meshes[m].vertices.begin(), meshes[m].vertices.end());
  }
  first[meshes.size()] = all.size();
  const std::vector<int> rep = Representatives(all, tolerance_m);
  for (size_t m = 0; m < meshes.size(); ++m) {
    FeatureMesh& mesh = meshes[m];
    if (mesh.triangles.empty()) continue;
    // The mesh's own vertex for each place: the first of its vertices there.
    std::unordered_map<int, int> local_of_place;
    std::vector<int> remap(mesh.vertices.size());
    std::vector<char> used(mesh.vertices.size(), 0);
    for (const auto& t : mesh.triangles)
      for (int v : t) used[v] = 1;
    for (size_t v = 0; v < mesh.vertices.size(); ++v) {
      const int place = rep[first[m] + v];
      const auto [it, inserted] = local_of_place.emplace(place, static_cast<int>(v));
      remap[v] = it->second;
      if (inserted) mesh.vertices[v] = all[static_cast<size_t>(place)];
      if (used[v] && place != static_cast<int>(first[m] + v)) ++report.merged_vertices;
    }
    for (auto& t : mesh.triangles)
      for (int& v : t) v = remap[v];
    report.dropped_triangles += DropCollapsed(mesh);
  }
  return report;
}

WeldReport WeldMesh(FeatureMesh& mesh, double tolerance_m) {
  std::vector<FeatureMesh> one(1);
  one[0] = std::move(mesh);
  const WeldReport report = WeldMeshes(one, tolerance_m);
  mesh = std::move(one[0]);
  return report;
}

}  // namespace geolift::lift
