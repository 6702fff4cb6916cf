#include "lift/meshes.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>

#include "core/error.h"
#include "core/parallel.h"
#include "lift/mesh_builder.h"
#include "lift/triangulate.h"
#include "lift/weld.h"

namespace geolift::lift {

LiftedModel BuildMeshes(const LiftInput& input, const RuleOf& rule_of, const PartitionedMap& map,
                        const Heights& heights, const Stitched& stitched,
                        const std::vector<std::optional<StairPlan>>& stair_plans,
                        LiftReport& report, std::vector<int64_t>& sheet_features,
                        const MeshSink& sink) {
  const auto& features = input.features;
  const std::vector<Face>& faces = map.faces;
  const Partition& partition = map.partition;
  const std::vector<FeatureHeights>& fh = heights.features;
  const std::vector<std::vector<int>>& faces_at = stitched.faces_at.faces;
  LiftedModel model;
  std::vector<int> mesh_of(features.size(), -1);
  auto mesh_for = [&](int feature) -> FeatureMesh& {
    if (mesh_of[feature] < 0) {
      mesh_of[feature] = static_cast<int>(model.meshes.size());
      FeatureMesh m;
      const LiftFeature& f = features[feature];
      m.feature_id = f.id;
      m.source_id = f.source_id;
      m.layer = f.layer;
      m.label = f.label;
      m.rule = rule_of[feature]->name;
      m.height_source = fh[feature].source;
      m.height_points = fh[feature].points;
      m.attributes = f.attributes;
      m.elevated = !rule_of[feature]->stitch && rule_of[feature]->kind != LiftKind::kBuilding;
      if (rule_of[feature]->kind == LiftKind::kBuilding) {
        m.solid = true;
        m.roof_height_m = fh[feature].roof_m;
      }
      m.base_height_m = fh[feature].base_m;
      model.meshes.push_back(std::move(m));
    }
    return model.meshes[mesh_of[feature]];
  };

  // Each face's 2D points (its ring vertices, then its TIN's interior points) and their
  // triangulation (CGAL's, most of this step) are independent of the other faces': made on every
  // core first, then assembled into the meshes in face order. Stairs triangulate with their cut
  // lines (and, when they keep to a surface, as the others).
  struct FaceTriangles {
    FacePoints points;
    std::vector<std::array<int, 3>> triangles;
    std::string error;
  };
  std::vector<FaceTriangles> face_triangles(faces.size());
  auto triangulate = [](FaceTriangles& out) {
    try {
      out.triangles = TriangulatePolygon(out.points.pts, out.points.rings, out.points.interior);
    } catch (const Error& e) {
      out.error = e.what();
    }
  };
  ParallelFor(faces.size(), [&](size_t fi) {
    face_triangles[fi].points = FlattenFace(faces[fi], partition, heights.faces[fi].tin_points);
    if (!stair_plans[fi]) triangulate(face_triangles[fi]);
  });
  // A building's mesh is final after its feature's last face (walls go to ground meshes only);
  // every other mesh after the walls.
  std::vector<size_t> last_face(features.size(), 0);
  for (size_t fi = 0; fi < faces.size(); ++fi) last_face[faces[fi].feature] = fi;
  std::vector<char> sunk;  // per mesh
  auto is_sunk = [&](int m) { return static_cast<size_t>(m) < sunk.size() && sunk[m]; };
  // A mesh is final here; it goes to the sink once all are welded together (no edge under 2 mm,
  // val3dity snaps at 1 mm; together, so that no crack opens between neighbours).
  std::vector<int> final_order;
  auto sink_mesh = [&](int m) {
    if (is_sunk(m)) return;
    if (sunk.size() <= static_cast<size_t>(m)) sunk.resize(m + 1, 0);
    sunk[m] = 1;
    final_order.push_back(m);
  };
  auto assemble = [&](size_t fi) {
    const Face& face = faces[fi];
    const std::unordered_map<int, double>& final_height = stitched.final_height[fi];
    const std::vector<Eigen::Vector3d>& tin_points = heights.faces[fi].tin_points;
    const LiftFeature& f = features[face.feature];
    FeatureMesh& mesh = mesh_for(face.feature);
    MeshBuilder b(mesh);
    const FacePoints& fp = face_triangles[fi].points;
    const std::vector<Eigen::Vector2d>& pts = fp.pts;
    const std::vector<std::vector<int>>& rings = fp.rings;
    const std::vector<int>& ring_vertex = fp.ring_vertex;
    if (const auto& plan = stair_plans[fi]) {
      if (BuildStairs(face, *plan, partition, final_height, b, report)) return;
      triangulate(face_triangles[fi]);
    }
    if (!face_triangles[fi].error.empty()) {
      report.problems.push_back(fmt::format("feature {} ({} {}): {}", f.id, f.layer, f.source_id,
                                            face_triangles[fi].error));
      return;
    }
    const std::vector<std::array<int, 3>> tris = std::move(face_triangles[fi].triangles);
    const size_t n_ring = ring_vertex.size();
    auto height_of = [&](int local) {
      return local < static_cast<int>(n_ring) ? final_height.at(ring_vertex[local])
                                              : tin_points[local - n_ring].z();
    };
    if (face.building) {
      const double roof = fh[face.feature].roof_m;
      std::vector<int> top(pts.size()), bottom(pts.size());
      for (size_t i = 0; i < n_ring; ++i) {
        top[i] = b.Vertex({pts[i].x(), pts[i].y(), roof});
        bottom[i] = b.Vertex({pts[i].x(), pts[i].y(), height_of(static_cast<int>(i))});
      }
      for (const auto& t : tris) {
        b.Triangle(top[t[0]], top[t[1]], top[t[2]], SurfaceKind::kRoof);
        b.Triangle(bottom[t[0]], bottom[t[2]], bottom[t[1]], SurfaceKind::kFloor);
      }
      for (const auto& ring : rings) {
        for (size_t i = 0; i < ring.size(); ++i) {
          const int u = ring[i], v = ring[(i + 1) % ring.size()];
          b.Triangle(bottom[u], bottom[v], top[v], SurfaceKind::kWall);
          b.Triangle(bottom[u], top[v], top[u], SurfaceKind::kWall);
        }
      }
    } else {
      std::vector<int> ids(pts.size());
      for (size_t i = 0; i < pts.size(); ++i)
        ids[i] = b.Vertex({pts[i].x(), pts[i].y(), height_of(static_cast<int>(i))});
      for (const auto& t : tris) b.Triangle(ids[t[0]], ids[t[1]], ids[t[2]], SurfaceKind::kGround);
    }
  };
  for (size_t fi = 0; fi < faces.size(); ++fi) {
    assemble(fi);
    const Face& face = faces[fi];
    if (face.building && last_face[face.feature] == fi && mesh_of[face.feature] >= 0)
      sink_mesh(mesh_of[face.feature]);
  }

  // Walls closing the jumps between stitched neighbours, in the ground face's mesh (the higher of
  // two ground faces; the ground face next to a building).
  struct EdgeUse {
    int face;
    int from, to;
  };
  std::unordered_map<int64_t, std::vector<EdgeUse>> edges;
  for (size_t k = 0; k < faces.size(); ++k) {
    if (!faces[k].stitched) continue;
    for (const auto& ring : faces[k].rings) {
      for (size_t i = 0; i < ring.size(); ++i) {
        const int a = ring[i], c = ring[(i + 1) % ring.size()];
        edges[(static_cast<int64_t>(std::min(a, c)) << 32) | std::max(a, c)].push_back(
            {static_cast<int>(k), a, c});
      }
    }
  }
  // The walls in the order of their edges' places (not of the hash map, nor of the vertex ids:
  // a tile's lift numbers the vertices its own way), so that a mesh's triangles come in the same
  // order whichever part of the map is lifted with it.
  std::vector<std::pair<std::array<double, 4>, const std::vector<EdgeUse>*>> by_place;
  by_place.reserve(edges.size());
  for (const auto& [key, uses] : edges) {
    const Eigen::Vector2d& p = partition.vertices[static_cast<size_t>(key >> 32)];
    const Eigen::Vector2d& q = partition.vertices[static_cast<size_t>(key & 0xffffffff)];
    const bool p_first = std::make_pair(p.x(), p.y()) < std::make_pair(q.x(), q.y());
    const Eigen::Vector2d& a = p_first ? p : q;
    const Eigen::Vector2d& c = p_first ? q : p;
    by_place.push_back({{a.x(), a.y(), c.x(), c.y()}, &uses});
  }
  std::sort(by_place.begin(), by_place.end(),
            [](const auto& l, const auto& r) { return l.first < r.first; });
  for (const auto& [place, uses_of_edge] : by_place) {
    const std::vector<EdgeUse>& uses = *uses_of_edge;
    if (uses.size() != 2 || uses[0].face == uses[1].face) {
      if (uses.size() > 2) {
        report.problems.push_back(fmt::format(
            "{} map polygons share the edge at ({:.2f}, {:.2f}): they overlap", uses.size(),
            partition.vertices[uses[0].from].x(), partition.vertices[uses[0].from].y()));
      }
      continue;
    }
    const Face& f1 = faces[uses[0].face];
    const Face& f2 = faces[uses[1].face];
    if (f1.building && f2.building) continue;
    const std::unordered_map<int, double>& z1 = stitched.final_height[uses[0].face];
    const std::unordered_map<int, double>& z2 = stitched.final_height[uses[1].face];
    const int u = uses[0].from, v = uses[0].to;
    const double h1u = z1.at(u), h1v = z1.at(v);
    const double h2u = z2.at(u), h2v = z2.at(v);
    if (std::abs(h1u - h2u) < 1e-9 && std::abs(h1v - h2v) < 1e-9) continue;
    int owner;
    if (f1.building) {
      owner = 1;
    } else if (f2.building) {
      owner = 0;
    } else {
      owner = (h1u + h1v >= h2u + h2v) ? 0 : 1;
    }
    FeatureMesh& mesh = mesh_for(faces[uses[owner].face].feature);
    if (is_sunk(mesh_of[faces[uses[owner].face].feature]))
      Fail("internal: feature {} got a wall after its mesh was final", mesh.feature_id);
    MeshBuilder b(mesh);
    const size_t before = mesh.triangles.size();
    // Face 1 lies left of u -> v (its rings are oriented), face 2 right of it.
    auto sheet_heights = [&](int vertex) {
      std::vector<double> hs;
      if (static_cast<size_t>(vertex) < faces_at.size()) {
        for (int k : faces_at[static_cast<size_t>(vertex)])
          hs.push_back(stitched.final_height[k].at(vertex));
      }
      std::sort(hs.begin(), hs.end());
      return hs;
    };
    AddWall(b, partition.vertices[u], partition.vertices[v], h1u, h2u, h1v, h2v, sheet_heights(u),
            sheet_heights(v));
    report.walls += static_cast<int64_t>(mesh.triangles.size() - before);
  }

  for (size_t m = 0; m < model.meshes.size(); ++m) sink_mesh(static_cast<int>(m));
  WeldMeshes(model.meshes);
  if (sink) {
    for (int m : final_order) sink(model.meshes[m]);
  }
  sheet_features.clear();
  for (const Face& face : faces) {
    if (face.stitched) sheet_features.push_back(features[face.feature].id);
  }
  std::sort(sheet_features.begin(), sheet_features.end());
  sheet_features.erase(std::unique(sheet_features.begin(), sheet_features.end()),
                       sheet_features.end());
  return model;
}

}  // namespace geolift::lift
