#include "lift/writers/validate.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <numeric>
#include <optional>
#include <regex>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "core/error.h"

namespace geolift::lift {
namespace {

using nlohmann::json;

// ---------------------------------------------------------------------------------------------
// Shells

class DisjointSets {
 public:
  explicit DisjointSets(size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }
  int Find(int x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  void Union(int a, int b) { parent_[Find(a)] = Find(b); }

 private:
  std::vector<int> parent_;
};

constexpr double kMergeToleranceM = 1e-9;

struct CellHash {
  size_t operator()(const std::array<int64_t, 3>& c) const {
    const auto u = [](int64_t x) { return static_cast<uint64_t>(x); };
    return static_cast<size_t>(u(c[0]) * 73856093ULL ^ u(c[1]) * 19349663ULL ^
                               u(c[2]) * 83492791ULL);
  }
};

// The merged id of every vertex: a vertex within kMergeToleranceM of an earlier representative
// takes its id. Cells of the tolerance's size, searched with their 26 neighbours, find them.
std::vector<int> MergeVertices(const std::vector<Eigen::Vector3d>& vertices) {
  std::unordered_map<std::array<int64_t, 3>, std::vector<int>, CellHash> cells;
  std::vector<int> merged(vertices.size());
  for (size_t i = 0; i < vertices.size(); ++i) {
    const Eigen::Vector3d& v = vertices[i];
    merged[i] = static_cast<int>(i);
    if (!v.allFinite() || v.cwiseAbs().maxCoeff() > 1e9) continue;  // its own vertex
    const std::array<int64_t, 3> cell = {
        static_cast<int64_t>(std::floor(v.x() / kMergeToleranceM)),
        static_cast<int64_t>(std::floor(v.y() / kMergeToleranceM)),
        static_cast<int64_t>(std::floor(v.z() / kMergeToleranceM))};
    std::optional<int> found;
    for (int dx = -1; dx <= 1 && !found; ++dx) {
      for (int dy = -1; dy <= 1 && !found; ++dy) {
        for (int dz = -1; dz <= 1 && !found; ++dz) {
          const auto it = cells.find({cell[0] + dx, cell[1] + dy, cell[2] + dz});
          if (it == cells.end()) continue;
          for (int rep : it->second) {
            if ((vertices[rep] - v).norm() <= kMergeToleranceM) {
              found = rep;
              break;
            }
          }
        }
      }
    }
    if (found) {
      merged[i] = *found;
    } else {
      cells[cell].push_back(static_cast<int>(i));
    }
  }
  return merged;
}

struct EdgeUse {
  int forward = 0;   // from the lower to the higher vertex id
  int backward = 0;  // the other way
  int first_triangle = -1;
};

}  // namespace

ShellCheck CheckShell(const std::vector<Eigen::Vector3d>& vertices,
                      const std::vector<std::array<int, 3>>& triangles) {
  const int64_t vertex_count = static_cast<int64_t>(vertices.size());
  for (size_t t = 0; t < triangles.size(); ++t) {
    for (int index : triangles[t]) {
      if (index < 0 || index >= vertex_count) {
        Fail("CheckShell: triangle {} uses vertex {}, outside the {} vertices", t, index,
             vertex_count);
      }
    }
  }
  ShellCheck check;
  const std::vector<int> merged = MergeVertices(vertices);
  std::vector<std::array<int, 3>> tris(triangles.size());
  std::vector<bool> usable(triangles.size(), false);
  for (size_t t = 0; t < triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) tris[t][k] = merged[triangles[t][k]];
    const auto& [a, b, c] = tris[t];
    if (a == b || b == c || a == c) {
      ++check.degenerate_triangles;
      continue;
    }
    usable[t] = true;
    const Eigen::Vector3d ab = vertices[b] - vertices[a], ac = vertices[c] - vertices[a];
    const double longest_m2 =
        std::max({ab.squaredNorm(), ac.squaredNorm(), (vertices[c] - vertices[b]).squaredNorm()});
    if (ab.cross(ac).norm() <= 1e-12 * longest_m2) ++check.degenerate_triangles;
  }

  std::unordered_map<uint64_t, EdgeUse> edges;
  edges.reserve(triangles.size() * 2);
  DisjointSets pieces(triangles.size());
  DisjointSets fans(triangles.size() * 3);  // corners: 3 * triangle + k
  const auto corner_of = [&](int t, int vertex) {
    for (int k = 0; k < 3; ++k) {
      if (tris[t][k] == vertex) return 3 * t + k;
    }
    return 3 * t;  // not reached
  };
  Eigen::Vector3d reference = Eigen::Vector3d::Zero();
  bool have_reference = false;
  double six_volume = 0;
  for (size_t ti = 0; ti < tris.size(); ++ti) {
    if (!usable[ti]) continue;
    const int t = static_cast<int>(ti);
    const auto& tri = tris[t];
    if (!have_reference) {
      reference = vertices[tri[0]];
      have_reference = true;
    }
    const Eigen::Vector3d a = vertices[tri[0]] - reference, b = vertices[tri[1]] - reference,
                          c = vertices[tri[2]] - reference;
    six_volume += a.dot(b.cross(c));
    for (int k = 0; k < 3; ++k) {
      const int from = tri[k], to = tri[(k + 1) % 3];
      const uint64_t lo = static_cast<uint32_t>(std::min(from, to));
      const uint64_t hi = static_cast<uint32_t>(std::max(from, to));
      EdgeUse& use = edges[lo << 32 | hi];
      (from < to ? use.forward : use.backward) += 1;
      if (use.first_triangle < 0) {
        use.first_triangle = t;
      } else {
        pieces.Union(use.first_triangle, t);
        fans.Union(corner_of(use.first_triangle, from), corner_of(t, from));
        fans.Union(corner_of(use.first_triangle, to), corner_of(t, to));
      }
    }
  }
  for (const auto& [key, use] : edges) {
    const int uses = use.forward + use.backward;
    if (uses == 1) {
      ++check.boundary_edges;
    } else if (uses > 2) {
      ++check.non_manifold_edges;
    } else if (use.forward == 2 || use.backward == 2) {
      ++check.inconsistent_edges;
    }
  }
  std::vector<int> fan_of_vertex(vertices.size(), -1);
  std::vector<bool> counted(vertices.size(), false);
  std::unordered_set<int> piece_roots;
  for (size_t ti = 0; ti < tris.size(); ++ti) {
    if (!usable[ti]) continue;
    const int t = static_cast<int>(ti);
    piece_roots.insert(pieces.Find(t));
    for (int k = 0; k < 3; ++k) {
      const int v = tris[t][k];
      const int fan = fans.Find(3 * t + k);
      if (fan_of_vertex[v] < 0) {
        fan_of_vertex[v] = fan;
      } else if (fan_of_vertex[v] != fan && !counted[v]) {
        counted[v] = true;
        ++check.non_manifold_vertices;
      }
    }
  }
  check.components = static_cast<int64_t>(piece_roots.size());
  check.volume_m3 = six_volume / 6.0;
  check.closed = have_reference && check.boundary_edges == 0 && check.non_manifold_edges == 0;
  check.oriented = have_reference && check.inconsistent_edges == 0 && check.volume_m3 > 0;
  return check;
}

namespace {

// ---------------------------------------------------------------------------------------------
// CityJSON

const std::set<std::string>& FirstLevelTypes() {
  static const std::set<std::string> kTypes = {"Bridge",
                                               "Building",
                                               "CityFurniture",
                                               "CityObjectGroup",
                                               "GenericCityObject",
                                               "LandUse",
                                               "OtherConstruction",
                                               "PlantCover",
                                               "SolitaryVegetationObject",
                                               "TINRelief",
                                               "TransportSquare",
                                               "Railway",
                                               "Road",
                                               "Tunnel",
                                               "WaterBody",
                                               "Waterway"};
  return kTypes;
}

const std::set<std::string>& SecondLevelTypes() {
  static const std::set<std::string> kTypes = {"BridgePart",
                                               "BridgeInstallation",
                                               "BridgeConstructiveElement",
                                               "BridgeRoom",
                                               "BridgeFurniture",
                                               "BuildingPart",
                                               "BuildingInstallation",
                                               "BuildingConstructiveElement",
                                               "BuildingFurniture",
                                               "BuildingStorey",
                                               "BuildingRoom",
                                               "BuildingUnit",
                                               "TunnelPart",
                                               "TunnelInstallation",
                                               "TunnelConstructiveElement",
                                               "TunnelHollowSpace",
                                               "TunnelFurniture"};
  return kTypes;
}

const std::set<std::string>& SemanticSurfaceTypes() {
  static const std::set<std::string> kTypes = {
      // Buildings, bridges, tunnels
      "RoofSurface", "GroundSurface", "WallSurface", "ClosureSurface", "OuterCeilingSurface",
      "OuterFloorSurface", "Window", "Door", "InteriorWallSurface", "CeilingSurface",
      "FloorSurface",
      // Water bodies
      "WaterSurface", "WaterGroundSurface", "WaterClosureSurface",
      // Transportation
      "TrafficArea", "AuxiliaryTrafficArea", "TransportationMarking", "TransportationHole"};
  return kTypes;
}

struct GeometryShape {
  int boundary_depth;  // nesting of "boundaries" down to the vertex indices
  int values_depth;    // nesting of semantics "values"
  // The fewest items an array may hold, from the innermost level (index 0: a ring or a line
  // string) to the outermost (the boundaries themselves).
  std::vector<size_t> min_items;
};

std::optional<GeometryShape> ShapeOf(const std::string& type) {
  if (type == "MultiPoint") return GeometryShape{1, 1, {0}};
  if (type == "MultiLineString") return GeometryShape{2, 1, {2, 0}};
  if (type == "MultiSurface" || type == "CompositeSurface") return GeometryShape{3, 1, {3, 1, 0}};
  if (type == "Solid") return GeometryShape{4, 2, {3, 1, 1, 1}};
  if (type == "MultiSolid" || type == "CompositeSolid") {
    return GeometryShape{5, 3, {3, 1, 1, 1, 0}};
  }
  return std::nullopt;
}

bool IsIndex(const json& v) { return v.is_number_integer(); }

// The value of an integer JSON number, saturated into int64.
int64_t IndexValue(const json& v) {
  if (v.is_number_unsigned()) {
    const uint64_t u = v.get<uint64_t>();
    return u > static_cast<uint64_t>(INT64_MAX) ? INT64_MAX : static_cast<int64_t>(u);
  }
  return v.get<int64_t>();
}

bool IsNumberArray(const json& v, size_t size) {
  if (!v.is_array() || v.size() != size) return false;
  return std::all_of(v.begin(), v.end(), [](const json& x) { return x.is_number(); });
}

class CityJsonChecker {
 public:
  explicit CityJsonChecker(const json& doc) : doc_(doc) {}

  std::vector<std::string> Run() {
    if (!doc_.is_object()) {
      Add("the document", "is not a JSON object");
      return Finish();
    }
    CheckHeader();
    CheckVertices();
    CheckTemplates();
    const auto objects = doc_.find("CityObjects");
    if (objects == doc_.end()) {
      Add("the document", "has no \"CityObjects\"");
    } else if (!objects->is_object()) {
      Add("\"CityObjects\"", "is not an object");
    } else {
      for (const auto& [id, object] : objects->items()) CheckObject(*objects, id, object);
    }
    return Finish();
  }

 private:
  static constexpr size_t kMaxViolations = 200;

  void Add(const std::string& where, const std::string& what) {
    ++violation_count_;
    if (violations_.size() < kMaxViolations) violations_.push_back(where + " " + what);
  }

  std::vector<std::string> Finish() {
    if (violation_count_ > violations_.size()) {
      violations_.push_back(
          fmt::format("... and {} more violations", violation_count_ - violations_.size()));
    }
    return std::move(violations_);
  }

  void CheckHeader() {
    const auto type = doc_.find("type");
    if (type == doc_.end()) {
      Add("the document", "has no \"type\"");
    } else if (*type != "CityJSON") {
      Add("\"type\"", fmt::format("is {}, not \"CityJSON\"", type->dump()));
    }
    const auto version = doc_.find("version");
    if (version == doc_.end()) {
      Add("the document", "has no \"version\"");
    } else if (*version != "2.0") {
      Add("\"version\"", fmt::format("is {}, not \"2.0\"", version->dump()));
    }
    const auto transform = doc_.find("transform");
    if (transform == doc_.end()) {
      Add("the document", "has no \"transform\" (required in CityJSON 2.0)");
    } else if (!transform->is_object()) {
      Add("\"transform\"", "is not an object");
    } else {
      const auto scale = transform->find("scale");
      if (scale == transform->end() || !IsNumberArray(*scale, 3)) {
        Add("\"transform\".\"scale\"", "is not an array of 3 numbers");
      } else if (std::any_of(scale->begin(), scale->end(),
                             [](const json& s) { return s.get<double>() == 0; })) {
        Add("\"transform\".\"scale\"", "has a zero");
      }
      const auto translate = transform->find("translate");
      if (translate == transform->end() || !IsNumberArray(*translate, 3)) {
        Add("\"transform\".\"translate\"", "is not an array of 3 numbers");
      }
    }
    const auto metadata = doc_.find("metadata");
    if (metadata != doc_.end()) {
      if (!metadata->is_object()) {
        Add("\"metadata\"", "is not an object");
      } else {
        const auto extent = metadata->find("geographicalExtent");
        if (extent != metadata->end()) CheckExtent("\"metadata\".\"geographicalExtent\"", *extent);
        const auto crs = metadata->find("referenceSystem");
        static const std::regex kCrsUrl("^https?://www\\.opengis\\.net/def/crs/.+");
        if (crs != metadata->end() &&
            (!crs->is_string() || !std::regex_match(crs->get<std::string>(), kCrsUrl))) {
          Add("\"metadata\".\"referenceSystem\"",
              fmt::format("is {}, not an OGC CRS URL such as "
                          "\"https://www.opengis.net/def/crs/EPSG/0/7415\"",
                          crs->dump()));
        }
      }
    }
    const auto extensions = doc_.find("extensions");
    has_extensions_ = extensions != doc_.end() && extensions->is_object() && !extensions->empty();
    if (extensions != doc_.end() && !extensions->is_object()) {
      Add("\"extensions\"", "is not an object");
    }
  }

  void CheckExtent(const std::string& where, const json& extent) {
    if (!IsNumberArray(extent, 6)) {
      Add(where, "is not an array of 6 numbers");
      return;
    }
    for (int i = 0; i < 3; ++i) {
      if (extent[i].get<double>() > extent[i + 3].get<double>()) {
        Add(where, fmt::format("has minimum {} above maximum {} on axis {}", extent[i].dump(),
                               extent[i + 3].dump(), i));
      }
    }
  }

  void CheckVertices() {
    const auto vertices = doc_.find("vertices");
    if (vertices == doc_.end()) {
      Add("the document", "has no \"vertices\"");
      return;
    }
    if (!vertices->is_array()) {
      Add("\"vertices\"", "is not an array");
      return;
    }
    vertex_count_ = static_cast<int64_t>(vertices->size());
    for (size_t i = 0; i < vertices->size(); ++i) {
      const json& v = (*vertices)[i];
      if (!v.is_array() || v.size() != 3 || !IsIndex(v[0]) || !IsIndex(v[1]) || !IsIndex(v[2])) {
        Add(fmt::format("\"vertices\"[{}]", i),
            fmt::format("is {}, not an array of 3 integers", v.dump()));
      }
    }
  }

  void CheckTemplates() {
    const auto templates = doc_.find("geometry-templates");
    if (templates == doc_.end()) return;
    const std::string where = "\"geometry-templates\"";
    if (!templates->is_object()) {
      Add(where, "is not an object");
      return;
    }
    const auto vertices = templates->find("vertices-templates");
    int64_t template_vertex_count = 0;
    if (vertices == templates->end() || !vertices->is_array()) {
      Add(where, "has no \"vertices-templates\" array");
    } else {
      template_vertex_count = static_cast<int64_t>(vertices->size());
      for (size_t i = 0; i < vertices->size(); ++i) {
        if (!IsNumberArray((*vertices)[i], 3)) {
          Add(fmt::format("{}.\"vertices-templates\"[{}]", where, i), "is not 3 numbers");
        }
      }
    }
    const auto list = templates->find("templates");
    if (list == templates->end() || !list->is_array()) {
      Add(where, "has no \"templates\" array");
      return;
    }
    template_count_ = static_cast<int64_t>(list->size());
    for (size_t i = 0; i < list->size(); ++i) {
      CheckGeometry(fmt::format("{}.\"templates\"[{}]", where, i), (*list)[i],
                    template_vertex_count, /*in_template=*/true);
    }
  }

  void CheckObject(const json& objects, const std::string& id, const json& object) {
    const std::string where = fmt::format("CityObjects[{}]", json(id).dump());
    if (!object.is_object()) {
      Add(where, "is not an object");
      return;
    }
    const auto type = object.find("type");
    if (type == object.end() || !type->is_string()) {
      Add(where, "has no \"type\" string");
    } else {
      const std::string t = type->get<std::string>();
      if (!t.empty() && t[0] == '+') {
        if (!has_extensions_) {
          Add(where, fmt::format("has the Extension type \"{}\" but the document declares no "
                                 "\"extensions\"",
                                 t));
        }
      } else if (SecondLevelTypes().count(t) > 0) {
        const auto parents = object.find("parents");
        if (parents == object.end() || !parents->is_array() || parents->empty()) {
          Add(where, fmt::format("is a {} (a 2nd-level City Object) without \"parents\"", t));
        }
      } else if (FirstLevelTypes().count(t) == 0) {
        Add(where, fmt::format("has type \"{}\", not a CityJSON 2.0 City Object type", t));
      }
    }
    const auto attributes = object.find("attributes");
    if (attributes != object.end() && !attributes->is_object()) {
      Add(where + ".attributes", "is not an object");
    }
    const auto extent = object.find("geographicalExtent");
    if (extent != object.end()) CheckExtent(where + ".geographicalExtent", *extent);
    CheckLinks(objects, id, object, where, "parents", "children");
    CheckLinks(objects, id, object, where, "children", "parents");
    const auto geometry = object.find("geometry");
    if (geometry != object.end()) {
      if (!geometry->is_array()) {
        Add(where + ".geometry", "is not an array");
      } else {
        for (size_t i = 0; i < geometry->size(); ++i) {
          CheckGeometry(fmt::format("{}.geometry[{}]", where, i), (*geometry)[i], vertex_count_,
                        /*in_template=*/false);
        }
      }
    }
  }

  // Every id in object[key] must exist, and list `id` in its `reverse_key`.
  void CheckLinks(const json& objects, const std::string& id, const json& object,
                  const std::string& where, const char* key, const char* reverse_key) {
    const auto links = object.find(key);
    if (links == object.end()) return;
    if (!links->is_array()) {
      Add(fmt::format("{}.{}", where, key), "is not an array");
      return;
    }
    for (const json& link : *links) {
      if (!link.is_string()) {
        Add(fmt::format("{}.{}", where, key), fmt::format("holds {}, not an id", link.dump()));
        continue;
      }
      const auto other = objects.find(link.get<std::string>());
      if (other == objects.end()) {
        Add(fmt::format("{}.{}", where, key),
            fmt::format("refers to {}, which is not a City Object", link.dump()));
        continue;
      }
      const auto reverse = other->is_object() ? other->find(reverse_key) : other->end();
      const bool listed = other->is_object() && reverse != other->end() && reverse->is_array() &&
                          std::find(reverse->begin(), reverse->end(), json(id)) != reverse->end();
      if (!listed) {
        Add(fmt::format("{}.{}", where, key),
            fmt::format("refers to {}, whose \"{}\" does not list {}", link.dump(), reverse_key,
                        json(id).dump()));
      }
    }
  }

  void CheckGeometry(const std::string& where, const json& g, int64_t vertex_count,
                     bool in_template) {
    if (!g.is_object()) {
      Add(where, "is not an object");
      return;
    }
    const auto type_it = g.find("type");
    if (type_it == g.end() || !type_it->is_string()) {
      Add(where, "has no \"type\" string");
      return;
    }
    const std::string type = type_it->get<std::string>();
    if (type == "GeometryInstance") {
      if (in_template) {
        Add(where, "is a GeometryInstance inside a template");
        return;
      }
      CheckInstance(where, g);
      return;
    }
    const std::optional<GeometryShape> shape = ShapeOf(type);
    if (!shape) {
      Add(where, fmt::format("has type \"{}\", not a CityJSON geometry type", type));
      return;
    }
    static const std::regex kLod("^\\d(\\.\\d)?$");
    const auto lod = g.find("lod");
    if (lod == g.end()) {
      Add(where, "has no \"lod\"");
    } else if (!lod->is_string() || !std::regex_match(lod->get<std::string>(), kLod)) {
      Add(where + ".lod", fmt::format("is {}, not a string such as \"1\" or \"2.2\"", lod->dump()));
    }
    const auto boundaries = g.find("boundaries");
    if (boundaries == g.end()) {
      Add(where, "has no \"boundaries\"");
      return;
    }
    path_.clear();
    const bool boundaries_ok = CheckBoundaries(where + ".boundaries", *boundaries,
                                               shape->boundary_depth, *shape, vertex_count);
    const auto semantics = g.find("semantics");
    if (semantics != g.end()) {
      CheckSemantics(where + ".semantics", *semantics, boundaries_ok ? &*boundaries : nullptr,
                     shape->values_depth);
    }
  }

  void CheckInstance(const std::string& where, const json& g) {
    const auto tmpl = g.find("template");
    if (tmpl == g.end() || !IsIndex(*tmpl)) {
      Add(where, "has no integer \"template\"");
    } else if (IndexValue(*tmpl) < 0 || IndexValue(*tmpl) >= template_count_) {
      Add(where + ".template",
          fmt::format("is {}, outside the {} geometry templates", tmpl->dump(), template_count_));
    }
    const auto boundaries = g.find("boundaries");
    if (boundaries == g.end() || !boundaries->is_array() || boundaries->size() != 1 ||
        !IsIndex((*boundaries)[0])) {
      Add(where + ".boundaries", "is not an array of one vertex index");
    } else if (IndexValue((*boundaries)[0]) < 0 || IndexValue((*boundaries)[0]) >= vertex_count_) {
      Add(where + ".boundaries", fmt::format("uses vertex {}, outside the {} vertices",
                                             (*boundaries)[0].dump(), vertex_count_));
    }
    const auto matrix = g.find("transformationMatrix");
    if (matrix == g.end() || !IsNumberArray(*matrix, 16)) {
      Add(where, "has no \"transformationMatrix\" of 16 numbers");
    }
  }

  std::string PathText(const std::string& where) const {
    std::string text = where;
    for (size_t i : path_) text += fmt::format("[{}]", i);
    return text;
  }

  // Whether `b` is nested `depth` deep down to the vertex indices (vertex range errors are
  // reported but do not make the shape wrong).
  bool CheckBoundaries(const std::string& where, const json& b, int depth,
                       const GeometryShape& shape, int64_t vertex_count) {
    if (depth == 0) {
      if (!IsIndex(b)) {
        Add(PathText(where), fmt::format("is {} where a vertex index belongs (nesting depth {} "
                                         "expected)",
                                         b.dump(), shape.boundary_depth));
        return false;
      }
      const int64_t index = IndexValue(b);
      if (index < 0 || index >= vertex_count) {
        Add(PathText(where),
            fmt::format("uses vertex {}, outside the {} vertices", index, vertex_count));
      }
      return true;
    }
    if (!b.is_array()) {
      Add(PathText(where), fmt::format("is {} where an array belongs (nesting depth {} expected)",
                                       b.dump(), shape.boundary_depth));
      return false;
    }
    if (b.size() < shape.min_items[depth - 1]) {
      Add(PathText(where),
          fmt::format("has {} items, fewer than {}", b.size(), shape.min_items[depth - 1]));
    }
    bool ok = true;
    for (size_t i = 0; i < b.size(); ++i) {
      path_.push_back(i);
      ok = CheckBoundaries(where, b[i], depth - 1, shape, vertex_count) && ok;
      path_.pop_back();
      if (!ok) return false;  // one report per malformed geometry is enough
    }
    return true;
  }

  void CheckSemantics(const std::string& where, const json& semantics, const json* boundaries,
                      int values_depth) {
    if (!semantics.is_object()) {
      Add(where, "is not an object");
      return;
    }
    const auto surfaces = semantics.find("surfaces");
    int64_t surface_count = 0;
    if (surfaces == semantics.end() || !surfaces->is_array()) {
      Add(where, "has no \"surfaces\" array");
    } else {
      surface_count = static_cast<int64_t>(surfaces->size());
      for (size_t i = 0; i < surfaces->size(); ++i) {
        CheckSemanticSurface(fmt::format("{}.surfaces[{}]", where, i), (*surfaces)[i],
                             surface_count);
      }
    }
    const auto values = semantics.find("values");
    if (values == semantics.end()) {
      Add(where, "has no \"values\"");
      return;
    }
    if (boundaries == nullptr) return;  // its shape is already reported
    path_.clear();
    CheckValues(where + ".values", *values, *boundaries, values_depth, surface_count);
  }

  void CheckSemanticSurface(const std::string& where, const json& surface, int64_t count) {
    if (!surface.is_object()) {
      Add(where, "is not an object");
      return;
    }
    const auto type = surface.find("type");
    if (type == surface.end() || !type->is_string()) {
      Add(where, "has no \"type\" string");
    } else {
      const std::string t = type->get<std::string>();
      if ((t.empty() || t[0] != '+') && SemanticSurfaceTypes().count(t) == 0) {
        Add(where, fmt::format("has type \"{}\", not a CityJSON semantic surface type", t));
      }
    }
    const auto in_range = [&](const json& v) {
      return IsIndex(v) && IndexValue(v) >= 0 && IndexValue(v) < count;
    };
    const auto parent = surface.find("parent");
    if (parent != surface.end() && !in_range(*parent)) {
      Add(where + ".parent",
          fmt::format("is {}, not a surface index below {}", parent->dump(), count));
    }
    const auto children = surface.find("children");
    if (children != surface.end()) {
      if (!children->is_array() || !std::all_of(children->begin(), children->end(), in_range)) {
        Add(where + ".children", fmt::format("is not an array of surface indices below {}", count));
      }
    }
  }

  // `values` mirrors `boundaries` down to `depth` levels, then holds a surface index or null.
  void CheckValues(const std::string& where, const json& values, const json& boundaries, int depth,
                   int64_t surface_count) {
    if (values.is_null()) return;
    if (depth == 0) {
      if (!IsIndex(values)) {
        Add(PathText(where), fmt::format("is {}, not a surface index or null", values.dump()));
      } else if (IndexValue(values) < 0 || IndexValue(values) >= surface_count) {
        Add(PathText(where),
            fmt::format("is {}, outside the {} semantic surfaces", values.dump(), surface_count));
      }
      return;
    }
    if (!values.is_array()) {
      Add(PathText(where),
          fmt::format("is {} where an array shaped like the boundaries belongs", values.dump()));
      return;
    }
    if (values.size() != boundaries.size()) {
      Add(PathText(where),
          fmt::format("has {} items for {} in the boundaries", values.size(), boundaries.size()));
      return;
    }
    for (size_t i = 0; i < values.size(); ++i) {
      path_.push_back(i);
      CheckValues(where, values[i], boundaries[i], depth - 1, surface_count);
      path_.pop_back();
    }
  }

  const json& doc_;
  std::vector<std::string> violations_;
  size_t violation_count_ = 0;
  int64_t vertex_count_ = 0;
  int64_t template_count_ = 0;
  bool has_extensions_ = false;
  std::vector<size_t> path_;  // indices into the boundaries or values being checked
};

}  // namespace

std::vector<std::string> CheckCityJson(const nlohmann::json& doc) {
  return CityJsonChecker(doc).Run();
}

std::vector<std::string> CheckCityJsonFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {path.string() + ": cannot be read"};
  try {
    return CheckCityJson(json::parse(in));
  } catch (const json::parse_error& e) {
    return {fmt::format("{}: not valid JSON (byte {}): {}", path.string(), e.byte, e.what())};
  }
}

CityJsonShell ReadCityJsonSolid(const nlohmann::json& doc, const std::string& object_id) {
  const auto fail_where = [&](const std::string& what) {
    Fail("CityJSON object \"{}\": {}", object_id, what);
  };
  if (!doc.is_object() || !doc.contains("CityObjects") || !doc["CityObjects"].is_object() ||
      !doc.contains("vertices") || !doc["vertices"].is_array()) {
    Fail("not a CityJSON document (no \"CityObjects\" or \"vertices\")");
  }
  const auto object = doc["CityObjects"].find(object_id);
  if (object == doc["CityObjects"].end()) fail_where("no such City Object");
  const json* solid = nullptr;
  if (object->contains("geometry") && (*object)["geometry"].is_array()) {
    for (const json& g : (*object)["geometry"]) {
      if (g.is_object() && g.value("type", "") == "Solid") {
        solid = &g;
        break;
      }
    }
  }
  if (solid == nullptr || !solid->contains("boundaries") || !(*solid)["boundaries"].is_array() ||
      (*solid)["boundaries"].empty()) {
    fail_where("has no Solid geometry with a shell");
  }
  Eigen::Vector3d scale = Eigen::Vector3d::Ones(), translate = Eigen::Vector3d::Zero();
  if (doc.contains("transform")) {
    const json& t = doc["transform"];
    if (!t.is_object() || !IsNumberArray(t.value("scale", json()), 3) ||
        !IsNumberArray(t.value("translate", json()), 3)) {
      Fail("CityJSON \"transform\" is not a scale and a translate of 3 numbers each");
    }
    for (int i = 0; i < 3; ++i) {
      scale[i] = t["scale"][i].get<double>();
      translate[i] = t["translate"][i].get<double>();
    }
  }
  const json& doc_vertices = doc["vertices"];
  CityJsonShell shell;
  std::unordered_map<int64_t, int> local_of;
  const auto local_index = [&](const json& index) {
    if (!IsIndex(index) || IndexValue(index) < 0 ||
        IndexValue(index) >= static_cast<int64_t>(doc_vertices.size())) {
      fail_where(fmt::format("vertex index {} is not one of the {} vertices", index.dump(),
                             doc_vertices.size()));
    }
    const int64_t i = IndexValue(index);
    const auto [it, inserted] = local_of.emplace(i, static_cast<int>(shell.vertices_crs.size()));
    if (inserted) {
      const json& v = doc_vertices[i];
      if (!IsNumberArray(v, 3)) fail_where(fmt::format("vertex {} is not 3 numbers", i));
      shell.vertices_crs.emplace_back(v[0].get<double>() * scale.x() + translate.x(),
                                      v[1].get<double>() * scale.y() + translate.y(),
                                      v[2].get<double>() * scale.z() + translate.z());
    }
    return it->second;
  };
  const json& outer = (*solid)["boundaries"][0];
  if (!outer.is_array()) fail_where("the outer shell is not an array of surfaces");
  for (size_t s = 0; s < outer.size(); ++s) {
    const json& surface = outer[s];
    if (!surface.is_array() || surface.empty() || !surface[0].is_array()) {
      fail_where(fmt::format("surface {} is not an array of rings", s));
    }
    if (surface.size() > 1) fail_where(fmt::format("surface {} has inner rings", s));
    const json& ring = surface[0];
    if (ring.size() < 3) fail_where(fmt::format("surface {} has fewer than 3 vertices", s));
    const int first = local_index(ring[0]);
    for (size_t k = 1; k + 1 < ring.size(); ++k) {
      shell.triangles.push_back({first, local_index(ring[k]), local_index(ring[k + 1])});
    }
  }
  return shell;
}

}  // namespace geolift::lift
