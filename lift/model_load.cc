// LoadModel: the stored meshes, filtered by label, layer and box, with the project's labels.
#include <fmt/format.h>

#include <cmath>
#include <map>

#include "core/error.h"
#include "lift/lift_db.h"
#include "sql/project.h"
#include "sql/project_crs.h"
#include "sql/wkb.h"

namespace geolift::lift {
namespace {

// "{1,2,3}": a PostgreSQL array literal of integers (never of user text).
std::string IntArray(const std::vector<int64_t>& ids) {
  std::string out = "{";
  for (size_t i = 0; i < ids.size(); ++i) out += (i ? "," : "") + std::to_string(ids[i]);
  return out + "}";
}

std::string NameList(const std::map<std::string, std::vector<int64_t>>& ids) {
  std::string out;
  for (const auto& [name, unused] : ids) out += (out.empty() ? "" : ", ") + name;
  return out.empty() ? "none" : out;
}

// The ids of the named rows (a name may stand for several: a layer ingested from two files);
// `flag` names the option in the error for a name the project does not have.
std::vector<int64_t> IdsOfNames(const std::map<std::string, std::vector<int64_t>>& ids,
                                const std::vector<std::string>& names, const char* flag) {
  std::vector<int64_t> out;
  for (const std::string& name : names) {
    const auto it = ids.find(name);
    if (it == ids.end()) {
      FailUsage("{} '{}': the project has no such name (it has: {})", flag, name, NameList(ids));
    }
    out.insert(out.end(), it->second.begin(), it->second.end());
  }
  return out;
}

std::vector<LabelInfo> ProjectLabels(sql::Connection& conn) {
  sql::Result r = conn.Exec("SELECT id, name, color_r, color_g, color_b FROM labels ORDER BY id");
  std::vector<LabelInfo> labels;
  for (int i = 0; i < r.Rows(); ++i) {
    labels.push_back({static_cast<int>(r.Int(i, 0)),
                      std::string(r.Text(i, 1)),
                      {static_cast<uint8_t>(r.Int(i, 2)), static_cast<uint8_t>(r.Int(i, 3)),
                       static_cast<uint8_t>(r.Int(i, 4))}});
  }
  return labels;
}

std::map<std::string, std::vector<int64_t>> LayerIds(sql::Connection& conn) {
  sql::Result r = conn.Exec("SELECT id, name FROM layers ORDER BY id");
  std::map<std::string, std::vector<int64_t>> ids;
  for (int i = 0; i < r.Rows(); ++i) ids[std::string(r.Text(i, 1))].push_back(r.Int(i, 0));
  return ids;
}

FeatureMesh MeshOfRow(const sql::Result& r, int i, const Eigen::Vector3d& origin) {
  FeatureMesh m;
  m.feature_id = r.Int(i, 0);
  m.source_id = std::string(r.Text(i, 1));
  m.layer = std::string(r.Text(i, 2));
  m.label = std::string(r.Text(i, 3));
  m.rule = std::string(r.Text(i, 4));
  m.height_source = std::string(r.Text(i, 5));
  m.height_points = r.OptInt(i, 6);
  if (auto v = r.OptDouble(i, 7)) m.roof_height_m = *v - origin.z();
  if (auto v = r.OptDouble(i, 8)) m.base_height_m = *v - origin.z();
  m.solid = r.Bool(i, 9);
  const std::vector<uint8_t> kinds = sql::BytesFromByteaText(r.Text(i, 10));
  const std::vector<uint8_t> wkb = sql::BytesFromByteaText(r.Text(i, 11));
  sql::WkbMesh mesh = sql::MeshFromWkb(wkb.data(), wkb.size(), origin, true,
                                       fmt::format("the mesh of feature {}", m.feature_id));
  m.vertices = std::move(mesh.vertices);
  m.triangles = std::move(mesh.triangles);
  if (kinds.size() != m.triangles.size()) {
    Fail("database: mesh of feature {} has {} kinds for {} triangles", m.feature_id, kinds.size(),
         m.triangles.size());
  }
  for (uint8_t k : kinds) m.kinds.push_back(static_cast<SurfaceKind>(k));
  m.attributes = nlohmann::json::parse(r.Text(i, 12));
  m.elevated = r.Bool(i, 13);
  return m;
}

}  // namespace

void ModelFilter::Check() const {
  if (!bbox_crs) return;
  const auto& b = *bbox_crs;
  for (double v : b) {
    if (!std::isfinite(v)) FailUsage("--bbox: {} is not a finite number", v);
  }
  if (!(b[0] < b[2]) || !(b[1] < b[3])) {
    FailUsage("--bbox {},{},{},{}: give MINX,MINY,MAXX,MAXY with MINX < MAXX and MINY < MAXY", b[0],
              b[1], b[2], b[3]);
  }
}

LiftedModel LoadModel(sql::Connection& conn, const ModelFilter& filter) {
  filter.Check();
  const auto project = sql::LoadProject(conn);
  if (!project) Fail("the project has no CRS yet; ingest a map first");
  LiftedModel model;
  model.crs = project->crs;
  model.srid = project->srid;
  // The heights' CRS: a compound one recorded by a point cloud (CityJSON names it).
  if (const std::optional<std::string> crs_3d = sql::LoadProjectCrs3d(conn)) {
    if (crs_3d->rfind("EPSG:", 0) == 0) model.srid = std::stoi(crs_3d->substr(5));
  }
  model.origin = project->origin.value_or(Eigen::Vector3d::Zero());
  model.labels = ProjectLabels(conn);
  std::map<std::string, std::vector<int64_t>> label_ids;
  for (const LabelInfo& l : model.labels) label_ids[l.name].push_back(l.id);
  const std::vector<int64_t> labels = IdsOfNames(label_ids, filter.labels, "--label");
  const std::vector<int64_t> layers = IdsOfNames(LayerIds(conn), filter.layers, "--layer");
  const std::vector<double> box =
      filter.bbox_crs ? std::vector<double>(filter.bbox_crs->begin(), filter.bbox_crs->end())
                      : std::vector<double>{};
  sql::Result r = conn.Query(
      "SELECT m.feature_id, f.source_id, l.name, lb.name, m.rule, m.height_source, "
      "m.height_points, m.roof_height_m, m.base_height_m, m.solid, m.triangle_kinds, "
      "ST_AsBinary(m.geom, 'NDR'), f.attributes::text, m.elevated "
      "FROM meshes m JOIN features f ON f.id = m.feature_id JOIN layers l ON l.id = f.layer_id "
      "JOIN labels lb ON lb.id = m.label_id "
      "WHERE (cardinality($1::int[]) = 0 OR m.label_id = ANY($1::int[])) "
      "AND (cardinality($2::int[]) = 0 OR f.layer_id = ANY($2::int[])) "
      "AND (cardinality($3::float8[]) = 0 OR ST_Intersects(f.geom, "
      "ST_MakeEnvelope(($3::float8[])[1], ($3::float8[])[2], ($3::float8[])[3], "
      "($3::float8[])[4], $4::int))) "
      "ORDER BY m.feature_id",
      IntArray(labels), IntArray(layers), box, model.srid);
  for (int i = 0; i < r.Rows(); ++i) model.meshes.push_back(MeshOfRow(r, i, model.origin));
  return model;
}

}  // namespace geolift::lift
