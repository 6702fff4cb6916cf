#include "lift/partition.h"

#include <algorithm>
#include <cmath>

namespace geolift::lift {

void Partition::Reserve(size_t vertex_count) {
  vertices.reserve(vertex_count);
  snap_.reserve(vertex_count);
}

int Partition::VertexAt(const Eigen::Vector2d& p) {
  const int64_t cx = static_cast<int64_t>(std::floor(p.x() / kSnapM));
  const int64_t cy = static_cast<int64_t>(std::floor(p.y() / kSnapM));
  for (int64_t dx = -1; dx <= 1; ++dx) {
    for (int64_t dy = -1; dy <= 1; ++dy) {
      auto it = snap_.find(Key(cx + dx, cy + dy));
      if (it != snap_.end() && (vertices[it->second] - p).norm() <= kSnapM) return it->second;
    }
  }
  vertices.push_back(p);
  snap_[Key(cx, cy)] = static_cast<int>(vertices.size()) - 1;
  return static_cast<int>(vertices.size()) - 1;
}

void Partition::Node(std::vector<Face>& faces) {
  const double cell = 8.0;
  std::unordered_map<int64_t, std::vector<int>> grid;
  grid.reserve(vertices.size());
  for (size_t v = 0; v < vertices.size(); ++v) {
    grid[Key(static_cast<int64_t>(std::floor(vertices[v].x() / cell)),
             static_cast<int64_t>(std::floor(vertices[v].y() / cell)))]
        .push_back(static_cast<int>(v));
  }
  for (Face& face : faces) {
    if (!face.stitched) continue;
    for (auto& ring : face.rings) {
      std::vector<int> noded;
      for (size_t i = 0; i < ring.size(); ++i) {
        const int a = ring[i], b = ring[(i + 1) % ring.size()];
        noded.push_back(a);
        const Eigen::Vector2d pa = vertices[a], pb = vertices[b], ab = pb - pa;
        const double len2 = ab.squaredNorm();
        if (len2 <= 0) continue;
        std::vector<std::pair<double, int>> on_edge;
        const int64_t x0 =
            static_cast<int64_t>(std::floor((std::min(pa.x(), pb.x()) - kSnapM) / cell));
        const int64_t x1 =
            static_cast<int64_t>(std::floor((std::max(pa.x(), pb.x()) + kSnapM) / cell));
        const int64_t y0 =
            static_cast<int64_t>(std::floor((std::min(pa.y(), pb.y()) - kSnapM) / cell));
        const int64_t y1 =
            static_cast<int64_t>(std::floor((std::max(pa.y(), pb.y()) + kSnapM) / cell));
        for (int64_t gx = x0; gx <= x1; ++gx) {
          for (int64_t gy = y0; gy <= y1; ++gy) {
            auto it = grid.find(Key(gx, gy));
            if (it == grid.end()) continue;
            for (int v : it->second) {
              if (v == a || v == b) continue;
              const double t = (vertices[v] - pa).dot(ab) / len2;
              if (t <= 0 || t >= 1) continue;
              if ((pa + t * ab - vertices[v]).norm() <= kSnapM) on_edge.emplace_back(t, v);
            }
          }
        }
        std::sort(on_edge.begin(), on_edge.end());
        for (const auto& [t, v] : on_edge) {
          if (noded.back() != v) noded.push_back(v);
        }
      }
      // Drop repeats (a vertex snapped onto its neighbour).
      std::vector<int> clean;
      for (int v : noded) {
        if (clean.empty() || clean.back() != v) clean.push_back(v);
      }
      while (clean.size() > 1 && clean.front() == clean.back()) clean.pop_back();
      ring = std::move(clean);
    }
    face.rings.erase(std::remove_if(face.rings.begin(), face.rings.end(),
                                    [](const auto& r) { return r.size() < 3; }),
                     face.rings.end());
  }
}

double SignedArea(const Ring& r) {
  double a = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    const auto& p = r[i];
    const auto& q = r[(i + 1) % r.size()];
    a += p.x() * q.y() - q.x() * p.y();
  }
  return a / 2;
}

PolygonRings Oriented(PolygonRings rings) {
  for (size_t k = 0; k < rings.size(); ++k) {
    Ring& r = rings[k];
    while (r.size() > 1 && (r.front() - r.back()).norm() < kSnapM) r.pop_back();
    const bool ccw = SignedArea(r) > 0;
    if ((k == 0) != ccw) std::reverse(r.begin(), r.end());
  }
  return rings;
}

PartitionedMap BuildPartition(const std::vector<std::vector<PolygonRings>>& parts_of,
                              const RuleOf& rule_of) {
  PartitionedMap map;
  Partition& partition = map.partition;
  {
    size_t points = 0;  // at most this many vertices: room for them up front (no rehashing)
    for (size_t i = 0; i < parts_of.size(); ++i) {
      if (!rule_of[i]) continue;
      for (const PolygonRings& part : parts_of[i]) {
        for (const Ring& ring : part) points += ring.size();
      }
    }
    partition.Reserve(points);
  }
  std::vector<Face>& faces = map.faces;
  for (size_t i = 0; i < parts_of.size(); ++i) {
    if (!rule_of[i]) continue;
    for (const PolygonRings& part : parts_of[i]) {
      Face face;
      face.feature = static_cast<int>(i);
      face.rule = rule_of[i];
      face.building = rule_of[i]->kind == LiftKind::kBuilding;
      face.stitched = rule_of[i]->stitch;
      face.original = Oriented(part);
      if (face.original.empty() || face.original[0].size() < 3) continue;
      for (const Ring& ring : face.original) {
        face.rings.emplace_back();
        for (const auto& p : ring) {
          const int v = partition.VertexAt(p);
          if (face.rings.back().empty() || face.rings.back().back() != v)
            face.rings.back().push_back(v);
        }
        while (face.rings.back().size() > 1 &&
               face.rings.back().front() == face.rings.back().back())
          face.rings.back().pop_back();
      }
      faces.push_back(std::move(face));
    }
  }
  partition.Node(faces);
  return map;
}

FacePoints FlattenFace(const Face& face, const Partition& partition,
                       const std::vector<Eigen::Vector3d>& extra) {
  FacePoints fp;
  for (const auto& ring : face.rings) {
    fp.rings.emplace_back();
    for (int v : ring) {
      fp.rings.back().push_back(static_cast<int>(fp.pts.size()));
      fp.pts.push_back(partition.vertices[v]);
      fp.ring_vertex.push_back(v);
    }
  }
  for (const auto& t : extra) {
    fp.interior.push_back(static_cast<int>(fp.pts.size()));
    fp.pts.push_back(t.head<2>());
  }
  return fp;
}

}  // namespace geolift::lift
