// Quality measures of a CityJSON city model against classified lidar points; see delft_metrics.h.
//
//   geolift-bench-delft-metrics CITYJSON LAS... [--json] [--per-object]
//
// Definitions (the lidar is the ground truth; "error" is always model z minus point z, and the
// reported medians are of its absolute value unless "signed" is said):
//
// Geometry. Per object, the geometry of the highest LoD is kept (MultiSurface, CompositeSurface,
// Solid, MultiSolid, CompositeSolid). A face's normal is Newell's normal of its outer ring; the
// face is up when n_z > 0.1, down when n_z < -0.1, vertical otherwise, degenerate when its area is
// 0. A non-vertical face's height at (x, y) is that of its plane (through the mean of its outer
// ring's vertices; for a triangle this is exactly barycentric interpolation). A point is inside a
// face when its (x, y) is inside the face's 2D projection by the even-odd rule over all its rings
// (so holes are holes); the half-open crossing test gives a point on an edge shared by two faces
// to one of them only. Vertices are merged when closer than 1 mm (3D distance < 0.999 mm, so that
// distinct vertices of a 1 mm grid stay apart despite rounding; union-find, so transitively), which
// also merges vertices with the same index or the same transformed integer coordinates.
//
// 1. Buildings (objects of type Building or BuildingPart with geometry). Bottom faces: those with
//    semantic GroundSurface if the object has any, else its down faces. Roof faces: those with
//    semantic RoofSurface if any, else its up faces. Footprint: the union of the bottom faces'
//    projections (the non-vertical faces' projections when there is no bottom face). Roof height
//    at a point: if the roof vertices span at most 1 mm in z (flat, LoD1), their highest z;
//    otherwise the highest plane height of the roof faces containing the point, or the highest
//    roof vertex z when none does (counted as roof_fallback_points). Per building: the class 6
//    points inside the footprint, their count and the median of |roof - z_point|. Aggregates:
//    with_points = the buildings with >= 10 points; median_of_medians_m and mean_of_medians_m over
//    those; overall_median_m over every (building, point) pair.
// 2. Ground objects (every type except Building*, Bridge*, Tunnel*, GenericCityObject,
//    CityFurniture, SolitaryVegetationObject, CityObjectGroup, OtherConstruction). Surface: the
//    faces with |n_z| > 0.1. Per object: the class 2 and 9 points inside one of its surface faces
//    (the first such face in file order when several), error |plane_z - z_point|, the per-object
//    median. Aggregates as for buildings (>= 10 points), overall_median_m over every matched
//    (object, point) pair.
// 3. Solids: every solid of the kept geometry of each Building / BuildingPart (a CompositeSolid's
//    members count one by one). Edges are the ring edges of every face (holes included) between
//    merged vertices, zero-length ones dropped. A solid is open unless, in each of its shells,
//    every undirected edge is used exactly twice (an edge used 3+ times, non-manifold, is open
//    too). It is misoriented when some edge used exactly twice is used twice in the same
//    direction. Its volume is the divergence-theorem sum over all shells of its fan-triangulated
//    rings; negative_volume_solids counts volumes < 0.
// 4. Cracks. The surface that must be watertight over the map: every face of the ground objects
//    (vertical and degenerate ones included) plus the bottom faces of the buildings (as in 1, no
//    fallback). A boundary edge is an undirected edge (merged vertices) used by exactly one face.
//    Two boundary edges of different faces are a crack pair when their 2D projections are
//    collinear (the other edge is within 1 cm of the longer edge's line at both ends of the
//    overlap) and overlap by more than 1 cm. crack_edges counts the boundary edges with at least
//    one partner; crack_length_m sums, over those edges, the 2D length of the union of their
//    overlaps with their partners, so a gap is counted on both of its sides (a straight 1 m crack
//    between two faces gives 2 edges and 2 m). A pair whose z differs by more than 1 cm at an end
//    of the overlap is a height mismatch (crack_edges_height_mismatch and its length, counted the
//    same way); the other pairs close in 3D but not topologically (T-junctions). Edges on the
//    outer boundary of the map have no partner and are not counted. crack_pairs_by_types gives,
//    per pair of object types, the number of pairs, the sum of their overlaps (each gap once) and
//    the median over pairs of the larger |dz| at the overlap's two ends.
// 5. Objects per type (all city objects), vertices (the vertex list), faces (of the kept
//    geometries).
#include "bench/delft_metrics.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <numeric>
#include <span>
#include <tuple>
#include <unordered_map>
#include <utility>

#include "core/error.h"
#include "ingest/sfm/reconstruction.h"

namespace geolift::bench {

namespace {

using nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------------------------
// Parsing

bool IsSurfaceOrSolidType(const std::string& type) {
  return type == "MultiSurface" || type == "CompositeSurface" || type == "Solid" ||
         type == "MultiSolid" || type == "CompositeSolid";
}

double ParseLod(const json& geometry) {
  const auto it = geometry.find("lod");
  if (it == geometry.end()) return 0;
  if (it->is_number()) return it->get<double>();
  if (it->is_string()) {
    try {
      return std::stod(it->get<std::string>());
    } catch (const std::exception&) {
      return 0;
    }
  }
  return 0;
}

// The child `i` of an array node, or nullptr.
const json* Child(const json* node, size_t i) {
  if (node == nullptr || !node->is_array() || i >= node->size()) return nullptr;
  return &(*node)[i];
}

class GeometryParser {
 public:
  GeometryParser(const json& geometry, size_t vertex_count, const std::string& object_id)
      : geometry_(geometry), vertex_count_(vertex_count), object_id_(object_id) {
    const auto sem = geometry.find("semantics");
    if (sem != geometry.end() && sem->is_object()) {
      const auto surfaces = sem->find("surfaces");
      if (surfaces != sem->end() && surfaces->is_array()) surfaces_ = &*surfaces;
      const auto values = sem->find("values");
      if (values != sem->end()) values_ = &*values;
    }
  }

  void Parse(ModelObject& object) {
    const std::string& type = object.geometry_type;
    const json& boundaries = geometry_.at("boundaries");
    if (!boundaries.is_array()) Fail("{}: \"boundaries\" is not an array", object_id_);
    if (type == "MultiSurface" || type == "CompositeSurface") {
      for (size_t f = 0; f < boundaries.size(); ++f) {
        AddFace(boundaries[f], Child(values_, f), object);
      }
    } else if (type == "Solid") {
      object.solids.push_back(ParseSolid(boundaries, values_, object));
    } else {  // MultiSolid, CompositeSolid
      for (size_t s = 0; s < boundaries.size(); ++s) {
        object.solids.push_back(ParseSolid(boundaries[s], Child(values_, s), object));
      }
    }
  }

 private:
  std::vector<std::vector<size_t>> ParseSolid(const json& shells, const json* values,
                                              ModelObject& object) {
    if (!shells.is_array()) Fail("{}: a solid is not an array of shells", object_id_);
    std::vector<std::vector<size_t>> solid;
    for (size_t sh = 0; sh < shells.size(); ++sh) {
      const json& shell = shells[sh];
      if (!shell.is_array()) Fail("{}: a shell is not an array of surfaces", object_id_);
      std::vector<size_t> face_ids;
      for (size_t f = 0; f < shell.size(); ++f) {
        face_ids.push_back(object.faces.size());
        AddFace(shell[f], Child(Child(values, sh), f), object);
      }
      solid.push_back(std::move(face_ids));
    }
    return solid;
  }

  void AddFace(const json& surface, const json* semantic_value, ModelObject& object) {
    if (!surface.is_array()) Fail("{}: a surface is not an array of rings", object_id_);
    ModelFace face;
    for (const json& ring : surface) {
      if (!ring.is_array()) Fail("{}: a ring is not an array of vertex indices", object_id_);
      std::vector<uint32_t> indices;
      indices.reserve(ring.size());
      for (const json& index : ring) {
        if (!index.is_number_integer() || index.get<int64_t>() < 0 ||
            static_cast<uint64_t>(index.get<int64_t>()) >= vertex_count_) {
          Fail("{}: vertex index {} is not one of the {} vertices", object_id_, index.dump(),
               vertex_count_);
        }
        indices.push_back(static_cast<uint32_t>(index.get<int64_t>()));
      }
      face.rings.push_back(std::move(indices));
    }
    if (semantic_value != nullptr && semantic_value->is_number_integer() && surfaces_ != nullptr) {
      const int64_t s = semantic_value->get<int64_t>();
      if (s >= 0 && static_cast<size_t>(s) < surfaces_->size()) {
        const json& entry = (*surfaces_)[static_cast<size_t>(s)];
        const auto t = entry.find("type");
        if (t != entry.end() && t->is_string()) face.semantic = t->get<std::string>();
      }
    }
    object.faces.push_back(std::move(face));
  }

  const json& geometry_;
  size_t vertex_count_;
  const std::string& object_id_;
  const json* surfaces_ = nullptr;
  const json* values_ = nullptr;
};

// ---------------------------------------------------------------------------------------------
// Geometry helpers

struct Box2 {
  double min_x = std::numeric_limits<double>::infinity();
  double min_y = std::numeric_limits<double>::infinity();
  double max_x = -std::numeric_limits<double>::infinity();
  double max_y = -std::numeric_limits<double>::infinity();

  void Add(double x, double y) {
    min_x = std::min(min_x, x);
    min_y = std::min(min_y, y);
    max_x = std::max(max_x, x);
    max_y = std::max(max_y, y);
  }
  void Add(const Box2& b) {
    Add(b.min_x, b.min_y);
    Add(b.max_x, b.max_y);
  }
  bool Empty() const { return !(min_x <= max_x && min_y <= max_y); }
  bool Contains(double x, double y) const {
    return x >= min_x && x <= max_x && y >= min_y && y <= max_y;
  }
  Box2 Expanded(double d) const { return {min_x - d, min_y - d, max_x + d, max_y + d}; }
};

enum class Facing { kUp, kDown, kVertical, kDegenerate };

// What the metrics need of one face: its orientation, its plane and its 2D extent.
struct FaceGeom {
  Vec3 unit_normal;
  Vec3 centroid;  // mean of the outer ring's vertices
  Facing facing = Facing::kDegenerate;
  Box2 box;
  double min_z_m = 0;
  double max_z_m = 0;
};

FaceGeom ComputeFaceGeom(const ModelFace& face, const std::vector<Vec3>& vertices,
                         double vertical_normal_z) {
  FaceGeom geom;
  if (face.rings.empty() || face.rings[0].empty()) return geom;
  const std::vector<uint32_t>& outer = face.rings[0];
  const Vec3& origin = vertices[outer[0]];
  Vec3 n, sum;
  geom.min_z_m = std::numeric_limits<double>::infinity();
  geom.max_z_m = -std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < outer.size(); ++i) {
    const Vec3& a = vertices[outer[i]];
    const Vec3& b = vertices[outer[(i + 1) % outer.size()]];
    const double ax = a.x - origin.x, ay = a.y - origin.y, az = a.z - origin.z;
    const double bx = b.x - origin.x, by = b.y - origin.y, bz = b.z - origin.z;
    n.x += (ay - by) * (az + bz);
    n.y += (az - bz) * (ax + bx);
    n.z += (ax - bx) * (ay + by);
    sum.x += ax;
    sum.y += ay;
    sum.z += az;
  }
  for (const auto& ring : face.rings) {
    for (uint32_t v : ring) {
      geom.box.Add(vertices[v].x, vertices[v].y);
      geom.min_z_m = std::min(geom.min_z_m, vertices[v].z);
      geom.max_z_m = std::max(geom.max_z_m, vertices[v].z);
    }
  }
  const double k = 1.0 / static_cast<double>(outer.size());
  geom.centroid = {origin.x + sum.x * k, origin.y + sum.y * k, origin.z + sum.z * k};
  const double length = std::sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
  if (!(length > 1e-12)) return geom;  // zero area (twice the area is `length`)
  geom.unit_normal = {n.x / length, n.y / length, n.z / length};
  if (geom.unit_normal.z > vertical_normal_z) {
    geom.facing = Facing::kUp;
  } else if (geom.unit_normal.z < -vertical_normal_z) {
    geom.facing = Facing::kDown;
  } else {
    geom.facing = Facing::kVertical;
  }
  return geom;
}

bool IsNonVertical(const FaceGeom& g) {
  return g.facing == Facing::kUp || g.facing == Facing::kDown;
}

// The height of a non-vertical face's plane at (x, y).
double PlaneZ(const FaceGeom& g, double x, double y) {
  return g.centroid.z -
         (g.unit_normal.x * (x - g.centroid.x) + g.unit_normal.y * (y - g.centroid.y)) /
             g.unit_normal.z;
}

// Even-odd rule over all rings, half-open in y so that shared edges belong to one side only.
bool FaceContains2d(const ModelFace& face, const std::vector<Vec3>& vertices, double x, double y) {
  bool inside = false;
  for (const auto& ring : face.rings) {
    const size_t n = ring.size();
    for (size_t i = 0, j = n - 1; i < n; j = i++) {
      // The lower end first, so that an edge shared by two faces gives the same crossing.
      const bool i_lower = vertices[ring[i]].y < vertices[ring[j]].y;
      const Vec3& a = vertices[ring[i_lower ? i : j]];
      const Vec3& b = vertices[ring[i_lower ? j : i]];
      if ((a.y > y) != (b.y > y)) {
        const double x_cross = a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y);
        if (x < x_cross) inside = !inside;
      }
    }
  }
  return inside;
}

double Median(std::vector<double> values) {
  if (values.empty()) return kNaN;
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid), values.end());
  const double upper = values[mid];
  if (values.size() % 2 == 1) return upper;
  const double lower =
      *std::max_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

// A uniform grid of item bounding boxes (compressed rows), for "which items may cover (x, y)".
// Items are listed per cell in increasing index order.
class Grid2d {
 public:
  explicit Grid2d(const std::vector<Box2>& boxes) {
    Box2 extent;
    for (const Box2& b : boxes) {
      if (!b.Empty()) extent.Add(b);
    }
    if (extent.Empty()) extent = {0, 0, 1, 1};
    min_x_ = extent.min_x;
    min_y_ = extent.min_y;
    const double width = std::max(extent.max_x - extent.min_x, 1e-3);
    const double height = std::max(extent.max_y - extent.min_y, 1e-3);
    const double target_cells =
        std::clamp(2.0 * static_cast<double>(boxes.size()), 1.0, static_cast<double>(1 << 22));
    cell_m_ = std::sqrt(width * height / target_cells);
    nx_ = static_cast<size_t>(std::max(1.0, std::ceil(width / cell_m_)));
    ny_ = static_cast<size_t>(std::max(1.0, std::ceil(height / cell_m_)));
    starts_.assign(nx_ * ny_ + 1, 0);
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<uint32_t> fill;
      if (pass == 1) {
        std::partial_sum(starts_.begin(), starts_.end(), starts_.begin());
        items_.resize(starts_.back());
        fill.assign(starts_.begin(), starts_.end() - 1);
      }
      for (size_t item = 0; item < boxes.size(); ++item) {
        if (boxes[item].Empty()) continue;
        size_t i0, i1, j0, j1;
        CellRange(boxes[item], &i0, &i1, &j0, &j1);
        for (size_t j = j0; j <= j1; ++j) {
          for (size_t i = i0; i <= i1; ++i) {
            if (pass == 0) {
              ++starts_[j * nx_ + i + 1];
            } else {
              items_[fill[j * nx_ + i]++] = static_cast<uint32_t>(item);
            }
          }
        }
      }
    }
  }

  std::span<const uint32_t> ItemsAt(double x, double y) const {
    const double fx = std::floor((x - min_x_) / cell_m_);
    const double fy = std::floor((y - min_y_) / cell_m_);
    if (!(fx >= 0 && fy >= 0 && fx < static_cast<double>(nx_) && fy < static_cast<double>(ny_))) {
      return {};
    }
    return Cell(static_cast<size_t>(fx), static_cast<size_t>(fy));
  }

  std::span<const uint32_t> Cell(size_t i, size_t j) const {
    const size_t c = j * nx_ + i;
    return {items_.data() + starts_[c], items_.data() + starts_[c + 1]};
  }

  // The cells a box covers, clamped to the grid.
  void CellRange(const Box2& b, size_t* i0, size_t* i1, size_t* j0, size_t* j1) const {
    *i0 = Index(b.min_x, min_x_, nx_);
    *i1 = Index(b.max_x, min_x_, nx_);
    *j0 = Index(b.min_y, min_y_, ny_);
    *j1 = Index(b.max_y, min_y_, ny_);
  }

 private:
  size_t Index(double v, double origin, size_t n) const {
    const double f = std::floor((v - origin) / cell_m_);
    if (!(f > 0)) return 0;
    return std::min(n - 1, static_cast<size_t>(f));
  }

  double min_x_ = 0;
  double min_y_ = 0;
  double cell_m_ = 1;
  size_t nx_ = 1;
  size_t ny_ = 1;
  std::vector<uint32_t> starts_;
  std::vector<uint32_t> items_;
};

// Vertex index -> the smallest index of the vertices within `tolerance_m` of it, transitively.
std::vector<uint32_t> MergeVertices(const std::vector<Vec3>& vertices, double tolerance_m) {
  std::vector<uint32_t> parent(vertices.size());
  std::iota(parent.begin(), parent.end(), 0u);
  auto find = [&](uint32_t v) {
    while (parent[v] != v) {
      parent[v] = parent[parent[v]];
      v = parent[v];
    }
    return v;
  };
  struct Key {
    int64_t x, y, z;
    bool operator==(const Key&) const = default;
  };
  struct KeyHash {
    size_t operator()(const Key& k) const {
      uint64_t h = static_cast<uint64_t>(k.x) * 0x9E3779B97F4A7C15ull;
      h ^= static_cast<uint64_t>(k.y) * 0xC2B2AE3D27D4EB4Full + (h << 6) + (h >> 2);
      h ^= static_cast<uint64_t>(k.z) * 0x165667B19E3779F9ull + (h << 6) + (h >> 2);
      return static_cast<size_t>(h);
    }
  };
  const double cell_m = std::max(tolerance_m, 1e-9);
  auto key_of = [&](const Vec3& v) {
    return Key{static_cast<int64_t>(std::floor(v.x / cell_m)),
               static_cast<int64_t>(std::floor(v.y / cell_m)),
               static_cast<int64_t>(std::floor(v.z / cell_m))};
  };
  std::unordered_map<Key, std::vector<uint32_t>, KeyHash> cells;
  cells.reserve(vertices.size());
  // Strictly closer, with a margin for the rounding of coordinate differences.
  const double tolerance2 = (0.999 * tolerance_m) * (0.999 * tolerance_m);
  for (uint32_t v = 0; v < vertices.size(); ++v) {
    const Key k = key_of(vertices[v]);
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dz = -1; dz <= 1; ++dz) {
          const auto it = cells.find(Key{k.x + dx, k.y + dy, k.z + dz});
          if (it == cells.end()) continue;
          for (uint32_t w : it->second) {
            const double ex = vertices[v].x - vertices[w].x;
            const double ey = vertices[v].y - vertices[w].y;
            const double ez = vertices[v].z - vertices[w].z;
            if (ex * ex + ey * ey + ez * ez < tolerance2) {
              const uint32_t rv = find(v), rw = find(w);
              if (rv != rw) parent[std::max(rv, rw)] = std::min(rv, rw);
            }
          }
        }
      }
    }
    cells[k].push_back(v);
  }
  for (uint32_t v = 0; v < vertices.size(); ++v) parent[v] = find(v);
  return parent;
}

uint64_t EdgeKey(uint32_t a, uint32_t b) {
  return (static_cast<uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
}

bool IsBuildingType(const std::string& type) {
  return type == "Building" || type == "BuildingPart";
}

bool IsGroundType(const std::string& type) {
  if (type.starts_with("Building") || type.starts_with("Bridge") || type.starts_with("Tunnel")) {
    return false;
  }
  return type != "GenericCityObject" && type != "CityFurniture" &&
         type != "SolitaryVegetationObject" && type != "CityObjectGroup" &&
         type != "OtherConstruction";
}

// Per-object point errors, collected while the points are matched.
struct ObjectSamples {
  size_t object = 0;
  std::vector<double> signed_errors_m;
};

SurfaceErrorStats Aggregate(const CityModel& model, const std::vector<ObjectSamples>& samples,
                            size_t min_points) {
  SurfaceErrorStats stats;
  stats.count = samples.size();
  std::vector<double> medians, all_abs, all_signed;
  for (const ObjectSamples& s : samples) {
    ObjectError e;
    e.id = model.objects[s.object].id;
    e.type = model.objects[s.object].type;
    e.point_count = s.signed_errors_m.size();
    std::vector<double> abs_errors;
    abs_errors.reserve(s.signed_errors_m.size());
    for (double d : s.signed_errors_m) abs_errors.push_back(std::abs(d));
    e.median_abs_error_m = Median(abs_errors);
    e.median_signed_error_m = Median(s.signed_errors_m);
    all_abs.insert(all_abs.end(), abs_errors.begin(), abs_errors.end());
    all_signed.insert(all_signed.end(), s.signed_errors_m.begin(), s.signed_errors_m.end());
    if (e.point_count >= min_points) {
      ++stats.with_points;
      medians.push_back(e.median_abs_error_m);
    }
    stats.per_object.push_back(std::move(e));
  }
  stats.median_of_medians_m = Median(medians);
  stats.mean_of_medians_m = medians.empty() ? kNaN
                                            : std::accumulate(medians.begin(), medians.end(), 0.0) /
                                                  static_cast<double>(medians.size());
  stats.overall_median_m = Median(all_abs);
  stats.overall_signed_median_m = Median(all_signed);
  stats.matched_points = all_abs.size();
  return stats;
}

bool HasClass(const std::vector<uint8_t>& classes, uint8_t c) {
  return std::find(classes.begin(), classes.end(), c) != classes.end();
}

// ---------------------------------------------------------------------------------------------
// The measures

class MetricsComputer {
 public:
  MetricsComputer(const CityModel& model, const MetricsOptions& options)
      : model_(model), options_(options) {
    face_geoms_.resize(model.objects.size());
    for (size_t o = 0; o < model.objects.size(); ++o) {
      for (const ModelFace& face : model.objects[o].faces) {
        face_geoms_[o].push_back(ComputeFaceGeom(face, model.vertices, options.vertical_normal_z));
      }
    }
    canonical_ = MergeVertices(model.vertices, options.vertex_merge_tolerance_m);
  }

  Metrics Compute(const std::vector<LidarPoint>& points) {
    Metrics m;
    m.version = model_.version;
    m.vertex_count = model_.vertices.size();
    m.objects_per_type = model_.objects_per_type;
    for (const ModelObject& o : model_.objects) m.face_count += o.faces.size();
    for (const LidarPoint& p : points) {
      if (HasClass(options_.building_classes, p.classification) ||
          HasClass(options_.ground_classes, p.classification)) {
        ++m.points_used;
      }
    }
    BuildingErrors(points, m);
    GroundErrors(points, m);
    Solids(m);
    Cracks(m);
    return m;
  }

 private:
  // Faces with semantic `semantic` when the object has any, else the faces facing `facing`.
  std::vector<size_t> FacesBySemanticOrFacing(size_t o, const char* semantic, Facing facing) const {
    std::vector<size_t> faces;
    const ModelObject& object = model_.objects[o];
    for (size_t f = 0; f < object.faces.size(); ++f) {
      if (object.faces[f].semantic == semantic) faces.push_back(f);
    }
    if (!faces.empty()) return faces;
    for (size_t f = 0; f < object.faces.size(); ++f) {
      if (face_geoms_[o][f].facing == facing) faces.push_back(f);
    }
    return faces;
  }

  std::vector<size_t> BottomFaces(size_t o) const {
    return FacesBySemanticOrFacing(o, "GroundSurface", Facing::kDown);
  }

  struct FaceRef {
    uint32_t owner;  // index into the building or ground list
    uint32_t face;
  };

  void BuildingErrors(const std::vector<LidarPoint>& points, Metrics& m) {
    struct Building {
      size_t object;
      std::vector<size_t> roof_faces;
      bool flat = true;
      double roof_max_z_m = 0;
    };
    std::vector<Building> buildings;
    std::vector<ObjectSamples> samples;
    std::vector<FaceRef> footprint;
    std::vector<Box2> boxes;
    for (size_t o = 0; o < model_.objects.size(); ++o) {
      const ModelObject& object = model_.objects[o];
      if (!IsBuildingType(object.type) || object.faces.empty()) continue;
      Building b;
      b.object = o;
      b.roof_faces = FacesBySemanticOrFacing(o, "RoofSurface", Facing::kUp);
      if (b.roof_faces.empty()) {
        ++m.buildings_without_roof;
        continue;
      }
      double min_z = std::numeric_limits<double>::infinity();
      double max_z = -min_z;
      for (size_t f : b.roof_faces) {
        min_z = std::min(min_z, face_geoms_[o][f].min_z_m);
        max_z = std::max(max_z, face_geoms_[o][f].max_z_m);
      }
      b.roof_max_z_m = max_z;
      b.flat = max_z - min_z <= options_.flat_roof_tolerance_m;
      std::vector<size_t> bottom = BottomFaces(o);
      if (bottom.empty()) {
        for (size_t f = 0; f < object.faces.size(); ++f) {
          if (IsNonVertical(face_geoms_[o][f])) bottom.push_back(f);
        }
      }
      for (size_t f : bottom) {
        footprint.push_back({static_cast<uint32_t>(buildings.size()), static_cast<uint32_t>(f)});
        boxes.push_back(face_geoms_[o][f].box);
      }
      buildings.push_back(std::move(b));
      samples.push_back({o, {}});
    }
    const Grid2d grid(boxes);
    for (const LidarPoint& p : points) {
      if (!HasClass(options_.building_classes, p.classification)) continue;
      uint32_t last_owner = std::numeric_limits<uint32_t>::max();
      for (uint32_t item : grid.ItemsAt(p.x_m, p.y_m)) {
        const FaceRef& ref = footprint[item];
        if (ref.owner == last_owner) continue;
        const Building& b = buildings[ref.owner];
        if (!face_geoms_[b.object][ref.face].box.Contains(p.x_m, p.y_m) ||
            !FaceContains2d(model_.objects[b.object].faces[ref.face], model_.vertices, p.x_m,
                            p.y_m)) {
          continue;
        }
        last_owner = ref.owner;
        samples[ref.owner].signed_errors_m.push_back(
            RoofZ(b.object, b.roof_faces, b.flat, b.roof_max_z_m, p, m) - p.z_m);
      }
    }
    m.buildings = Aggregate(model_, samples, options_.min_points);
  }

  double RoofZ(size_t o, const std::vector<size_t>& roof_faces, bool flat, double roof_max_z_m,
               const LidarPoint& p, Metrics& m) const {
    if (flat) return roof_max_z_m;
    double z = -std::numeric_limits<double>::infinity();
    for (size_t f : roof_faces) {
      const FaceGeom& g = face_geoms_[o][f];
      if (!IsNonVertical(g) || !g.box.Contains(p.x_m, p.y_m) ||
          !FaceContains2d(model_.objects[o].faces[f], model_.vertices, p.x_m, p.y_m)) {
        continue;
      }
      z = std::max(z, PlaneZ(g, p.x_m, p.y_m));
    }
    if (std::isfinite(z)) return z;
    ++m.roof_fallback_points;
    return roof_max_z_m;
  }

  void GroundErrors(const std::vector<LidarPoint>& points, Metrics& m) {
    std::vector<ObjectSamples> samples;
    std::vector<FaceRef> surface;
    std::vector<Box2> boxes;
    for (size_t o = 0; o < model_.objects.size(); ++o) {
      const ModelObject& object = model_.objects[o];
      if (!IsGroundType(object.type) || object.faces.empty()) continue;
      for (size_t f = 0; f < object.faces.size(); ++f) {
        if (!IsNonVertical(face_geoms_[o][f])) continue;
        surface.push_back({static_cast<uint32_t>(samples.size()), static_cast<uint32_t>(f)});
        boxes.push_back(face_geoms_[o][f].box);
      }
      samples.push_back({o, {}});
    }
    const Grid2d grid(boxes);
    for (const LidarPoint& p : points) {
      if (!HasClass(options_.ground_classes, p.classification)) continue;
      uint32_t last_owner = std::numeric_limits<uint32_t>::max();
      for (uint32_t item : grid.ItemsAt(p.x_m, p.y_m)) {
        const FaceRef& ref = surface[item];
        if (ref.owner == last_owner) continue;
        const size_t o = samples[ref.owner].object;
        const FaceGeom& g = face_geoms_[o][ref.face];
        if (!g.box.Contains(p.x_m, p.y_m) ||
            !FaceContains2d(model_.objects[o].faces[ref.face], model_.vertices, p.x_m, p.y_m)) {
          continue;
        }
        last_owner = ref.owner;
        samples[ref.owner].signed_errors_m.push_back(PlaneZ(g, p.x_m, p.y_m) - p.z_m);
      }
    }
    m.ground = Aggregate(model_, samples, options_.min_points);
  }

  void Solids(Metrics& m) const {
    struct Uses {
      int forward = 0;  // from the smaller merged index to the larger
      int backward = 0;
    };
    std::unordered_map<uint64_t, Uses> edges;
    for (const ModelObject& object : model_.objects) {
      if (!IsBuildingType(object.type) || object.faces.empty()) continue;
      if (object.solids.empty()) {
        ++m.non_solid_buildings;
        continue;
      }
      for (const auto& solid : object.solids) {
        ++m.solids;
        bool open = false, misoriented = false;
        double volume6 = 0;  // six times the volume
        bool have_origin = false;
        Vec3 origin;
        for (const auto& shell : solid) {
          edges.clear();
          for (size_t f : shell) {
            for (const auto& ring : object.faces[f].rings) {
              const size_t n = ring.size();
              for (size_t i = 0; i < n; ++i) {
                const uint32_t a = canonical_[ring[i]];
                const uint32_t b = canonical_[ring[(i + 1) % n]];
                if (a == b) continue;
                Uses& uses = edges[EdgeKey(a, b)];
                (a < b ? uses.forward : uses.backward)++;
              }
              if (n < 3) continue;
              if (!have_origin) {
                origin = model_.vertices[ring[0]];
                have_origin = true;
              }
              const Vec3 p0 = Sub(model_.vertices[ring[0]], origin);
              for (size_t i = 1; i + 1 < n; ++i) {
                const Vec3 p1 = Sub(model_.vertices[ring[i]], origin);
                const Vec3 p2 = Sub(model_.vertices[ring[i + 1]], origin);
                volume6 += p0.x * (p1.y * p2.z - p1.z * p2.y) - p0.y * (p1.x * p2.z - p1.z * p2.x) +
                           p0.z * (p1.x * p2.y - p1.y * p2.x);
              }
            }
          }
          for (const auto& [key, uses] : edges) {
            if (uses.forward + uses.backward != 2) {
              open = true;
            } else if (uses.forward != 1) {
              misoriented = true;
            }
          }
        }
        if (open) ++m.open_solids;
        if (misoriented) ++m.misoriented_solids;
        if (volume6 < 0) ++m.negative_volume_solids;
      }
    }
  }

  static Vec3 Sub(const Vec3& a, const Vec3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }

  void Cracks(Metrics& m) const {
    // The faces of the watertight surface, as (object, face).
    std::vector<std::pair<size_t, size_t>> faces;
    for (size_t o = 0; o < model_.objects.size(); ++o) {
      const ModelObject& object = model_.objects[o];
      if (IsGroundType(object.type)) {
        for (size_t f = 0; f < object.faces.size(); ++f) faces.emplace_back(o, f);
      } else if (IsBuildingType(object.type)) {
        for (size_t f : BottomFaces(o)) faces.emplace_back(o, f);
      }
    }
    m.crack_surface_faces = faces.size();
    struct EdgeUse {
      uint32_t count = 0;
      uint32_t face = 0;  // index into `faces` of the first use
      uint32_t a = 0;     // merged vertex indices, as first used
      uint32_t b = 0;
    };
    std::unordered_map<uint64_t, EdgeUse> uses;
    for (size_t fi = 0; fi < faces.size(); ++fi) {
      const ModelFace& face = model_.objects[faces[fi].first].faces[faces[fi].second];
      for (const auto& ring : face.rings) {
        const size_t n = ring.size();
        for (size_t i = 0; i < n; ++i) {
          const uint32_t a = canonical_[ring[i]];
          const uint32_t b = canonical_[ring[(i + 1) % n]];
          if (a == b) continue;
          EdgeUse& use = uses[EdgeKey(a, b)];
          if (use.count++ == 0) {
            use.face = static_cast<uint32_t>(fi);
            use.a = a;
            use.b = b;
          }
        }
      }
    }
    struct BoundaryEdge {
      Vec3 p0, p1;
      uint32_t face;
      double length_2d_m;
    };
    std::vector<BoundaryEdge> edges;
    for (const auto& [key, use] : uses) {
      if (use.count != 1) continue;
      const Vec3& p0 = model_.vertices[use.a];
      const Vec3& p1 = model_.vertices[use.b];
      edges.push_back({p0, p1, use.face, std::hypot(p1.x - p0.x, p1.y - p0.y)});
    }
    m.boundary_edges = edges.size();
    // A fixed order, independent of the hash map's.
    std::sort(edges.begin(), edges.end(), [](const BoundaryEdge& l, const BoundaryEdge& r) {
      return std::tie(l.p0.x, l.p0.y, l.p0.z, l.p1.x, l.p1.y, l.p1.z, l.face) <
             std::tie(r.p0.x, r.p0.y, r.p0.z, r.p1.x, r.p1.y, r.p1.z, r.face);
    });
    const double tol = options_.crack_lateral_tolerance_m;
    std::vector<Box2> boxes(edges.size());
    for (size_t i = 0; i < edges.size(); ++i) {
      if (edges[i].length_2d_m <= options_.crack_min_overlap_m) continue;  // cannot overlap enough
      Box2 b;
      b.Add(edges[i].p0.x, edges[i].p0.y);
      b.Add(edges[i].p1.x, edges[i].p1.y);
      boxes[i] = b.Expanded(tol);
    }
    const Grid2d grid(boxes);
    struct Overlap {
      uint32_t edge;
      double from_m, to_m;  // along the edge, from its p0
      bool height_mismatch;
    };
    std::vector<Overlap> overlaps;
    struct PairSamples {
      double overlap_m = 0;
      std::vector<double> dz_m;
    };
    std::map<std::string, PairSamples> by_types;
    std::vector<size_t> seen(edges.size(), std::numeric_limits<size_t>::max());
    for (size_t i = 0; i < edges.size(); ++i) {
      if (boxes[i].Empty()) continue;
      size_t i0, i1, j0, j1;
      grid.CellRange(boxes[i], &i0, &i1, &j0, &j1);
      for (size_t cj = j0; cj <= j1; ++cj) {
        for (size_t ci = i0; ci <= i1; ++ci) {
          for (uint32_t j : grid.Cell(ci, cj)) {
            if (j <= i || seen[j] == i) continue;
            seen[j] = i;
            if (edges[j].face == edges[i].face) continue;
            const Box2& bj = boxes[j];
            const Box2& bi = boxes[i];
            if (bj.min_x > bi.max_x || bj.max_x < bi.min_x || bj.min_y > bi.max_y ||
                bj.max_y < bi.min_y) {
              continue;
            }
            double overlap_m = 0, dz_m = 0;
            if (!PairOverlap(edges[i], edges[j], static_cast<uint32_t>(i), static_cast<uint32_t>(j),
                             overlaps, &overlap_m, &dz_m)) {
              continue;
            }
            const std::string& type_i = model_.objects[faces[edges[i].face].first].type;
            const std::string& type_j = model_.objects[faces[edges[j].face].first].type;
            PairSamples& pair_samples =
                by_types[std::min(type_i, type_j) + "/" + std::max(type_i, type_j)];
            pair_samples.overlap_m += overlap_m;
            pair_samples.dz_m.push_back(dz_m);
          }
        }
      }
    }
    for (const auto& [types, samples] : by_types) {
      m.crack_pairs_by_types[types] = {samples.dz_m.size(), samples.overlap_m,
                                       Median(samples.dz_m)};
    }
    std::sort(overlaps.begin(), overlaps.end(), [](const Overlap& l, const Overlap& r) {
      return std::tie(l.edge, l.from_m) < std::tie(r.edge, r.from_m);
    });
    // Per edge, the length of the union of its overlaps (all of them, and the mismatched ones).
    for (size_t k = 0; k < overlaps.size();) {
      size_t end = k;
      while (end < overlaps.size() && overlaps[end].edge == overlaps[k].edge) ++end;
      for (int only_mismatch = 0; only_mismatch < 2; ++only_mismatch) {
        double length = 0, run_from = 0, run_to = -std::numeric_limits<double>::infinity();
        bool any = false;
        for (size_t q = k; q < end; ++q) {
          if (only_mismatch && !overlaps[q].height_mismatch) continue;
          any = true;
          if (overlaps[q].from_m > run_to) {
            if (std::isfinite(run_to)) length += run_to - run_from;
            run_from = overlaps[q].from_m;
            run_to = overlaps[q].to_m;
          } else {
            run_to = std::max(run_to, overlaps[q].to_m);
          }
        }
        if (!any) continue;
        length += run_to - run_from;
        if (only_mismatch) {
          ++m.crack_edges_height_mismatch;
          m.crack_length_height_mismatch_m += length;
        } else {
          ++m.crack_edges;
          m.crack_length_m += length;
        }
      }
      k = end;
    }
  }

  // When two boundary edges are a crack pair, appends their overlap to both and returns true with
  // the overlap's 2D length and the larger |dz| at its two ends.
  template <typename Edge, typename Overlap>
  bool PairOverlap(const Edge& e1, const Edge& e2, uint32_t i1, uint32_t i2,
                   std::vector<Overlap>& out, double* overlap_m, double* dz_m) const {
    const bool first_longer = e1.length_2d_m >= e2.length_2d_m;
    const Edge& ref = first_longer ? e1 : e2;
    const Edge& other = first_longer ? e2 : e1;
    const double length = ref.length_2d_m;
    const double dx = (ref.p1.x - ref.p0.x) / length, dy = (ref.p1.y - ref.p0.y) / length;
    auto along = [&](const Vec3& p) { return (p.x - ref.p0.x) * dx + (p.y - ref.p0.y) * dy; };
    auto across = [&](const Vec3& p) { return -(p.x - ref.p0.x) * dy + (p.y - ref.p0.y) * dx; };
    const double s0 = along(other.p0), s1 = along(other.p1);
    const double lo = std::max(0.0, std::min(s0, s1));
    const double hi = std::min(length, std::max(s0, s1));
    if (!(hi - lo > options_.crack_min_overlap_m)) return false;
    const double h0 = across(other.p0), h1 = across(other.p1);
    // Parameters on `other` (0 at its p0, 1 at its p1) of the overlap's ends.
    const double t_lo = (lo - s0) / (s1 - s0), t_hi = (hi - s0) / (s1 - s0);
    const double tol = options_.crack_lateral_tolerance_m;
    if (std::abs(h0 + t_lo * (h1 - h0)) > tol || std::abs(h0 + t_hi * (h1 - h0)) > tol) {
      return false;
    }
    auto z_ref = [&](double s) { return ref.p0.z + s / length * (ref.p1.z - ref.p0.z); };
    auto z_other = [&](double t) { return other.p0.z + t * (other.p1.z - other.p0.z); };
    *dz_m = std::max(std::abs(z_ref(lo) - z_other(t_lo)), std::abs(z_ref(hi) - z_other(t_hi)));
    *overlap_m = hi - lo;
    const bool mismatch = *dz_m > options_.crack_closed_dz_m;
    const uint32_t ref_index = first_longer ? i1 : i2;
    const uint32_t other_index = first_longer ? i2 : i1;
    out.push_back({ref_index, lo, hi, mismatch});
    const double u_lo = t_lo * other.length_2d_m, u_hi = t_hi * other.length_2d_m;
    out.push_back({other_index, std::min(u_lo, u_hi), std::max(u_lo, u_hi), mismatch});
    return true;
  }

  const CityModel& model_;
  const MetricsOptions& options_;
  std::vector<std::vector<FaceGeom>> face_geoms_;
  std::vector<uint32_t> canonical_;
};

json NumberOrNull(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json StatsToJson(const SurfaceErrorStats& s, bool per_object) {
  json j = {{"count", s.count},
            {"with_points", s.with_points},
            {"median_of_medians_m", NumberOrNull(s.median_of_medians_m)},
            {"mean_of_medians_m", NumberOrNull(s.mean_of_medians_m)},
            {"overall_median_m", NumberOrNull(s.overall_median_m)},
            {"overall_signed_median_m", NumberOrNull(s.overall_signed_median_m)},
            {"matched_points", s.matched_points}};
  if (per_object) {
    json list = json::array();
    for (const ObjectError& e : s.per_object) {
      list.push_back({{"id", e.id},
                      {"type", e.type},
                      {"points", e.point_count},
                      {"median_abs_error_m", NumberOrNull(e.median_abs_error_m)},
                      {"median_signed_error_m", NumberOrNull(e.median_signed_error_m)}});
    }
    j["per_object"] = std::move(list);
  }
  return j;
}

std::string Metres(double v) { return std::isfinite(v) ? fmt::format("{:.3f} m", v) : "n/a"; }

}  // namespace

CityModel ParseCityJson(const json& doc) {
  if (!doc.is_object() || doc.value("type", std::string()) != "CityJSON") {
    Fail("not a CityJSON document (no \"type\": \"CityJSON\")");
  }
  CityModel model;
  model.version = doc.value("version", std::string());
  double scale[3] = {1, 1, 1};
  double translate[3] = {0, 0, 0};
  const auto transform = doc.find("transform");
  if (transform != doc.end() && transform->is_object()) {
    model.has_transform = true;
    for (int k = 0; k < 3; ++k) {
      scale[k] = transform->at("scale").at(k).get<double>();
      translate[k] = transform->at("translate").at(k).get<double>();
    }
  }
  const json& vertices = doc.at("vertices");
  model.vertices.reserve(vertices.size());
  for (const json& v : vertices) {
    if (!v.is_array() || v.size() < 3) Fail("a vertex is not [x, y, z]: {}", v.dump());
    model.vertices.push_back({v[0].get<double>() * scale[0] + translate[0],
                              v[1].get<double>() * scale[1] + translate[1],
                              v[2].get<double>() * scale[2] + translate[2]});
  }
  for (const auto& [id, object] : doc.at("CityObjects").items()) {
    ModelObject out;
    out.id = id;
    out.type = object.value("type", std::string());
    ++model.objects_per_type[out.type];
    const json* best = nullptr;
    const auto geometries = object.find("geometry");
    if (geometries != object.end() && geometries->is_array()) {
      for (const json& g : *geometries) {
        if (!g.is_object() || !IsSurfaceOrSolidType(g.value("type", std::string()))) continue;
        if (best == nullptr || ParseLod(g) > out.lod) {
          best = &g;
          out.lod = ParseLod(g);
        }
      }
    }
    if (best != nullptr) {
      out.geometry_type = best->at("type").get<std::string>();
      GeometryParser(*best, model.vertices.size(), id).Parse(out);
    }
    model.objects.push_back(std::move(out));
  }
  return model;
}

CityModel ReadCityJsonFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot open", path.string());
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::exception& e) {
    Fail("{}: not valid JSON: {}", path.string(), e.what());
  }
  try {
    return ParseCityJson(doc);
  } catch (const json::exception& e) {
    Fail("{}: {}", path.string(), e.what());
  } catch (const Error& e) {
    Fail("{}: {}", path.string(), e.what());
  }
}

std::vector<LidarPoint> ReadLasPoints(const std::vector<std::filesystem::path>& paths,
                                      const std::vector<uint8_t>& classes, size_t* total_read) {
  std::vector<LidarPoint> points;
  size_t total = 0;
  std::vector<ingest::SfmPoint> batch;
  for (const auto& path : paths) {
    ingest::Reconstruction rec = ingest::ReadReconstruction(path, ingest::SfmFormat::kLas);
    if (const auto hint = rec.points->TotalHint()) points.reserve(points.size() + *hint);
    while (rec.points->Read(batch, 1 << 16) > 0) {
      total += batch.size();
      for (const ingest::SfmPoint& p : batch) {
        const uint8_t c = p.classification.value_or(0);
        if (!classes.empty() && !HasClass(classes, c)) continue;
        points.push_back({p.xyz.x(), p.xyz.y(), p.xyz.z(), c});
      }
      batch.clear();
    }
  }
  if (total_read != nullptr) *total_read = total;
  return points;
}

Metrics ComputeMetrics(const CityModel& model, const std::vector<LidarPoint>& points,
                       const MetricsOptions& options) {
  return MetricsComputer(model, options).Compute(points);
}

json MetricsToJson(const Metrics& m, bool per_object) {
  json types = json::object();
  for (const auto& [type, n] : m.objects_per_type) types[type] = n;
  json pairs = json::object();
  for (const auto& [key, p] : m.crack_pairs_by_types) {
    pairs[key] = {{"pairs", p.pairs},
                  {"overlap_length_m", p.overlap_length_m},
                  {"median_dz_m", NumberOrNull(p.median_dz_m)}};
  }
  return {{"version", m.version},
          {"vertices", m.vertex_count},
          {"faces", m.face_count},
          {"objects_per_type", std::move(types)},
          {"points_used", m.points_used},
          {"buildings", StatsToJson(m.buildings, per_object)},
          {"buildings_without_roof", m.buildings_without_roof},
          {"roof_fallback_points", m.roof_fallback_points},
          {"ground", StatsToJson(m.ground, per_object)},
          {"solids", m.solids},
          {"open_solids", m.open_solids},
          {"misoriented_solids", m.misoriented_solids},
          {"negative_volume_solids", m.negative_volume_solids},
          {"non_solid_buildings", m.non_solid_buildings},
          {"crack_surface_faces", m.crack_surface_faces},
          {"boundary_edges", m.boundary_edges},
          {"crack_edges", m.crack_edges},
          {"crack_length_m", m.crack_length_m},
          {"crack_edges_height_mismatch", m.crack_edges_height_mismatch},
          {"crack_length_height_mismatch_m", m.crack_length_height_mismatch_m},
          {"crack_pairs_by_types", std::move(pairs)}};
}

std::string FormatMetricsTable(const Metrics& m) {
  std::string out;
  auto line = [&out](const std::string& name, const std::string& value) {
    out += fmt::format("  {:<44} {}\n", name, value);
  };
  out +=
      fmt::format("CityJSON {}: {} vertices, {} faces\n", m.version, m.vertex_count, m.face_count);
  for (const auto& [type, n] : m.objects_per_type) line("objects " + type, std::to_string(n));
  line("lidar points used (building + ground classes)", std::to_string(m.points_used));
  for (int k = 0; k < 2; ++k) {
    const SurfaceErrorStats& s = k == 0 ? m.buildings : m.ground;
    out += k == 0 ? "Buildings: roof height vs class 6 points in the footprint\n"
                  : "Ground: surface height vs class 2 and 9 points\n";
    line("objects evaluated", std::to_string(s.count));
    line("objects with >= 10 points", std::to_string(s.with_points));
    line("median of per-object median |error|", Metres(s.median_of_medians_m));
    line("mean of per-object median |error|", Metres(s.mean_of_medians_m));
    line("median |error| over all matched points", Metres(s.overall_median_m));
    line("median signed error (model - point)", Metres(s.overall_signed_median_m));
    line("matched (object, point) pairs", std::to_string(s.matched_points));
    if (k == 0) {
      line("buildings without a roof face", std::to_string(m.buildings_without_roof));
      line("points under no roof face (non-flat roofs)", std::to_string(m.roof_fallback_points));
    }
  }
  out += "Building solids\n";
  line("solids checked", std::to_string(m.solids));
  line("open (an edge not used exactly twice)", std::to_string(m.open_solids));
  line("misoriented (an edge used twice the same way)", std::to_string(m.misoriented_solids));
  line("negative volume", std::to_string(m.negative_volume_solids));
  line("buildings whose geometry is not a solid", std::to_string(m.non_solid_buildings));
  out += "Cracks in the ground + building-bottom surface\n";
  line("faces in the surface", std::to_string(m.crack_surface_faces));
  line("boundary edges (used by one face)", std::to_string(m.boundary_edges));
  line("crack edges", std::to_string(m.crack_edges));
  line("crack length (2D, both sides)", fmt::format("{:.2f} m", m.crack_length_m));
  line("crack edges with a height mismatch", std::to_string(m.crack_edges_height_mismatch));
  line("crack length with a height mismatch",
       fmt::format("{:.2f} m", m.crack_length_height_mismatch_m));
  for (const auto& [key, p] : m.crack_pairs_by_types) {
    line("crack pairs " + key, fmt::format("{} pairs, {:.2f} m, median |dz| {}", p.pairs,
                                           p.overlap_length_m, Metres(p.median_dz_m)));
  }
  return out;
}

}  // namespace geolift::bench

#ifdef GEOLIFT_DELFT_METRICS_MAIN

namespace {

constexpr const char* kUsage =
    "usage: geolift-bench-delft-metrics CITYJSON LAS... [--json] [--per-object]\n"
    "  Measures a CityJSON model (1.0-2.0, with or without transform) against classified LAS\n"
    "  points: building roof height vs class 6 points in each footprint, ground surface height\n"
    "  vs class 2 and 9 points, open / misoriented / negative-volume building solids, and cracks\n"
    "  in the ground + building-bottom surface. --json prints a JSON object instead of the\n"
    "  table; --per-object adds every object's point count and median error to it. The exact\n"
    "  definitions are in bench/delft_metrics.cc.\n";

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

int main(int argc, char** argv) {
  using geolift::bench::MetricsOptions;
  bool as_json = false, per_object = false;
  std::vector<std::filesystem::path> inputs;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--json") {
      as_json = true;
    } else if (arg == "--per-object") {
      per_object = true;
    } else if (arg == "--help" || arg == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (arg.starts_with("--")) {
      std::fprintf(stderr, "unknown option %s\n%s", arg.c_str(), kUsage);
      return 2;
    } else {
      inputs.emplace_back(arg);
    }
  }
  if (inputs.size() < 2) {
    std::fputs(kUsage, stderr);
    return 2;
  }
  try {
    const auto start = std::chrono::steady_clock::now();
    const geolift::bench::CityModel model = geolift::bench::ReadCityJsonFile(inputs[0]);
    const double read_model_s = SecondsSince(start);
    const MetricsOptions options;
    std::vector<uint8_t> classes = options.building_classes;
    classes.insert(classes.end(), options.ground_classes.begin(), options.ground_classes.end());
    size_t points_read = 0;
    const auto points_start = std::chrono::steady_clock::now();
    const std::vector<geolift::bench::LidarPoint> points =
        geolift::bench::ReadLasPoints({inputs.begin() + 1, inputs.end()}, classes, &points_read);
    const double read_points_s = SecondsSince(points_start);
    const auto compute_start = std::chrono::steady_clock::now();
    const geolift::bench::Metrics metrics = geolift::bench::ComputeMetrics(model, points, options);
    const double compute_s = SecondsSince(compute_start);
    const double total_s = SecondsSince(start);
    if (as_json) {
      nlohmann::json j = geolift::bench::MetricsToJson(metrics, per_object);
      j["input"] = {{"cityjson", inputs[0].string()}, {"las", nlohmann::json::array()}};
      for (size_t i = 1; i < inputs.size(); ++i) j["input"]["las"].push_back(inputs[i].string());
      j["points_read"] = points_read;
      j["timing_s"] = {{"read_cityjson", read_model_s},
                       {"read_las", read_points_s},
                       {"compute", compute_s},
                       {"total", total_s}};
      std::printf("%s\n", j.dump(2).c_str());
    } else {
      std::printf("%s", geolift::bench::FormatMetricsTable(metrics).c_str());
      std::printf("%zu lidar points read; %.2f s (CityJSON %.2f s, LAS %.2f s, measures %.2f s)\n",
                  points_read, total_s, read_model_s, read_points_s, compute_s);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}

#endif  // GEOLIFT_DELFT_METRICS_MAIN
