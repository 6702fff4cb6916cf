#include "lift/overlay.h"

#define GEOS_USE_ONLY_R_API
#include <geos_c.h>
#include <spdlog/spdlog.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <limits>
#include <memory>
#include <numeric>
#include <optional>
#include <tuple>
#include <unordered_map>

#include "core/error.h"
#include "core/parallel.h"

namespace geolift::lift {
namespace {

// A GEOS context of this thread's own, recording the last error GEOS reports (GEOS reports by a
// callback and a null result; the caller checks the result and throws).
class GeosContext {
 public:
  GeosContext() : handle_(GEOS_init_r()) {
    if (!handle_) Fail("overlay: GEOS could not be initialised");
    GEOSContext_setErrorMessageHandler_r(handle_, &GeosContext::OnError, this);
  }
  ~GeosContext() { GEOS_finish_r(handle_); }
  GeosContext(const GeosContext&) = delete;
  GeosContext& operator=(const GeosContext&) = delete;

  GEOSContextHandle_t get() const { return handle_; }
  const std::string& last_error() const { return last_error_; }

 private:
  static void OnError(const char* message, void* self) {
    static_cast<GeosContext*>(self)->last_error_ = message ? message : "";
  }
  GEOSContextHandle_t handle_;
  std::string last_error_;
};

struct GeomDeleter {
  GEOSContextHandle_t ctx = nullptr;
  void operator()(GEOSGeometry* g) const {
    if (g) GEOSGeom_destroy_r(ctx, g);
  }
};
using Geom = std::unique_ptr<GEOSGeometry, GeomDeleter>;

struct PreparedDeleter {
  GEOSContextHandle_t ctx = nullptr;
  void operator()(const GEOSPreparedGeometry* g) const {
    if (g) GEOSPreparedGeom_destroy_r(ctx, g);
  }
};
using Prepared = std::unique_ptr<const GEOSPreparedGeometry, PreparedDeleter>;

class Geos {
 public:
  GEOSContextHandle_t ctx() const { return context_.get(); }
  const std::string& last_error() const { return context_.last_error(); }

  // Owns a result; throws with GEOS's message when there is none.
  Geom Own(GEOSGeometry* g, const char* what) const {
    if (!g) Fail("overlay: GEOS {} failed: {}", what, context_.last_error());
    return Geom(g, GeomDeleter{ctx()});
  }

  // A ring closed for GEOS; nullptr for fewer than 3 distinct vertices.
  GEOSGeometry* LinearRing(const Ring& ring) const {
    if (ring.size() < 3) return nullptr;
    std::vector<double> xy;
    xy.reserve(2 * ring.size() + 2);
    for (const Eigen::Vector2d& p : ring) {
      xy.push_back(p.x());
      xy.push_back(p.y());
    }
    xy.push_back(ring.front().x());
    xy.push_back(ring.front().y());
    GEOSCoordSequence* seq = GEOSCoordSeq_copyFromBuffer_r(
        ctx(), xy.data(), static_cast<unsigned>(ring.size() + 1), 0, 0);
    if (!seq) return nullptr;
    return GEOSGeom_createLinearRing_r(ctx(), seq);
  }

  // The parts as one MultiPolygon; nullptr when a part cannot be built (then the feature is left
  // as it is).
  Geom MultiPolygon(const std::vector<PolygonRings>& parts) const {
    std::vector<GEOSGeometry*> polygons;
    auto release = [&] {
      for (GEOSGeometry* g : polygons) GEOSGeom_destroy_r(ctx(), g);
    };
    for (const PolygonRings& part : parts) {
      if (part.empty()) continue;
      GEOSGeometry* shell = LinearRing(part[0]);
      if (!shell) {
        release();
        return Geom(nullptr, GeomDeleter{ctx()});
      }
      std::vector<GEOSGeometry*> holes;
      bool ok = true;
      for (size_t k = 1; k < part.size(); ++k) {
        GEOSGeometry* hole = LinearRing(part[k]);
        if (!hole) {
          ok = false;
          break;
        }
        holes.push_back(hole);
      }
      if (!ok) {
        GEOSGeom_destroy_r(ctx(), shell);
        for (GEOSGeometry* h : holes) GEOSGeom_destroy_r(ctx(), h);
        release();
        return Geom(nullptr, GeomDeleter{ctx()});
      }
      GEOSGeometry* polygon =
          GEOSGeom_createPolygon_r(ctx(), shell, holes.data(), static_cast<unsigned>(holes.size()));
      if (!polygon) {
        release();
        return Geom(nullptr, GeomDeleter{ctx()});
      }
      polygons.push_back(polygon);
    }
    GEOSGeometry* multi = GEOSGeom_createCollection_r(ctx(), GEOS_MULTIPOLYGON, polygons.data(),
                                                      static_cast<unsigned>(polygons.size()));
    if (!multi) release();
    return Geom(multi, GeomDeleter{ctx()});
  }

  // A ring's vertices, open (the closing vertex dropped).
  Ring RingOf(const GEOSGeometry* ring) const {
    const GEOSCoordSequence* seq = GEOSGeom_getCoordSeq_r(ctx(), ring);
    unsigned size = 0;
    if (!seq || !GEOSCoordSeq_getSize_r(ctx(), seq, &size) || size < 4) return {};
    std::vector<double> xy(2 * static_cast<size_t>(size));
    if (!GEOSCoordSeq_copyToBuffer_r(ctx(), seq, xy.data(), 0, 0)) return {};
    Ring out;
    out.reserve(size - 1);
    for (unsigned k = 0; k + 1 < size; ++k) out.emplace_back(xy[2 * k], xy[2 * k + 1]);
    return out;
  }

  // The polygons of a result (Polygon, MultiPolygon or a collection holding them) no thinner than
  // `min_width_m`: a polygon's mean width is taken as twice its area over its perimeter.
  std::vector<PolygonRings> Polygons(const GEOSGeometry* g, double min_width_m) const {
    std::vector<PolygonRings> out;
    const int type = GEOSGeomTypeId_r(ctx(), g);
    if (type == GEOS_POLYGON) {
      double area = 0, perimeter = 0;
      GEOSArea_r(ctx(), g, &area);
      GEOSLength_r(ctx(), g, &perimeter);
      if (area <= 0 || perimeter <= 0 || 2 * area / perimeter < min_width_m) return out;
      PolygonRings rings;
      rings.push_back(RingOf(GEOSGetExteriorRing_r(ctx(), g)));
      if (rings[0].size() < 3) return out;
      const int holes = GEOSGetNumInteriorRings_r(ctx(), g);
      for (int k = 0; k < holes; ++k) {
        Ring hole = RingOf(GEOSGetInteriorRingN_r(ctx(), g, k));
        if (hole.size() >= 3) rings.push_back(std::move(hole));
      }
      out.push_back(std::move(rings));
    } else if (type == GEOS_MULTIPOLYGON || type == GEOS_GEOMETRYCOLLECTION) {
      const int n = GEOSGetNumGeometries_r(ctx(), g);
      for (int k = 0; k < n; ++k) {
        std::vector<PolygonRings> more = Polygons(GEOSGetGeometryN_r(ctx(), g, k), min_width_m);
        for (PolygonRings& p : more) out.push_back(std::move(p));
      }
    }
    return out;
  }

  double Area(const GEOSGeometry* g) const {
    double area = 0;
    GEOSArea_r(ctx(), g, &area);
    return area;
  }

 private:
  GeosContext context_;
};

// Pairs of polygons whose vertex counts multiply to more than this go to GEOS without the quick
// test (which is quadratic).
constexpr int64_t kQuickWork = 4096;

struct Participant {
  size_t feature = 0;
  std::tuple<int, int, size_t> rank;                  // label, layer, index: lower wins
  const std::vector<PolygonRings>* source = nullptr;  // the feature's
  std::vector<PolygonRings> own;                      // snapped (when `snapped`)
  bool snapped = false;                               // a vertex moved
  Eigen::AlignedBox2d box;                            // of the parts
  int64_t vertices = 0;                               // in `parts`
  Geom geom;                                          // of parts()

  const std::vector<PolygonRings>& parts() const { return snapped ? own : *source; }
};

// The ring edges of every participant in a uniform grid, each edge in every cell that its box grown
// by the tolerance meets, so that one cell holds every edge within the tolerance of a point in it.
class EdgeGrid {
 public:
  struct Edge {
    int participant;
    Eigen::Vector2d a, b;
  };
  explicit EdgeGrid(double tolerance_m) : tolerance_m_(tolerance_m) {}
  // Adds the edges of participant k's parts.
  void Add(int k, const std::vector<PolygonRings>& parts) {
    for (const PolygonRings& part : parts) {
      for (const Ring& ring : part) {
        for (size_t i = 0; i < ring.size(); ++i) {
          const Edge e{k, ring[i], ring[(i + 1) % ring.size()]};
          const int64_t x0 = Cell(std::min(e.a.x(), e.b.x()) - tolerance_m_);
          const int64_t x1 = Cell(std::max(e.a.x(), e.b.x()) + tolerance_m_);
          const int64_t y0 = Cell(std::min(e.a.y(), e.b.y()) - tolerance_m_);
          const int64_t y1 = Cell(std::max(e.a.y(), e.b.y()) + tolerance_m_);
          const int id = static_cast<int>(edges_.size());
          edges_.push_back(e);
          for (int64_t x = x0; x <= x1; ++x) {
            for (int64_t y = y0; y <= y1; ++y) cells_[Key(x, y)].push_back(id);
          }
        }
      }
    }
  }
  // The edges within the tolerance of p, and possibly a few more.
  template <typename Fn>
  void ForEachNear(const Eigen::Vector2d& p, Fn&& fn) const {
    auto it = cells_.find(Key(Cell(p.x()), Cell(p.y())));
    if (it == cells_.end()) return;
    for (int id : it->second) fn(edges_[static_cast<size_t>(id)]);
  }

 private:
  static constexpr double kCellM = 16.0;
  static int64_t Cell(double v) { return static_cast<int64_t>(std::floor(v / kCellM)); }
  static int64_t Key(int64_t x, int64_t y) { return (x << 32) ^ (y & 0xffffffff); }
  double tolerance_m_;
  std::vector<Edge> edges_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
};

// Where a vertex of participant `self` goes: onto the boundary of the highest feature above it
// whose boundary comes within the tolerance (its nearest vertex there, else the nearest point of
// its edges); nullopt where none does. Vertices that several features share go to the same place
// (the same boundary is chosen for each, as the choice depends on the place and the ranks only,
// less the feature itself, which ranks below any boundary it takes).
std::optional<Eigen::Vector2d> SnapTarget(const EdgeGrid& grid,
                                          const std::vector<Participant>& participants, size_t self,
                                          const Eigen::Vector2d& v, double tolerance_m) {
  const auto& own_rank = participants[self].rank;
  const Participant* best = nullptr;
  double vertex_d = std::numeric_limits<double>::infinity(), edge_d = vertex_d;
  Eigen::Vector2d vertex_p, edge_p;
  grid.ForEachNear(v, [&](const EdgeGrid::Edge& e) {
    const Participant& other = participants[static_cast<size_t>(e.participant)];
    if (!(other.rank < own_rank)) return;
    const Eigen::Vector2d ab = e.b - e.a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((v - e.a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const Eigen::Vector2d q = e.a + t * ab;
    const double d = (q - v).norm();
    if (d > tolerance_m) return;
    if (best && best->rank < other.rank) return;
    if (!best || other.rank < best->rank) {
      best = &other;
      vertex_d = edge_d = std::numeric_limits<double>::infinity();
    }
    if (d < edge_d) {
      edge_d = d;
      edge_p = q;
    }
    for (const Eigen::Vector2d& c : {e.a, e.b}) {
      const double dc = (c - v).norm();
      if (dc <= tolerance_m && dc < vertex_d) {
        vertex_d = dc;
        vertex_p = c;
      }
    }
  });
  if (!best) return std::nullopt;
  return std::isfinite(vertex_d) ? vertex_p : edge_p;
}

// The participant's rings with every vertex at its snap target; repeated vertices dropped.
bool SnapParts(const EdgeGrid& grid, const std::vector<Participant>& participants, size_t self,
               double tolerance_m, std::vector<PolygonRings>& out) {
  bool moved = false;
  for (const PolygonRings& part : participants[self].parts()) {
    for (const Ring& ring : part) {
      for (const Eigen::Vector2d& v : ring) {
        auto target = SnapTarget(grid, participants, self, v, tolerance_m);
        moved |= target && (*target - v).norm() > 1e-9;
      }
    }
  }
  if (!moved) return false;
  out = participants[self].parts();
  for (PolygonRings& part : out) {
    for (Ring& ring : part) {
      Ring snapped;
      snapped.reserve(ring.size());
      for (const Eigen::Vector2d& v : ring) {
        Eigen::Vector2d p = v;
        if (auto target = SnapTarget(grid, participants, self, v, tolerance_m)) {
          if ((*target - v).norm() > 1e-9) {
            p = *target;
            moved = true;
          }
        }
        if (snapped.empty() || snapped.back() != p) snapped.push_back(p);
      }
      while (snapped.size() > 1 && snapped.front() == snapped.back()) snapped.pop_back();
      // A vertex between two that snapping made one is a spike: out and back along one edge.
      for (bool spiked = true; spiked && snapped.size() >= 3;) {
        spiked = false;
        for (size_t i = 0; i < snapped.size() && snapped.size() >= 3; ++i) {
          const size_t prev = (i + snapped.size() - 1) % snapped.size();
          const size_t next = (i + 1) % snapped.size();
          if (snapped[prev] == snapped[next]) {
            snapped.erase(snapped.begin() + static_cast<std::ptrdiff_t>(std::max(i, next)));
            snapped.erase(snapped.begin() + static_cast<std::ptrdiff_t>(std::min(i, next)));
            spiked = true;
          }
        }
      }
      ring = std::move(snapped);
    }
  }
  return moved;
}

// A quick test that two polygons' interiors do not meet, before GEOS is asked (its relate is most
// of the overlay's time where neighbours only touch, as in a clean map). False only where they
// certainly do not: no edges cross properly, and no vertex and no piece of an edge (edges split
// where the other's vertices lie on them) of either lies strictly inside the other; where one's
// boundary lies wholly on the other's (a duplicate) the answer is true. Distances below eps_m count
// as on the boundary.
class QuickOverlap {
 public:
  static bool InteriorsMayMeet(const std::vector<PolygonRings>& a, const Eigen::AlignedBox2d& a_box,
                               const std::vector<PolygonRings>& b,
                               const Eigen::AlignedBox2d& b_box) {
    constexpr double kEpsM = 1e-9;
    bool crossing = false;
    ForEachEdge(a, [&](const Eigen::Vector2d& a0, const Eigen::Vector2d& a1) {
      if (crossing || std::max(a0.x(), a1.x()) < b_box.min().x() ||
          std::min(a0.x(), a1.x()) > b_box.max().x() ||
          std::max(a0.y(), a1.y()) < b_box.min().y() || std::min(a0.y(), a1.y()) > b_box.max().y())
        return;  // this edge of a lies outside b's box
      ForEachEdge(b, [&](const Eigen::Vector2d& b0, const Eigen::Vector2d& b1) {
        if (crossing || std::max(a0.x(), a1.x()) < std::min(b0.x(), b1.x()) ||
            std::max(b0.x(), b1.x()) < std::min(a0.x(), a1.x()) ||
            std::max(a0.y(), a1.y()) < std::min(b0.y(), b1.y()) ||
            std::max(b0.y(), b1.y()) < std::min(a0.y(), a1.y()))
          return;
        if (Side(b0, b1, a0, kEpsM) * Side(b0, b1, a1, kEpsM) < 0 &&
            Side(a0, a1, b0, kEpsM) * Side(a0, a1, b1, kEpsM) < 0)
          crossing = true;
      });
    });
    if (crossing) return true;
    bool a_off = false, b_off = false;  // a piece of the boundary off the other's boundary
    if (PieceInside(a, b, b_box, kEpsM, a_off) || PieceInside(b, a, a_box, kEpsM, b_off))
      return true;
    return !a_off || !b_off;
  }

 private:
  template <typename Fn>
  static void ForEachEdge(const std::vector<PolygonRings>& parts, Fn&& fn) {
    for (const PolygonRings& part : parts) {
      for (const Ring& ring : part) {
        for (size_t i = 0; i < ring.size(); ++i) fn(ring[i], ring[(i + 1) % ring.size()]);
      }
    }
  }
  static int Side(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                  double eps_m) {
    const Eigen::Vector2d ab = b - a, ac = c - a;
    const double cross = ab.x() * ac.y() - ab.y() * ac.x();
    if (std::abs(cross) <= eps_m * ab.norm()) return 0;
    return cross > 0 ? 1 : -1;
  }
  static double SegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                                const Eigen::Vector2d& b) {
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    return (a + t * ab - p).norm();
  }
  // 1 strictly inside, 0 on the boundary, -1 outside (even-odd over every ring).
  static int Locate(const Eigen::Vector2d& p, const std::vector<PolygonRings>& parts,
                    const Eigen::AlignedBox2d& box, double eps_m) {
    if (p.x() < box.min().x() - eps_m || p.x() > box.max().x() + eps_m ||
        p.y() < box.min().y() - eps_m || p.y() > box.max().y() + eps_m)
      return -1;
    bool inside = false, on = false;
    ForEachEdge(parts, [&](const Eigen::Vector2d& u, const Eigen::Vector2d& v) {
      if (on) return;
      // On the edge: only where p is within eps of the edge's box (most edges are not).
      if (p.x() >= std::min(u.x(), v.x()) - eps_m && p.x() <= std::max(u.x(), v.x()) + eps_m &&
          p.y() >= std::min(u.y(), v.y()) - eps_m && p.y() <= std::max(u.y(), v.y()) + eps_m &&
          SegmentDistance(p, u, v) <= eps_m) {
        on = true;
        return;
      }
      if ((u.y() > p.y()) != (v.y() > p.y()) &&
          p.x() < (v.x() - u.x()) * (p.y() - u.y()) / (v.y() - u.y()) + u.x())
        inside = !inside;
    });
    return on ? 0 : (inside ? 1 : -1);
  }
  // True when a vertex or an edge piece of `a` lies strictly inside `b`; `off` tells whether any
  // lies off b's boundary.
  static bool PieceInside(const std::vector<PolygonRings>& a, const std::vector<PolygonRings>& b,
                          const Eigen::AlignedBox2d& b_box, double eps_m, bool& off) {
    bool inside = false;
    std::vector<double> cuts;
    ForEachEdge(a, [&](const Eigen::Vector2d& a0, const Eigen::Vector2d& a1) {
      if (inside) return;
      if (std::max(a0.x(), a1.x()) < b_box.min().x() - eps_m ||
          std::min(a0.x(), a1.x()) > b_box.max().x() + eps_m ||
          std::max(a0.y(), a1.y()) < b_box.min().y() - eps_m ||
          std::min(a0.y(), a1.y()) > b_box.max().y() + eps_m) {
        off = true;  // the edge lies outside b's box
        return;
      }
      const int at_vertex = Locate(a0, b, b_box, eps_m);
      if (at_vertex > 0) {
        inside = true;
        return;
      }
      off |= at_vertex < 0;
      const Eigen::Vector2d d = a1 - a0;
      const double len2 = d.squaredNorm();
      if (len2 <= 0) return;
      cuts.assign({0.0, 1.0});
      ForEachEdge(b, [&](const Eigen::Vector2d& v, const Eigen::Vector2d&) {
        const double t = (v - a0).dot(d) / len2;
        if (t > 0 && t < 1 && SegmentDistance(v, a0, a1) <= eps_m) cuts.push_back(t);
      });
      std::sort(cuts.begin(), cuts.end());
      for (size_t k = 0; k + 1 < cuts.size() && !inside; ++k) {
        const int at = Locate(a0 + 0.5 * (cuts[k] + cuts[k + 1]) * d, b, b_box, eps_m);
        inside = at > 0;
        off |= at < 0;
      }
    });
    return inside;
  }
};

// GEOS 3.11 computes a geometry's envelope on first use and keeps it (a write): computed here, on
// every ring and polygon, by the thread that made the geometry, so that the threads that later
// read it concurrently only read. (GEOS 3.12 computes envelopes when it makes the geometry.)
void PrimeEnvelopes(GEOSContextHandle_t ctx, const GEOSGeometry* g) {
  double unused = 0;
  GEOSGeom_getXMin_r(ctx, g, &unused);
  const int type = GEOSGeomTypeId_r(ctx, g);
  if (type == GEOS_POLYGON) {
    if (const GEOSGeometry* shell = GEOSGetExteriorRing_r(ctx, g)) PrimeEnvelopes(ctx, shell);
    for (int k = 0, n = GEOSGetNumInteriorRings_r(ctx, g); k < n; ++k)
      PrimeEnvelopes(ctx, GEOSGetInteriorRingN_r(ctx, g, k));
  } else if (type == GEOS_MULTIPOLYGON || type == GEOS_GEOMETRYCOLLECTION) {
    for (int k = 0, n = GEOSGetNumGeometries_r(ctx, g); k < n; ++k)
      PrimeEnvelopes(ctx, GEOSGetGeometryN_r(ctx, g, k));
  }
}

// What a feature keeps once the higher features whose interiors meet its own are taken out (and
// its snapped vertices applied), with the area it lost and gained; nothing when it is unchanged.
struct CutResult {
  std::vector<PolygonRings> parts;
  double lost_m2 = 0, gained_m2 = 0;
  size_t cutters = 0;
};

std::optional<CutResult> CutByHigher(const Geos& geos, const Participant& p,
                                     const std::vector<Participant*>& higher,
                                     const std::vector<PolygonRings>& original_parts,
                                     double tolerance_m) {
  GEOSContextHandle_t ctx = geos.ctx();
  if (!p.geom) return std::nullopt;  // rings that make no polygon: left as they are
  std::vector<Geom> cutters;
  Prepared prepared(nullptr, PreparedDeleter{ctx});
  for (const Participant* other : higher) {
    if (!other->geom) continue;
    if (!prepared) {
      prepared.reset(GEOSPrepare_r(ctx, p.geom.get()));
      if (!prepared) Fail("overlay: GEOS could not prepare a polygon: {}", geos.last_error());
    }
    if (GEOSPreparedIntersects_r(ctx, prepared.get(), other->geom.get()) != 1) continue;
    if (GEOSPreparedTouches_r(ctx, prepared.get(), other->geom.get()) == 1) continue;
    cutters.push_back(geos.Own(GEOSGeom_clone_r(ctx, other->geom.get()), "clone"));
  }
  if (cutters.empty() && !p.snapped) return std::nullopt;
  CutResult out;
  out.cutters = cutters.size();
  if (cutters.empty()) {
    out.parts = geos.Polygons(p.geom.get(), 0.0);
  } else {
    std::vector<GEOSGeometry*> members;
    for (Geom& g : cutters) members.push_back(g.release());  // the collection takes them
    Geom collection =
        geos.Own(GEOSGeom_createCollection_r(ctx, GEOS_GEOMETRYCOLLECTION, members.data(),
                                             static_cast<unsigned>(members.size())),
                 "collection");
    Geom higher_union = geos.Own(GEOSUnaryUnion_r(ctx, collection.get()), "union");
    Geom cut = geos.Own(GEOSDifference_r(ctx, p.geom.get(), higher_union.get()), "difference");
    out.parts = geos.Polygons(cut.get(), tolerance_m);
  }
  Geom original = geos.MultiPolygon(original_parts);
  Geom kept = geos.MultiPolygon(out.parts);
  if (!original || !kept) return std::nullopt;
  // A feature only cut keeps a part of itself: what it lost is the difference of the areas.
  out.lost_m2 = geos.Area(original.get()) - geos.Area(kept.get());
  if (p.snapped) {
    Geom lost = geos.Own(GEOSDifference_r(ctx, original.get(), kept.get()), "difference");
    Geom gained = geos.Own(GEOSDifference_r(ctx, kept.get(), original.get()), "difference");
    out.lost_m2 = geos.Area(lost.get());
    out.gained_m2 = geos.Area(gained.get());
  }
  // Below a square millimetre: noise of the overlay, not a change.
  if (!p.snapped && out.lost_m2 < 1e-6 && out.gained_m2 < 1e-6) return std::nullopt;
  return out;
}

}  // namespace

int OverlapRank(const Rules& rules, const std::string& label) {
  const auto it = std::find(rules.overlap_priority.begin(), rules.overlap_priority.end(), label);
  return static_cast<int>(it - rules.overlap_priority.begin());
}

bool TakesPartInOverlay(const LiftFeature& f, const Rule* rule) {
  return rule && rule->stitch && rule->kind != LiftKind::kSkip && !f.parts.empty();
}

std::map<std::string, int> OverlayLayerOrder(const std::vector<LiftFeature>& features,
                                             const std::vector<const Rule*>& rule_of) {
  // Features come in id order: the layer ingested first first.
  std::map<std::string, int> order;
  for (size_t i = 0; i < features.size(); ++i) {
    if (TakesPartInOverlay(features[i], rule_of[i]))
      order.emplace(features[i].layer, static_cast<int>(order.size()));
  }
  return order;
}

OverlayResult ResolveOverlaps(const std::vector<LiftFeature>& features,
                              const std::vector<const Rule*>& rule_of, const Rules& rules,
                              const std::map<std::string, int>& layer_rank) {
  OverlayResult result;
  result.parts.resize(features.size());
  const double tolerance_m = rules.overlap_tolerance_m;
  if (!rules.resolve_overlaps) return result;

  Geos geos;
  GEOSContextHandle_t ctx = geos.ctx();
  // The layers' ranks: the caller's (a tile's lift, with the whole map's order), else the order
  // in which these features first name them.
  const std::map<std::string, int> layer_order =
      layer_rank.empty() ? OverlayLayerOrder(features, rule_of) : layer_rank;
  std::vector<Participant> participants;
  for (size_t i = 0; i < features.size(); ++i) {
    if (!TakesPartInOverlay(features[i], rule_of[i])) continue;
    const LiftFeature& f = features[i];
    const auto layer = layer_order.find(f.layer);
    if (layer == layer_order.end())
      Fail("overlay: the layer {} of feature {} has no rank", f.layer, f.id);
    Participant p;
    p.feature = i;
    p.rank = {OverlapRank(rules, f.label), layer->second, i};
    p.source = &f.parts;
    participants.push_back(std::move(p));
  }
  if (participants.size() < 2) return result;

  const auto t0 = std::chrono::steady_clock::now();
  auto since = [&t0] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  // 1. Gaps and slivers: every vertex onto the boundary of the highest feature above it within
  // the tolerance. Features go from the highest down, each snapped against the final boundaries
  // of those above it, so that neighbours that share a vertex move it to the same place.
  if (tolerance_m > 0) {
    std::vector<size_t> order(participants.size());
    std::iota(order.begin(), order.end(), size_t{0});
    std::sort(order.begin(), order.end(),
              [&](size_t a, size_t b) { return participants[a].rank < participants[b].rank; });
    EdgeGrid grid(tolerance_m);
    for (size_t k : order) {
      std::vector<PolygonRings> snapped;
      if (SnapParts(grid, participants, k, tolerance_m, snapped)) {
        participants[k].own = std::move(snapped);
        participants[k].snapped = true;
      }
      grid.Add(static_cast<int>(k), participants[k].parts());
    }
  }
  for (Participant& p : participants) {
    for (const PolygonRings& part : p.parts()) {
      for (const Ring& ring : part) {
        p.vertices += static_cast<int64_t>(ring.size());
        for (const Eigen::Vector2d& v : ring) p.box.extend(v);
      }
    }
  }
  std::erase_if(participants, [](const Participant& p) { return p.vertices < 3; });
  const double snap_s = since();
  // 2. Overlaps: each feature cut by the higher ones whose interiors meet its own. Candidates
  // are the features whose boxes meet its box, from a grid of the boxes.
  constexpr double kBoxCellM = 32.0;
  auto box_cell = [](double v) { return static_cast<int64_t>(std::floor(v / kBoxCellM)); };
  auto box_key = [](int64_t x, int64_t y) { return (x << 32) ^ (y & 0xffffffff); };
  std::unordered_map<int64_t, std::vector<int>> box_grid;
  box_grid.reserve(participants.size());
  for (size_t k = 0; k < participants.size(); ++k) {
    const Eigen::AlignedBox2d& b = participants[k].box;
    for (int64_t x = box_cell(b.min().x()); x <= box_cell(b.max().x()); ++x) {
      for (int64_t y = box_cell(b.min().y()); y <= box_cell(b.max().y()); ++y)
        box_grid[box_key(x, y)].push_back(static_cast<int>(k));
    }
  }
  // The higher features whose interiors may meet each one's: the box grid and the quick test,
  // plain C++ on every core; GEOS (one context, this thread) only for what is left.
  std::vector<std::vector<Participant*>> maybe(participants.size());
  // Per feature: the pairs its box meets and their vertex pairs (for the debug line), summed after.
  std::vector<std::array<int64_t, 2>> tested(participants.size(), {0, 0});
  ParallelFor(
      participants.size(),
      [&](size_t pk) {
        const Participant& p = participants[pk];
        std::vector<int> near;
        for (int64_t x = box_cell(p.box.min().x()); x <= box_cell(p.box.max().x()); ++x) {
          for (int64_t y = box_cell(p.box.min().y()); y <= box_cell(p.box.max().y()); ++y) {
            auto it = box_grid.find(box_key(x, y));
            if (it == box_grid.end()) continue;
            for (int k : it->second) {
              const Participant& other = participants[static_cast<size_t>(k)];
              if (other.rank < p.rank && other.box.intersects(p.box)) near.push_back(k);
            }
          }
        }
        std::sort(near.begin(), near.end());
        near.erase(std::unique(near.begin(), near.end()), near.end());
        for (int k : near) {
          Participant& other = participants[static_cast<size_t>(k)];
          tested[pk][0] += 1;
          tested[pk][1] += p.vertices * other.vertices;
          if (p.vertices * other.vertices <= kQuickWork &&
              !QuickOverlap::InteriorsMayMeet(p.parts(), p.box, other.parts(), other.box))
            continue;
          maybe[pk].push_back(&other);
        }
      },
      0, 8);
  // GEOS geometries only for the features a cut involves (most neighbours just touch), then each
  // feature's cut: both on every core, each thread with a GEOS context of its own (a geometry is
  // read by several threads, written by none once made), the results applied in feature order.
  std::vector<char> involved(participants.size(), 0);
  for (size_t pk = 0; pk < participants.size(); ++pk) {
    if (maybe[pk].empty() && !participants[pk].snapped) continue;
    involved[pk] = 1;
    for (const Participant* other : maybe[pk])
      involved[static_cast<size_t>(other - participants.data())] = 1;
  }
  ParallelFor(
      participants.size(),
      [&](size_t pk) {
        if (!involved[pk]) return;
        Geos local;
        Participant& p = participants[pk];
        Geom made = local.MultiPolygon(p.parts());
        if (made && p.snapped && GEOSisValid_r(local.ctx(), made.get()) != 1)
          made = local.Own(GEOSMakeValid_r(local.ctx(), made.get()), "make-valid");
        if (made) PrimeEnvelopes(local.ctx(), made.get());
        p.geom = Geom(made.release(), GeomDeleter{ctx});  // outlives `local`
      },
      0, 8);
  std::vector<std::optional<CutResult>> cuts(participants.size());
  ParallelFor(
      participants.size(),
      [&](size_t pk) {
        if (!involved[pk]) return;
        std::vector<Participant*>& higher = maybe[pk];
        std::sort(higher.begin(), higher.end(),
                  [](const Participant* a, const Participant* b) { return a->rank < b->rank; });
        Geos local;
        const Participant& p = participants[pk];
        cuts[pk] = CutByHigher(local, p, higher, features[p.feature].parts, tolerance_m);
      },
      0, 4);
  for (size_t pk = 0; pk < participants.size(); ++pk) {
    if (!cuts[pk]) continue;
    const Participant& p = participants[pk];
    CutResult& cut = *cuts[pk];
    const std::string& rule = rule_of[p.feature]->name;
    spdlog::debug("overlay: feature {} ({} {}) cut by {} higher: lost {:.4f} m2, gained {:.4f} m2",
                  features[p.feature].id, features[p.feature].layer, features[p.feature].source_id,
                  cut.cutters, cut.lost_m2, cut.gained_m2);
    result.report.area_lost_m2[rule] += cut.lost_m2;
    result.report.area_gained_m2[rule] += cut.gained_m2;
    ++result.report.features_cut;
    if (cut.parts.empty()) ++result.report.features_covered;
    result.parts[p.feature] = std::move(cut.parts);
  }
  int64_t pairs = 0, work = 0;
  for (const auto& [n, w] : tested) {
    pairs += n;
    work += w;
  }
  spdlog::debug(
      "overlay: {} features, {} pairs of boxes that meet ({} vertex pairs); snapped in {:.3f} s, "
      "cut in {:.3f} s",
      participants.size(), pairs, work, snap_s, since() - snap_s);
  return result;
}

}  // namespace geolift::lift
