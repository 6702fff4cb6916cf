#include "lift/overlay.h"

#define GEOS_USE_ONLY_R_API
#include <geos_c.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <memory>
#include <tuple>

#include "core/error.h"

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

struct TreeDeleter {
  GEOSContextHandle_t ctx = nullptr;
  void operator()(GEOSSTRtree* t) const {
    if (t) GEOSSTRtree_destroy_r(ctx, t);
  }
};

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

struct Participant {
  size_t feature = 0;
  std::tuple<int, int, size_t> rank;  // label, layer, index: lower wins
  Geom geom;
};

}  // namespace

int OverlapRank(const Rules& rules, const std::string& label) {
  const auto it = std::find(rules.overlap_priority.begin(), rules.overlap_priority.end(), label);
  return static_cast<int>(it - rules.overlap_priority.begin());
}

OverlayResult ResolveOverlaps(const std::vector<LiftFeature>& features,
                              const std::vector<const Rule*>& rule_of, const Rules& rules) {
  OverlayResult result;
  result.parts.resize(features.size());
  const double tolerance_m = rules.overlap_tolerance_m;
  if (!rules.resolve_overlaps) return result;

  Geos geos;
  GEOSContextHandle_t ctx = geos.ctx();
  // The layers in the order the features first name them (features come in id order: the layer
  // ingested first first).
  std::map<std::string, int> layer_order;
  std::vector<Participant> participants;
  for (size_t i = 0; i < features.size(); ++i) {
    if (!rule_of[i] || !rule_of[i]->stitch || rule_of[i]->kind == LiftKind::kSkip) continue;
    const LiftFeature& f = features[i];
    const int layer =
        layer_order.emplace(f.layer, static_cast<int>(layer_order.size())).first->second;
    Geom geom = geos.MultiPolygon(f.parts);
    if (!geom || GEOSisEmpty_r(ctx, geom.get())) continue;
    participants.push_back({i, {OverlapRank(rules, f.label), layer, i}, std::move(geom)});
  }
  if (participants.size() < 2) return result;

  std::unique_ptr<GEOSSTRtree, TreeDeleter> tree(GEOSSTRtree_create_r(ctx, 10), TreeDeleter{ctx});
  if (!tree) Fail("overlay: GEOS could not make a spatial index: {}", geos.last_error());
  for (size_t k = 0; k < participants.size(); ++k)
    GEOSSTRtree_insert_r(ctx, tree.get(), participants[k].geom.get(), &participants[k]);

  struct Query {
    const Participant* self;
    std::vector<const Participant*> higher;
  };
  for (Participant& p : participants) {
    // The higher features whose boxes come within the tolerance of this one's.
    double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    if (!GEOSGeom_getXMin_r(ctx, p.geom.get(), &x0) ||
        !GEOSGeom_getYMin_r(ctx, p.geom.get(), &y0) ||
        !GEOSGeom_getXMax_r(ctx, p.geom.get(), &x1) || !GEOSGeom_getYMax_r(ctx, p.geom.get(), &y1))
      continue;
    Geom box = geos.Own(GEOSGeom_createRectangle_r(ctx, x0 - tolerance_m, y0 - tolerance_m,
                                                   x1 + tolerance_m, y1 + tolerance_m),
                        "rectangle");
    Query query{&p, {}};
    GEOSSTRtree_query_r(
        ctx, tree.get(), box.get(),
        [](void* item, void* data) {
          auto* q = static_cast<Query*>(data);
          const auto* other = static_cast<const Participant*>(item);
          if (other->rank < q->self->rank) q->higher.push_back(other);
        },
        &query);
    if (query.higher.empty()) continue;
    // Those that overlap it or leave a gap narrower than the tolerance; neighbours that only
    // touch it already meet it edge to edge.
    Prepared prepared(GEOSPrepare_r(ctx, p.geom.get()), PreparedDeleter{ctx});
    if (!prepared) Fail("overlay: GEOS could not prepare a polygon: {}", geos.last_error());
    std::vector<GEOSGeometry*> cutters;
    for (const Participant* other : query.higher) {
      if (GEOSPreparedDistanceWithin_r(ctx, prepared.get(), other->geom.get(), tolerance_m) != 1)
        continue;
      if (GEOSPreparedTouches_r(ctx, prepared.get(), other->geom.get()) == 1) continue;
      cutters.push_back(GEOSGeom_clone_r(ctx, other->geom.get()));
    }
    if (cutters.empty()) continue;
    std::sort(cutters.begin(), cutters.end());  // (any order: the union does not depend on it)
    Geom collection =
        geos.Own(GEOSGeom_createCollection_r(ctx, GEOS_GEOMETRYCOLLECTION, cutters.data(),
                                             static_cast<unsigned>(cutters.size())),
                 "collection");
    Geom higher = geos.Own(GEOSUnaryUnion_r(ctx, collection.get()), "union");
    // Snap onto the higher boundaries (closing gaps and slivers), then cut.
    Geom snapped = geos.Own(GEOSSnap_r(ctx, p.geom.get(), higher.get(), tolerance_m), "snap");
    if (GEOSisValid_r(ctx, snapped.get()) != 1)
      snapped = geos.Own(GEOSMakeValid_r(ctx, snapped.get()), "make-valid");
    Geom cut = geos.Own(GEOSDifference_r(ctx, snapped.get(), higher.get()), "difference");
    std::vector<PolygonRings> parts = geos.Polygons(cut.get(), tolerance_m);
    Geom kept = geos.MultiPolygon(parts);
    if (!kept) continue;
    Geom lost = geos.Own(GEOSDifference_r(ctx, p.geom.get(), kept.get()), "difference");
    Geom gained = geos.Own(GEOSDifference_r(ctx, kept.get(), p.geom.get()), "difference");
    const double lost_m2 = geos.Area(lost.get()), gained_m2 = geos.Area(gained.get());
    // Below a square millimetre: noise of the overlay, not a change.
    if (lost_m2 < 1e-6 && gained_m2 < 1e-6) continue;
    const std::string& rule = rule_of[p.feature]->name;
    result.report.area_lost_m2[rule] += lost_m2;
    result.report.area_gained_m2[rule] += gained_m2;
    ++result.report.features_cut;
    if (parts.empty()) ++result.report.features_covered;
    result.parts[p.feature] = std::move(parts);
  }
  return result;
}

}  // namespace geolift::lift
