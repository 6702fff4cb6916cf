// Triangles into a feature's mesh, and vertical walls between two height profiles: shared by the
// stairs and meshes passes.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "lift/model.h"

namespace geolift::lift {

class MeshBuilder {
 public:
  explicit MeshBuilder(FeatureMesh& mesh) : mesh_(mesh) {}
  int Vertex(const Eigen::Vector3d& p) {
    mesh_.vertices.push_back(p);
    return static_cast<int>(mesh_.vertices.size()) - 1;
  }
  // Adds the triangle unless it is degenerate.
  void Triangle(int a, int b, int c, SurfaceKind kind) {
    const Eigen::Vector3d& pa = mesh_.vertices[a];
    const Eigen::Vector3d& pb = mesh_.vertices[b];
    const Eigen::Vector3d& pc = mesh_.vertices[c];
    if ((pb - pa).cross(pc - pa).norm() < 1e-12) return;  // degenerate
    mesh_.triangles.push_back({a, b, c});
    mesh_.kinds.push_back(kind);
  }
  double Z(int id) const { return mesh_.vertices[id].z(); }
  size_t Triangles() const { return mesh_.triangles.size(); }
  void SetKind(size_t triangle, SurfaceKind kind) { mesh_.kinds[triangle] = kind; }

 private:
  FeatureMesh& mesh_;
};

// A vertical wall between two height profiles along the edge u -> v of the plan: profile 1 (the
// face on the left of u -> v) at h1u, h1v, profile 2 (on the right) at h2u, h2v; it faces the lower
// side. `mid_u`/`mid_v` are the other sheet heights at u and v: the wall's vertical edges are split
// there so that walls meeting at a vertex share their edges (no vertical T-junctions). Handles
// profiles that cross.
void AddWall(MeshBuilder& b, const Eigen::Vector2d& u, const Eigen::Vector2d& v, double h1u,
             double h2u, double h1v, double h2v, const std::vector<double>& mid_u,
             const std::vector<double>& mid_v);

}  // namespace geolift::lift
