#include "lift/triangulate.h"

#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>

#include <list>
#include <map>
#include <set>

#include "core/error.h"

namespace geolift::lift {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
struct FaceInfo {
  int nesting = -1;  // 0 outside, 1 inside the exterior, 2 inside a hole, ...
  bool InDomain() const { return nesting % 2 == 1; }
};
using Vb = CGAL::Triangulation_vertex_base_with_info_2<int, Kernel>;
using Fbi = CGAL::Triangulation_face_base_with_info_2<FaceInfo, Kernel>;
using Fb = CGAL::Constrained_triangulation_face_base_2<Kernel, Fbi>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<Kernel, Tds, CGAL::Exact_predicates_tag>;

// Flood fill from the infinite face: crossing a constrained edge enters the next nesting level
// (the usual way to mark the domain of a polygon with holes in a CDT).
// Only ring edges change the level; `is_ring` tells them from inner constraints.
template <typename IsRing>
void MarkDomains(Cdt& cdt, const IsRing& is_ring) {
  std::list<Cdt::Edge> border;
  auto flood = [&](Cdt::Face_handle start, int level) {
    if (start->info().nesting != -1) return;
    std::list<Cdt::Face_handle> queue{start};
    while (!queue.empty()) {
      Cdt::Face_handle f = queue.front();
      queue.pop_front();
      if (f->info().nesting != -1) continue;
      f->info().nesting = level;
      for (int i = 0; i < 3; ++i) {
        Cdt::Edge e(f, i);
        Cdt::Face_handle n = f->neighbor(i);
        if (n->info().nesting != -1) continue;
        if (cdt.is_constrained(e) && is_ring(e)) {
          border.push_back(e);
        } else {
          queue.push_back(n);
        }
      }
    }
  };
  flood(cdt.infinite_face(), 0);
  while (!border.empty()) {
    Cdt::Edge e = border.front();
    border.pop_front();
    Cdt::Face_handle n = e.first->neighbor(e.second);
    if (n->info().nesting == -1) flood(n, e.first->info().nesting + 1);
  }
}

// Inserts a point; a new vertex is named by its index, a repeated position keeps its first name.
Cdt::Vertex_handle Insert(Cdt& cdt, const std::vector<Eigen::Vector2d>& points, int index) {
  const auto before = cdt.number_of_vertices();
  Cdt::Vertex_handle v = cdt.insert(Cdt::Point(points[index].x(), points[index].y()));
  if (cdt.number_of_vertices() > before) v->info() = index;
  return v;
}

}  // namespace

std::vector<std::array<int, 3>> TriangulatePolygon(
    const std::vector<Eigen::Vector2d>& points, const std::vector<std::vector<int>>& rings,
    const std::vector<int>& interior, const std::vector<std::array<int, 2>>& inner_segments) {
  Cdt cdt;
  std::set<std::pair<int, int>> inner;
  try {
    for (const std::vector<int>& ring : rings) {
      if (ring.size() < 3) continue;
      std::vector<Cdt::Vertex_handle> handles;
      handles.reserve(ring.size());
      for (int index : ring) handles.push_back(Insert(cdt, points, index));
      for (size_t i = 0; i < handles.size(); ++i) {
        Cdt::Vertex_handle a = handles[i], b = handles[(i + 1) % handles.size()];
        if (a != b) cdt.insert_constraint(a, b);
      }
    }
    for (int index : interior) Insert(cdt, points, index);
    for (const auto& [a, b] : inner_segments) {
      Cdt::Vertex_handle va = Insert(cdt, points, a), vb = Insert(cdt, points, b);
      if (va == vb) continue;
      cdt.insert_constraint(va, vb);
      inner.emplace(std::min(va->info(), vb->info()), std::max(va->info(), vb->info()));
    }
  } catch (const CGAL::Failure_exception& e) {
    Fail("the polygon's rings cross each other; it cannot be triangulated ({})", e.message());
  }
  // No area (nothing, or every point on a line: a polygon that snapping collapsed): no triangle.
  if (cdt.dimension() < 2) return {};
  MarkDomains(cdt, [&](const Cdt::Edge& e) {
    if (inner.empty()) return true;
    const int a = e.first->vertex(Cdt::cw(e.second))->info(),
              b = e.first->vertex(Cdt::ccw(e.second))->info();
    return !inner.count({std::min(a, b), std::max(a, b)});
  });
  std::vector<std::array<int, 3>> triangles;
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    if (!f->info().InDomain()) continue;
    triangles.push_back({f->vertex(0)->info(), f->vertex(1)->info(), f->vertex(2)->info()});
  }
  return triangles;
}

std::vector<int> RefineTin(const std::vector<Eigen::Vector2d>& ring_points,
                           const std::vector<double>& z, const std::vector<std::vector<int>>& rings,
                           const std::vector<Eigen::Vector3d>& candidates, double tolerance_m,
                           int max_points) {
  Cdt cdt;
  std::vector<double> height = z;  // by vertex info: ring points first, then chosen candidates
  const int n_ring = static_cast<int>(ring_points.size());
  try {
    for (const std::vector<int>& ring : rings) {
      if (ring.size() < 3) continue;
      std::vector<Cdt::Vertex_handle> handles;
      for (int index : ring) handles.push_back(Insert(cdt, ring_points, index));
      for (size_t i = 0; i < handles.size(); ++i) {
        Cdt::Vertex_handle a = handles[i], b = handles[(i + 1) % handles.size()];
        if (a != b) cdt.insert_constraint(a, b);
      }
    }
  } catch (const CGAL::Failure_exception& e) {
    Fail("the polygon's rings cross each other; it cannot be triangulated ({})", e.message());
  }
  for (const auto& c : candidates) height.push_back(c.z());
  std::vector<bool> used(candidates.size(), false);
  std::vector<int> chosen;
  Cdt::Face_handle hint;
  for (int round = 0; round < 12 && static_cast<int>(chosen.size()) < max_points; ++round) {
    // The worst candidate per triangle of the current surface.
    std::map<Cdt::Face_handle, std::pair<double, int>> worst;
    for (size_t c = 0; c < candidates.size(); ++c) {
      if (used[c]) continue;
      const Cdt::Point p(candidates[c].x(), candidates[c].y());
      Cdt::Locate_type type;
      int li;
      Cdt::Face_handle f = cdt.locate(p, type, li, hint);
      if (type == Cdt::OUTSIDE_CONVEX_HULL || type == Cdt::OUTSIDE_AFFINE_HULL ||
          cdt.is_infinite(f))
        continue;
      hint = f;
      const auto& a = f->vertex(0)->point();
      const auto& b = f->vertex(1)->point();
      const auto& q = f->vertex(2)->point();
      const double det = (b.x() - a.x()) * (q.y() - a.y()) - (b.y() - a.y()) * (q.x() - a.x());
      if (std::abs(det) < 1e-12) continue;
      const double l1 =
          ((p.x() - a.x()) * (q.y() - a.y()) - (p.y() - a.y()) * (q.x() - a.x())) / det;
      const double l2 =
          ((b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x())) / det;
      const double za = height[f->vertex(0)->info()], zb = height[f->vertex(1)->info()],
                   zq = height[f->vertex(2)->info()];
      const double r = std::abs(candidates[c].z() - (za + l1 * (zb - za) + l2 * (zq - za)));
      if (r <= tolerance_m) continue;
      auto [it, fresh] = worst.emplace(f, std::make_pair(r, static_cast<int>(c)));
      if (!fresh && r > it->second.first) it->second = {r, static_cast<int>(c)};
    }
    if (worst.empty()) break;
    std::vector<int> round_points;
    for (const auto& [face, best] : worst) round_points.push_back(best.second);
    std::sort(round_points.begin(), round_points.end());
    for (int c : round_points) {
      if (static_cast<int>(chosen.size()) >= max_points) break;
      used[c] = true;
      const auto before = cdt.number_of_vertices();
      Cdt::Vertex_handle v = cdt.insert(Cdt::Point(candidates[c].x(), candidates[c].y()));
      if (cdt.number_of_vertices() > before) {
        v->info() = n_ring + c;
        chosen.push_back(c);
      }
    }
  }
  return chosen;
}

}  // namespace geolift::lift
