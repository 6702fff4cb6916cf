#include "lift/stairs.h"

#include <array>
#include <cmath>
#include <limits>
#include <map>

#include "core/error.h"
#include "lift/triangulate.h"

namespace geolift::lift {
namespace {

std::optional<StairPlan> PlanOf(const Face& face, const FaceHeights& heights,
                                const std::unordered_map<int, double>& final_height,
                                const Partition& partition) {
  if (face.building || !face.stitched || face.rule->kind != LiftKind::kStairs) return std::nullopt;
  StairPlan plan;
  plan.z_low = std::numeric_limits<double>::infinity();
  plan.z_high = -plan.z_low;
  Eigen::Vector2d p_low = Eigen::Vector2d::Zero(), p_high = Eigen::Vector2d::Zero();
  for (const auto& ring : face.rings) {
    for (int v : ring) {
      const double z = final_height.at(v);
      if (z < plan.z_low) plan.z_low = z, p_low = partition.vertices[v];
      if (z > plan.z_high) plan.z_high = z, p_high = partition.vertices[v];
    }
  }
  const double rise = face.rule->rise_m;
  if (!(plan.z_high - plan.z_low >= rise / 2)) return std::nullopt;
  plan.d = heights.plane && heights.plane->head<2>().norm() > 1e-6
               ? Eigen::Vector2d(heights.plane->head<2>())
               : Eigen::Vector2d(p_high - p_low);
  if (plan.d.norm() < 1e-9) return std::nullopt;
  plan.d.normalize();
  plan.s_lo = std::numeric_limits<double>::infinity();
  double s_hi = -plan.s_lo;
  for (const auto& ring : face.rings) {
    for (int v : ring) {
      plan.s_lo = std::min(plan.s_lo, plan.d.dot(partition.vertices[v]));
      s_hi = std::max(s_hi, plan.d.dot(partition.vertices[v]));
    }
  }
  plan.n = std::max(2, static_cast<int>(std::lround((plan.z_high - plan.z_low) / rise)) + 1);
  plan.band = (s_hi - plan.s_lo) / plan.n;
  if (!(plan.band > 1e-3)) return std::nullopt;
  // A vertex exactly on a cut line would need a riser ending in a corner: keep such faces simple.
  for (const auto& ring : face.rings) {
    for (int v : ring) {
      const double s = plan.d.dot(partition.vertices[v]);
      for (int k = 1; k < plan.n; ++k) {
        if (std::abs(s - plan.Cut(k)) < 1e-6) return std::nullopt;
      }
    }
  }
  return plan;
}

}  // namespace

std::vector<std::optional<StairPlan>> PlanStairs(PartitionedMap& map, Heights& heights,
                                                 Stitched& stitched) {
  std::vector<Face>& faces = map.faces;
  Partition& partition = map.partition;
  std::vector<std::optional<StairPlan>> stair_plans(faces.size());
  std::map<std::pair<int, int>, std::vector<int>> inserted;  // directed edge -> new vertices
  for (size_t fi = 0; fi < faces.size(); ++fi) {
    stair_plans[fi] = PlanOf(faces[fi], heights.faces[fi], stitched.final_height[fi], partition);
    if (!stair_plans[fi]) continue;
    const StairPlan& plan = *stair_plans[fi];
    const Face& face = faces[fi];
    const std::unordered_map<int, double>& final_height = stitched.final_height[fi];
    for (const auto& ring : face.rings) {
      for (size_t i = 0; i < ring.size(); ++i) {
        const int u = ring[i], v = ring[(i + 1) % ring.size()];
        if (inserted.count({u, v}) || inserted.count({v, u})) continue;
        const Eigen::Vector2d a = partition.vertices[u], c = partition.vertices[v];
        const double za = final_height.at(u), zc = final_height.at(v);
        const double sa = plan.d.dot(a), sc = plan.d.dot(c);
        std::vector<double> ts = {0.0, 1.0};
        for (int k = 1; k < plan.n; ++k) {
          const double t = (plan.Cut(k) - sa) / (sc - sa);
          if (std::abs(sc - sa) > 1e-12 && t > 1e-9 && t < 1 - 1e-9) ts.push_back(t);
        }
        std::sort(ts.begin(), ts.end());
        std::vector<double> all = ts;
        for (size_t j = 0; j + 1 < ts.size(); ++j) {
          const double tm = (ts[j] + ts[j + 1]) / 2;
          const double z = plan.Tread(plan.BandOf(sa + tm * (sc - sa)));
          const double du = z - (za + ts[j] * (zc - za)), dv = z - (za + ts[j + 1] * (zc - za));
          if ((du > 1e-9 && dv < -1e-9) || (du < -1e-9 && dv > 1e-9))
            all.push_back(ts[j] + du / (du - dv) * (ts[j + 1] - ts[j]));
        }
        std::sort(all.begin(), all.end());
        std::vector<int> ids;
        for (double t : all) {
          if (t <= 1e-9 || t >= 1 - 1e-9) continue;
          ids.push_back(static_cast<int>(partition.vertices.size()));
          partition.vertices.push_back(a + t * (c - a));
        }
        if (!ids.empty()) inserted[{u, v}] = std::move(ids);
      }
    }
  }
  if (inserted.empty()) return stair_plans;
  for (size_t fi = 0; fi < faces.size(); ++fi) {
    Face& face = faces[fi];
    for (auto& ring : face.rings) {
      std::vector<int> out;
      for (size_t i = 0; i < ring.size(); ++i) {
        const int u = ring[i], v = ring[(i + 1) % ring.size()];
        out.push_back(u);
        std::vector<int> ids;
        if (auto it = inserted.find({u, v}); it != inserted.end()) {
          ids = it->second;
        } else if (auto jt = inserted.find({v, u}); jt != inserted.end()) {
          ids.assign(jt->second.rbegin(), jt->second.rend());
        }
        const Eigen::Vector2d a = partition.vertices[u], c = partition.vertices[v];
        for (int id : ids) {
          const double t = (partition.vertices[id] - a).dot(c - a) / (c - a).squaredNorm();
          for (auto* h : {&heights.faces[fi].height, &stitched.final_height[fi]}) {
            if (h->count(u) && h->count(v)) (*h)[id] = h->at(u) + t * (h->at(v) - h->at(u));
          }
          if (face.stitched) stitched.faces_at.At(id).push_back(static_cast<int>(fi));
          out.push_back(id);
        }
      }
      ring = std::move(out);
    }
  }
  return stair_plans;
}

bool BuildStairs(const Face& face, const StairPlan& plan, const Partition& partition,
                 const std::unordered_map<int, double>& final_height, MeshBuilder& b,
                 LiftReport& report) {
  const Eigen::Vector2d d = plan.d;
  const int n = plan.n;
  auto tread = [&](int k) { return plan.Tread(k); };
  auto band_of = [&](double s) { return plan.BandOf(s); };
  const FacePoints outline = FlattenFace(face, partition);
  const std::vector<Eigen::Vector2d>& pts = outline.pts;
  const std::vector<std::vector<int>>& rings = outline.rings;
  std::vector<double> line_z;
  std::vector<int> cut_of;
  for (size_t i = 0; i < pts.size(); ++i) {
    line_z.push_back(final_height.at(outline.ring_vertex[i]));
    int cut = -1;
    const double s = d.dot(pts[i]);
    for (int k = 1; k < n; ++k) {
      if (std::abs(s - plan.Cut(k)) < 1e-7) cut = k;
    }
    cut_of.push_back(cut);
  }
  // Inner constraints: along each cut, the crossings in order, paired inside-outside.
  const Eigen::Vector2d across(-d.y(), d.x());
  std::vector<std::array<int, 2>> segments;
  std::vector<int> segment_cut;
  for (int k = 1; k < n; ++k) {
    std::vector<std::pair<double, int>> on;
    for (size_t i = 0; i < pts.size(); ++i) {
      if (cut_of[i] == k) on.emplace_back(across.dot(pts[i]), static_cast<int>(i));
    }
    std::sort(on.begin(), on.end());
    if (on.size() % 2 != 0) return false;
    for (size_t i = 0; i + 1 < on.size(); i += 2) {
      segments.push_back({on[i].second, on[i + 1].second});
      segment_cut.push_back(k);
    }
  }
  std::vector<std::array<int, 3>> tris;
  try {
    tris = TriangulatePolygon(pts, rings, {}, segments);
  } catch (const Error&) {
    return false;
  }
  std::map<std::pair<int, int>, int> ids;  // (point, band) -> vertex
  auto vertex = [&](int point, int k) {
    auto [it, fresh] = ids.emplace(std::make_pair(point, k), 0);
    if (fresh) it->second = b.Vertex({pts[point].x(), pts[point].y(), tread(k)});
    return it->second;
  };
  for (const auto& t : tris) {
    const Eigen::Vector2d c = (pts[t[0]] + pts[t[1]] + pts[t[2]]) / 3;
    const int k = band_of(d.dot(c));
    b.Triangle(vertex(t[0], k), vertex(t[1], k), vertex(t[2], k), SurfaceKind::kTread);
  }
  auto relabel_from = [&](size_t first, SurfaceKind kind) {
    for (size_t t = first; t < b.Triangles(); ++t) b.SetKind(t, kind);
  };
  // Risers: between the treads on either side of each cut segment.
  for (size_t i = 0; i < segments.size(); ++i) {
    const int k = segment_cut[i];
    const int p = segments[i][0], q = segments[i][1];
    const Eigen::Vector2d dir = pts[q] - pts[p];
    const bool high_on_left = Eigen::Vector2d(-dir.y(), dir.x()).dot(d) > 0;
    const double left = high_on_left ? tread(k) : tread(k - 1),
                 right = high_on_left ? tread(k - 1) : tread(k);
    const size_t before = b.Triangles();
    AddWall(b, pts[p], pts[q], left, right, left, right, {line_z[p]}, {line_z[q]});
    relabel_from(before, SurfaceKind::kRiser);
  }
  // Fills along the outline: the face is on the left of its oriented rings.
  for (const auto& ring : rings) {
    for (size_t i = 0; i < ring.size(); ++i) {
      const int p = ring[i], q = ring[(i + 1) % ring.size()];
      const int k = band_of(d.dot((pts[p] + pts[q]) / 2));
      auto mids = [&](int point) {
        std::vector<double> m;
        if (cut_of[point] > 0) m = {tread(cut_of[point] - 1), tread(cut_of[point])};
        return m;
      };
      AddWall(b, pts[p], pts[q], tread(k), line_z[p], tread(k), line_z[q], mids(p), mids(q));
    }
  }
  ++report.stairs;
  report.stair_steps += n;
  return true;
}

}  // namespace geolift::lift
