// CityJSON 2.0 writer (https://www.cityjson.org/specs/2.0.0/).
//
// City Object type by label:
//   building -> Building         pavement -> Road         plants -> PlantCover
//   water    -> WaterBody        unknown and any other label -> LandUse (attribute "label" tells)
// Geometry: a solid mesh becomes an LoD1 "Solid" (one shell, one triangle per surface) when the
// type allows Solid (Building, WaterBody); every other mesh, and a solid of a type that does not
// allow it, becomes an LoD1 "MultiSurface" holding all its triangles, walls included.
// Semantic surfaces by SurfaceKind (kinds without a type get null; a geometry where every value
// would be null gets no "semantics"):
//   Building:   kRoof -> RoofSurface, kWall and kRiser -> WallSurface, kFloor -> GroundSurface,
//               kTread -> OuterFloorSurface, kGround -> null
//   Road:       kGround and kTread -> TrafficArea; kWall, kRiser (a vertical closure between
//               two heights) and the rest -> null
//   WaterBody:  kGround -> WaterSurface, kFloor -> WaterGroundSurface, kWall (closing the water
//               against a neighbour's height) -> WaterClosureSurface, the rest -> null
//   PlantCover, LandUse: CityJSON 2.0 defines no semantic surfaces for them: none.
// Attributes: geolift's own (label, feature_id, layer, source_id, rule, height_source,
// height_points, roof_height_m, base_height_m, and measuredHeight = roof - base for buildings)
// and the feature's source attributes without their nulls; a source attribute whose name
// geolift uses is kept as "source_<name>".
#include <cmath>
#include <limits>
#include <optional>
#include <unordered_map>

#include "core/error.h"
#include "lift/writers/common.h"
#include "lift/writers/validate.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

using nlohmann::json;
using writers_internal::AtomicFile;

constexpr double kScaleM = 0.001;  // the vertex grid

using GridPoint = std::array<int64_t, 3>;  // a vertex in units of kScaleM from translate

struct GridHash {
  size_t operator()(const GridPoint& p) const {
    uint64_t h = 1469598103934665603ULL;
    for (int64_t c : p) h = (h ^ static_cast<uint64_t>(c)) * 1099511628211ULL;
    return static_cast<size_t>(h);
  }
};

std::string CityObjectType(const FeatureMesh& mesh) {
  // Surfaces lifted above the ground sheet (decks of bridges and overpasses) are bridges, whatever
  // their label says they carry.
  if (mesh.elevated && !mesh.solid) return "Bridge";
  const std::string& label = mesh.label;
  if (label == "building") return "Building";
  if (label == "pavement") return "Road";
  if (label == "plants") return "PlantCover";
  if (label == "water") return "WaterBody";
  return "LandUse";
}

bool AllowsSolid(const std::string& type) { return type == "Building" || type == "WaterBody"; }

const char* SemanticType(const std::string& type, SurfaceKind kind) {
  if (type == "Building") {
    switch (kind) {
      case SurfaceKind::kRoof:
        return "RoofSurface";
      case SurfaceKind::kWall:
      case SurfaceKind::kRiser:
        return "WallSurface";
      case SurfaceKind::kFloor:
        return "GroundSurface";
      case SurfaceKind::kTread:
        return "OuterFloorSurface";
      case SurfaceKind::kGround:
        return nullptr;
    }
  } else if (type == "Road") {
    if (kind == SurfaceKind::kGround || kind == SurfaceKind::kTread) return "TrafficArea";
  } else if (type == "WaterBody") {
    if (kind == SurfaceKind::kGround) return "WaterSurface";
    if (kind == SurfaceKind::kFloor) return "WaterGroundSurface";
    if (kind == SurfaceKind::kWall) return "WaterClosureSurface";
  }
  return nullptr;
}

// True when the three grid points are distinct and not collinear.
bool HasArea(const GridPoint& a, const GridPoint& b, const GridPoint& c) {
  if (a == b || b == c || a == c) return false;
  // Exact: the coordinates are below 2^50, so the products need more than 64 bits.
  __extension__ using Wide = __int128;
  const Wide ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2];
  const Wide vx = c[0] - a[0], vy = c[1] - a[1], vz = c[2] - a[2];
  return uy * vz - uz * vy != 0 || uz * vx - ux * vz != 0 || ux * vy - uy * vx != 0;
}

std::optional<int> EpsgOf(const std::string& crs) {
  if (crs.rfind("EPSG:", 0) != 0) return std::nullopt;
  try {
    size_t used = 0;
    const int code = std::stoi(crs.substr(5), &used);
    if (used == crs.size() - 5 && code > 0) return code;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

// The CRS of the file's coordinates, heights included: the model's srid (the compound CRS the
// heights are in when the project recorded one: EPSG:7415 for heights in NAP over EPSG:28992).
std::optional<int> EpsgCode(const LiftedModel& model) {
  if (model.srid > 0) return model.srid;
  return EpsgOf(model.crs);
}

json Attributes(const FeatureMesh& mesh) {
  json attributes = json::object();
  attributes["label"] = mesh.label;
  attributes["feature_id"] = mesh.feature_id;
  attributes["layer"] = mesh.layer;
  attributes["source_id"] = mesh.source_id;
  if (!mesh.rule.empty()) attributes["rule"] = mesh.rule;
  if (!mesh.height_source.empty()) attributes["height_source"] = mesh.height_source;
  if (mesh.height_points) attributes["height_points"] = *mesh.height_points;
  const auto finite = [](const std::optional<double>& v) { return v && std::isfinite(*v); };
  if (finite(mesh.roof_height_m)) attributes["roof_height_m"] = *mesh.roof_height_m;
  if (finite(mesh.base_height_m)) attributes["base_height_m"] = *mesh.base_height_m;
  if (mesh.label == "building" && finite(mesh.roof_height_m) && finite(mesh.base_height_m)) {
    attributes["measuredHeight"] = *mesh.roof_height_m - *mesh.base_height_m;
  }
  if (mesh.attributes.is_object()) {
    for (const auto& [name, value] : mesh.attributes.items()) {
      if (value.is_null()) continue;
      std::string key = name;
      while (attributes.contains(key)) key = "source_" + key;
      attributes[key] = value;
    }
  } else if (!mesh.attributes.is_null()) {
    attributes["source_attributes"] = mesh.attributes;
  }
  return attributes;
}

class CityJsonWriter {
 public:
  CityJsonWriter(const LiftedModel& model, const std::filesystem::path& out)
      : model_(model), out_(out) {}

  CityJsonReport Write() {
    writers_internal::CheckModel(model_, out_);
    FindGrid();
    const std::vector<std::string> ids = writers_internal::FeatureIds(model_);
    AtomicFile file(out_);
    file.Write(HeaderJson());
    file.Write(",\n\"CityObjects\":{");
    for (size_t m = 0; m < model_.meshes.size(); ++m) {
      file.Write(m == 0 ? "\n" : ",\n");
      file.Write(json(ids[m]).dump());
      file.Write(":");
      file.Write(ObjectJson(model_.meshes[m], ids[m]).dump());
    }
    file.Write("\n},\n\"vertices\":[");
    std::string chunk;
    for (size_t i = 0; i < grid_vertices_.size(); ++i) {
      const GridPoint& p = grid_vertices_[i];
      chunk += fmt::format("{}\n[{},{},{}]", i == 0 ? "" : ",", p[0], p[1], p[2]);
      if (chunk.size() > (1 << 20)) {
        file.Write(chunk);
        chunk.clear();
      }
    }
    chunk += "\n]}\n";
    file.Write(chunk);
    file.Commit();
    report_.vertices = static_cast<int64_t>(grid_vertices_.size());
    return report_;
  }

 private:
  // translate: the minimum corner of the vertices that triangles use; the extent: the box of the
  // grid points that the written (non-degenerate) triangles use.
  void FindGrid() {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    min_local_ = Eigen::Vector3d::Constant(kInf);
    Eigen::Vector3d max_local = Eigen::Vector3d::Constant(-kInf);
    for (const FeatureMesh& mesh : model_.meshes) {
      for (const auto& tri : mesh.triangles) {
        for (int index : tri) {
          min_local_ = min_local_.cwiseMin(mesh.vertices[index]);
          max_local = max_local.cwiseMax(mesh.vertices[index]);
        }
      }
    }
    if (!min_local_.allFinite()) {
      min_local_.setZero();
      max_local.setZero();
    }
    // 2^50 mm: beyond any map, and within exact reach of HasArea's arithmetic.
    if ((max_local - min_local_).maxCoeff() / kScaleM > std::ldexp(1.0, 50)) {
      Fail("{}: the model spans {} m, too far for a {} m vertex grid", out_.string(),
           (max_local - min_local_).maxCoeff(), kScaleM);
    }
    for (const FeatureMesh& mesh : model_.meshes) {
      for (const auto& tri : mesh.triangles) {
        const std::array<GridPoint, 3> corners = {Quantise(mesh.vertices[tri[0]]),
                                                  Quantise(mesh.vertices[tri[1]]),
                                                  Quantise(mesh.vertices[tri[2]])};
        if (!HasArea(corners[0], corners[1], corners[2])) continue;
        for (const GridPoint& p : corners) {
          if (!extent_) extent_ = std::array<GridPoint, 2>{p, p};
          for (int i = 0; i < 3; ++i) {
            (*extent_)[0][i] = std::min((*extent_)[0][i], p[i]);
            (*extent_)[1][i] = std::max((*extent_)[1][i], p[i]);
          }
        }
      }
    }
  }

  GridPoint Quantise(const Eigen::Vector3d& local) const {
    GridPoint p;
    for (int i = 0; i < 3; ++i) p[i] = std::llround((local[i] - min_local_[i]) / kScaleM);
    return p;
  }

  int VertexIndex(const GridPoint& p) {
    const auto [it, inserted] = grid_index_.emplace(p, static_cast<int>(grid_vertices_.size()));
    if (inserted) grid_vertices_.push_back(p);
    return it->second;
  }

  json ObjectJson(const FeatureMesh& mesh, const std::string& id) {
    const std::string type = CityObjectType(mesh);
    const bool as_solid = mesh.solid && AllowsSolid(type);
    ++report_.objects_by_type[type];

    std::vector<GridPoint> grid(mesh.vertices.size());
    for (size_t v = 0; v < mesh.vertices.size(); ++v) grid[v] = Quantise(mesh.vertices[v]);

    json surfaces = json::array();  // the boundaries' surfaces, one triangle ring each
    json values = json::array();
    json semantic_surfaces = json::array();
    std::unordered_map<std::string, int> semantic_index;
    bool any_semantics = false;
    // The written shell in its own numbering, for the closure check of solids.
    std::vector<Eigen::Vector3d> shell_vertices;
    std::vector<std::array<int, 3>> shell_triangles;
    std::unordered_map<int, int> shell_index;
    for (size_t t = 0; t < mesh.triangles.size(); ++t) {
      const auto& tri = mesh.triangles[t];
      if (!HasArea(grid[tri[0]], grid[tri[1]], grid[tri[2]])) {
        ++report_.dropped_degenerate_triangles;
        continue;
      }
      std::array<int, 3> ring;
      std::array<int, 3> shell_tri;
      for (int k = 0; k < 3; ++k) {
        ring[k] = VertexIndex(grid[tri[k]]);
        const auto [it, inserted] =
            shell_index.emplace(ring[k], static_cast<int>(shell_vertices.size()));
        if (inserted) {
          const GridPoint& p = grid[tri[k]];
          shell_vertices.emplace_back(p[0] * kScaleM, p[1] * kScaleM, p[2] * kScaleM);
        }
        shell_tri[k] = it->second;
      }
      shell_triangles.push_back(shell_tri);
      surfaces.push_back(json::array({json(ring)}));
      ++report_.triangles;
      const char* semantic = SemanticType(type, mesh.kinds[t]);
      if (semantic == nullptr) {
        values.push_back(nullptr);
        continue;
      }
      any_semantics = true;
      const auto [it, inserted] =
          semantic_index.emplace(semantic, static_cast<int>(semantic_surfaces.size()));
      if (inserted) {
        json surface = json::object();
        surface["type"] = semantic;
        semantic_surfaces.push_back(std::move(surface));
      }
      values.push_back(it->second);
    }

    json object = {{"type", type}, {"attributes", Attributes(mesh)}, {"geometry", json::array()}};
    if (surfaces.empty()) return object;
    json geometry = {{"lod", "1"}};
    if (as_solid) {
      geometry["type"] = "Solid";
      geometry["boundaries"] = json::array({std::move(surfaces)});
      if (any_semantics) {
        geometry["semantics"] = {{"surfaces", std::move(semantic_surfaces)},
                                 {"values", json::array({std::move(values)})}};
      }
    } else {
      geometry["type"] = "MultiSurface";
      geometry["boundaries"] = std::move(surfaces);
      if (any_semantics) {
        geometry["semantics"] = {{"surfaces", std::move(semantic_surfaces)},
                                 {"values", std::move(values)}};
      }
    }
    object["geometry"].push_back(std::move(geometry));
    if (mesh.solid) {
      const ShellCheck check = CheckShell(shell_vertices, shell_triangles);
      if (!check.closed || !check.oriented) report_.broken_solids.push_back(id);
    }
    return object;
  }

  std::string HeaderJson() const {
    const Eigen::Vector3d translate = model_.origin + min_local_;
    json metadata = json::object();
    if (const std::optional<int> epsg = EpsgCode(model_)) {
      metadata["referenceSystem"] = fmt::format("https://www.opengis.net/def/crs/EPSG/0/{}", *epsg);
    }
    if (extent_) {
      json extent = json::array();
      for (const GridPoint& corner : *extent_) {
        for (int i = 0; i < 3; ++i) extent.push_back(translate[i] + corner[i] * kScaleM);
      }
      metadata["geographicalExtent"] = std::move(extent);
    }
    const json transform = {{"scale", {kScaleM, kScaleM, kScaleM}},
                            {"translate", {translate.x(), translate.y(), translate.z()}}};
    return fmt::format(
        "{{\"type\":\"CityJSON\",\"version\":\"2.0\",\n\"transform\":{},\n"
        "\"metadata\":{}",
        transform.dump(), metadata.dump());
  }

  const LiftedModel& model_;
  const std::filesystem::path& out_;
  CityJsonReport report_;
  Eigen::Vector3d min_local_ = Eigen::Vector3d::Zero();
  std::unordered_map<GridPoint, int, GridHash> grid_index_;
  std::vector<GridPoint> grid_vertices_;
  std::optional<std::array<GridPoint, 2>> extent_;  // min and max corner; none without triangles
};

}  // namespace

CityJsonReport WriteCityJson(const LiftedModel& model, const std::filesystem::path& out) {
  return CityJsonWriter(model, out).Write();
}

}  // namespace geolift::lift
