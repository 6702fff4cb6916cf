// glTF 2.0 writer: JSON glTF (.gltf, its buffer in a .bin file beside it, named in buffers[0].uri)
// or binary glTF (.glb: the same JSON and buffer in one file).
//
// One mesh, one indexed TRIANGLES primitive per label (in label id order). A feature's vertices
// are shared by its triangles (float32 positions, deduplicated per feature); features do not share
// vertices, so that each vertex has one feature id. There is no NORMAL attribute: glTF viewers
// must then shade triangles flat, which is what the model's faces are. POSITION is float32 in the
// local frame; float32 cannot hold CRS coordinates to the millimetre, so the CRS and the origin
// to add go into the root "extras" instead. The local frame is z-up and glTF is y-up: the root
// node carries the standard rotation of -90 degrees about x (quaternion [-sqrt(1/2), 0, 0,
// sqrt(1/2)]), which maps (x, y, z) to (x, z, -y), so viewers show the model upright.
// Picking (EXT_mesh_features): the float32 vertex attribute _FEATURE_ID_0 holds the feature's
// index into extras.features ({feature_id, id, label, label_id} per feature, the ids the CityJSON
// writer uses), and each primitive's EXT_mesh_features names it (featureCount: the features in the
// primitive); float32 is exact up to 2^24 features (glTF has no 32-bit unsigned attributes).
// Materials: one per label, baseColorFactor = the legend colour converted from sRGB to linear (as
// glTF requires), double-sided unless every feature of the label is a closed solid; the label id
// (labels.id) is in the material's and the primitive's extras, the legend in extras.labels.
#include <Eigen/Geometry>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>

#include "core/error.h"
#include "lift/writers/common.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

using nlohmann::json;
using writers_internal::AppendLe;
using writers_internal::LegendEntry;

constexpr uint32_t kGlbMagic = 0x46546C67;   // "glTF"
constexpr uint32_t kChunkJson = 0x4E4F534A;  // "JSON"
constexpr uint32_t kChunkBin = 0x004E4942;   // "BIN\0"
constexpr int kComponentUnsignedShort = 5123;
constexpr int kComponentUnsignedInt = 5125;
constexpr int kComponentFloat = 5126;
constexpr int kTargetArrayBuffer = 34962;
constexpr int kTargetElementArrayBuffer = 34963;
constexpr int kModeTriangles = 4;
constexpr const char* kMeshFeatures = "EXT_mesh_features";

double SrgbToLinear(uint8_t c) {
  const double s = c / 255.0;
  return s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
}

void PadTo4(std::string& bytes, char pad) {
  while (bytes.size() % 4 != 0) bytes.push_back(pad);
}

// A file name as a relative URI reference: everything but RFC 3986's unreserved characters
// percent-encoded.
std::string UriOfFileName(const std::string& name) {
  std::string uri;
  for (unsigned char c : name) {
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') {
      uri.push_back(static_cast<char>(c));
    } else {
      uri += fmt::format("%{:02X}", c);
    }
  }
  return uri;
}

// The triangles of one label, indexed: what one primitive holds.
struct LabelGeometry {
  std::vector<Eigen::Vector3f> positions;
  std::vector<float> feature_index;  // per vertex: the feature's index into extras.features
  std::vector<uint32_t> indices;
  int64_t features = 0;
  bool all_solid = true;
};

LabelGeometry GeometryOfLabel(const LiftedModel& model, const std::string& label) {
  LabelGeometry g;
  std::map<std::array<float, 3>, uint32_t> shared;  // this feature's vertices so far
  for (size_t m = 0; m < model.meshes.size(); ++m) {
    const FeatureMesh& mesh = model.meshes[m];
    if (mesh.label != label || mesh.triangles.empty()) continue;
    ++g.features;
    g.all_solid = g.all_solid && mesh.solid;
    shared.clear();
    for (const auto& tri : mesh.triangles) {
      for (int v : tri) {
        const Eigen::Vector3f p = mesh.vertices[v].cast<float>();
        // + 0.0f turns -0 into +0, so that the two zeros are one vertex.
        const std::array<float, 3> key = {p.x() + 0.0f, p.y() + 0.0f, p.z() + 0.0f};
        const auto [it, added] = shared.emplace(key, static_cast<uint32_t>(g.positions.size()));
        if (added) {
          g.positions.emplace_back(key[0], key[1], key[2]);
          g.feature_index.push_back(static_cast<float>(m));
        }
        g.indices.push_back(it->second);
      }
    }
  }
  return g;
}

// The glTF document being built: its JSON arrays and its one binary buffer.
struct Document {
  std::string bin;
  json accessors = json::array(), buffer_views = json::array();

  int AddView(const std::string& bytes, int target) {
    PadTo4(bin, '\0');  // every view starts 4-byte aligned
    buffer_views.push_back({{"buffer", 0},
                            {"byteOffset", bin.size()},
                            {"byteLength", bytes.size()},
                            {"target", target}});
    bin += bytes;
    return static_cast<int>(buffer_views.size() - 1);
  }
  int AddAccessor(json accessor) {
    accessors.push_back(std::move(accessor));
    return static_cast<int>(accessors.size() - 1);
  }
};

// The primitive of one label, its accessors and views added to `doc`.
json AddPrimitive(Document& doc, const LabelGeometry& g, const LegendEntry& label, int material) {
  std::string positions, feature_index, indices;
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  Eigen::Vector3f hi = -lo;
  for (const Eigen::Vector3f& p : g.positions) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
    for (int i = 0; i < 3; ++i) AppendLe(positions, p[i]);
  }
  for (float f : g.feature_index) AppendLe(feature_index, f);
  const bool short_indices = g.positions.size() <= std::numeric_limits<uint16_t>::max();
  for (uint32_t i : g.indices) {
    if (short_indices) {
      AppendLe(indices, static_cast<uint16_t>(i));
    } else {
      AppendLe(indices, i);
    }
  }
  const int position = doc.AddAccessor({{"bufferView", doc.AddView(positions, kTargetArrayBuffer)},
                                        {"componentType", kComponentFloat},
                                        {"count", g.positions.size()},
                                        {"type", "VEC3"},
                                        {"min", {lo.x(), lo.y(), lo.z()}},
                                        {"max", {hi.x(), hi.y(), hi.z()}}});
  const int feature =
      doc.AddAccessor({{"bufferView", doc.AddView(feature_index, kTargetArrayBuffer)},
                       {"componentType", kComponentFloat},
                       {"count", g.feature_index.size()},
                       {"type", "SCALAR"}});
  const int index = doc.AddAccessor(
      {{"bufferView", doc.AddView(indices, kTargetElementArrayBuffer)},
       {"componentType", short_indices ? kComponentUnsignedShort : kComponentUnsignedInt},
       {"count", g.indices.size()},
       {"type", "SCALAR"}});
  json feature_ids = {{"featureCount", g.features}, {"attribute", 0}, {"label", "feature"}};
  return {{"attributes", {{"POSITION", position}, {"_FEATURE_ID_0", feature}}},
          {"indices", index},
          {"material", material},
          {"mode", kModeTriangles},
          {"extensions", {{kMeshFeatures, {{"featureIds", json::array({feature_ids})}}}}},
          {"extras", {{"label", label.name}, {"label_id", label.id}}}};
}

json Material(const LegendEntry& label, bool all_solid) {
  return {
      {"name", label.name},
      {"pbrMetallicRoughness",
       {{"baseColorFactor",
         {SrgbToLinear(label.rgb[0]), SrgbToLinear(label.rgb[1]), SrgbToLinear(label.rgb[2]), 1.0}},
        {"metallicFactor", 0.0},
        {"roughnessFactor", 1.0}}},
      {"doubleSided", !all_solid},
      {"extras", {{"label_id", label.id}}}};
}

json RootExtras(const LiftedModel& model, const std::vector<LegendEntry>& legend) {
  const std::vector<std::string> ids = writers_internal::FeatureIds(model);
  std::map<std::string, int> label_id;
  json labels = json::array();
  for (const LegendEntry& l : legend) {
    label_id[l.name] = l.id;
    labels.push_back({{"id", l.id}, {"name", l.name}, {"colour", l.rgb}});
  }
  json features = json::array();
  for (size_t m = 0; m < model.meshes.size(); ++m) {
    features.push_back({{"feature_id", model.meshes[m].feature_id},
                        {"id", ids[m]},
                        {"label", model.meshes[m].label},
                        {"label_id", label_id.at(model.meshes[m].label)}});
  }
  return {{"crs", model.crs},
          {"origin", {model.origin.x(), model.origin.y(), model.origin.z()}},
          {"frame",
           "POSITION is in the local frame, metres, z-up: CRS coordinates = POSITION + "
           "origin; the root node rotates z-up to glTF's y-up"},
          {"feature_ids",
           "_FEATURE_ID_0 (EXT_mesh_features) is the index of the vertex's feature in features"},
          {"features", std::move(features)},
          {"labels", std::move(labels)}};
}

// Adds the scene, its node, mesh, materials, accessors, views and buffer to `gltf`.
void AddScene(json& gltf, Document& doc, json primitives, json materials) {
  const double half_sqrt2 = std::sqrt(0.5);
  json scene = json::object();
  scene["nodes"] = json::array({0});
  json root = json::object();  // z-up (local frame) to y-up (glTF): -90 degrees about x
  root["name"] = "geolift";
  root["mesh"] = 0;
  root["rotation"] = json::array({-half_sqrt2, 0.0, 0.0, half_sqrt2});
  json mesh = json::object();
  mesh["name"] = "geolift";
  mesh["primitives"] = std::move(primitives);
  PadTo4(doc.bin, '\0');
  gltf["extensionsUsed"] = json::array({kMeshFeatures});
  gltf["scene"] = 0;
  gltf["scenes"] = json::array({std::move(scene)});
  gltf["nodes"] = json::array({std::move(root)});
  gltf["meshes"] = json::array({std::move(mesh)});
  gltf["materials"] = std::move(materials);
  gltf["accessors"] = std::move(doc.accessors);
  gltf["bufferViews"] = std::move(doc.buffer_views);
  gltf["buffers"] = json::array({{{"byteLength", doc.bin.size()}}});
}

void WriteGlb(const json& gltf, const std::string& bin, const std::filesystem::path& out) {
  std::string json_chunk = gltf.dump();
  PadTo4(json_chunk, ' ');
  const uint64_t total = 12 + 8 + json_chunk.size() + (bin.empty() ? 0 : 8 + bin.size());
  if (total > std::numeric_limits<uint32_t>::max()) {
    Fail("{}: {} bytes exceed the 4 GiB a GLB file can hold", out.string(), total);
  }
  std::string head;
  AppendLe(head, kGlbMagic);
  AppendLe(head, uint32_t{2});
  AppendLe(head, static_cast<uint32_t>(total));
  AppendLe(head, static_cast<uint32_t>(json_chunk.size()));
  AppendLe(head, kChunkJson);

  writers_internal::AtomicFile file(out);
  file.Write(head);
  file.Write(json_chunk);
  if (!bin.empty()) {
    std::string bin_head;
    AppendLe(bin_head, static_cast<uint32_t>(bin.size()));
    AppendLe(bin_head, kChunkBin);
    file.Write(bin_head);
    file.Write(bin);
  }
  file.Commit();
}

void WriteGltfJson(json gltf, const std::string& bin, const std::filesystem::path& out) {
  const std::filesystem::path bin_path = FilesWritten(ModelFormat::kGltfJson, out).at(1);
  writers_internal::AtomicFile file(out);  // first, so that errors name the .gltf
  if (bin.empty()) {
    file.Write(gltf.dump());
    file.Commit();
    return;
  }
  gltf["buffers"][0]["uri"] = UriOfFileName(bin_path.filename().string());
  writers_internal::AtomicFile buffer(bin_path);
  buffer.Write(bin);
  file.Write(gltf.dump());
  buffer.Commit();  // the buffer first: a .gltf never names a missing .bin
  file.Commit();
}

}  // namespace

void WriteGltf(const LiftedModel& model, const std::filesystem::path& out) {
  const ModelFormat format = ModelFormatFor("gltf", out);
  writers_internal::CheckModel(model, out);
  if (model.meshes.size() > (size_t{1} << 24)) {
    Fail("{}: {} features are more than float32 _FEATURE_ID_0 values can tell apart", out.string(),
         model.meshes.size());
  }
  const std::vector<LegendEntry> legend = writers_internal::Legend(model, out);
  json gltf = {{"asset", {{"version", "2.0"}, {"generator", "geolift"}}},
               {"extras", RootExtras(model, legend)}};
  Document doc;
  json primitives = json::array(), materials = json::array();
  for (const LegendEntry& label : legend) {
    const LabelGeometry g = GeometryOfLabel(model, label.name);
    if (g.indices.empty()) continue;
    const int material = static_cast<int>(materials.size());
    materials.push_back(Material(label, g.all_solid));
    primitives.push_back(AddPrimitive(doc, g, label, material));
  }
  if (!primitives.empty()) AddScene(gltf, doc, std::move(primitives), std::move(materials));
  if (format == ModelFormat::kGlb) {
    WriteGlb(gltf, doc.bin, out);
  } else {
    WriteGltfJson(std::move(gltf), doc.bin, out);
  }
}

}  // namespace geolift::lift
