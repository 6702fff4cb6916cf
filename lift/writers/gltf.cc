// glTF 2.0 binary (.glb) writer.
//
// One mesh, one primitive per label (non-indexed TRIANGLES: every triangle has its own three
// vertices, so the NORMAL of each is the face normal: flat shading). POSITION is float32 in the
// local frame; float32 cannot hold CRS coordinates to the millimetre, so the CRS and the origin
// to add go into the root "extras" instead. The local frame is z-up and glTF is y-up: the root
// node carries the standard rotation of -90 degrees about x (quaternion [-sqrt(1/2), 0, 0,
// sqrt(1/2)]), which maps (x, y, z) to (x, z, -y), so viewers show the model upright.
// Picking: the float32 vertex attribute "_FEATURE_ID" holds the feature's index into
// extras.features ({feature_id, id, label} per feature, the ids the CityJSON writer uses); float32
// is exact up to 2^24 features (glTF forbids unsigned int for application-specific attributes).
// Materials: one per label, baseColorFactor = the legend colour converted from sRGB to linear (as
// glTF requires), double-sided unless every feature of the label is a closed solid.
#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "lift/writers/common.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

using nlohmann::json;
using writers_internal::AppendLe;

constexpr uint32_t kGlbMagic = 0x46546C67;   // "glTF"
constexpr uint32_t kChunkJson = 0x4E4F534A;  // "JSON"
constexpr uint32_t kChunkBin = 0x004E4942;   // "BIN\0"
constexpr int kComponentFloat = 5126;
constexpr int kTargetArrayBuffer = 34962;
constexpr int kModeTriangles = 4;

double SrgbToLinear(uint8_t c) {
  const double s = c / 255.0;
  return s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
}

void PadTo4(std::string& bytes, char pad) {
  while (bytes.size() % 4 != 0) bytes.push_back(pad);
}

}  // namespace

void WriteGltf(const LiftedModel& model, const std::filesystem::path& out) {
  writers_internal::CheckModel(model, out);
  if (model.meshes.size() > (size_t{1} << 24)) {
    Fail("{}: {} features are more than float32 _FEATURE_ID values can tell apart", out.string(),
         model.meshes.size());
  }
  const std::vector<std::string> ids = writers_internal::FeatureIds(model);
  const std::vector<std::string> labels = writers_internal::LabelsInOrder(model);

  json features = json::array();
  for (size_t m = 0; m < model.meshes.size(); ++m) {
    features.push_back({{"feature_id", model.meshes[m].feature_id},
                        {"id", ids[m]},
                        {"label", model.meshes[m].label}});
  }
  json extras = {{"crs", model.crs},
                 {"origin", {model.origin.x(), model.origin.y(), model.origin.z()}},
                 {"frame",
                  "POSITION is in the local frame, metres, z-up: CRS coordinates = POSITION + "
                  "origin; the root node rotates z-up to glTF's y-up"},
                 {"features", std::move(features)}};
  json doc = {{"asset", {{"version", "2.0"}, {"generator", "geolift"}}},
              {"extras", std::move(extras)}};

  std::string bin;
  json primitives = json::array(), materials = json::array(), accessors = json::array(),
       buffer_views = json::array();
  const auto add_view = [&](const std::string& bytes) {
    buffer_views.push_back({{"buffer", 0},
                            {"byteOffset", bin.size()},
                            {"byteLength", bytes.size()},
                            {"target", kTargetArrayBuffer}});
    bin += bytes;  // every attribute is 4-byte aligned, so the next view is too
    return static_cast<int>(buffer_views.size() - 1);
  };
  for (const std::string& label : labels) {
    size_t label_triangles = 0;
    for (const FeatureMesh& mesh : model.meshes) {
      if (mesh.label == label) label_triangles += mesh.triangles.size();
    }
    std::string positions, normals, feature_index;
    positions.reserve(label_triangles * 3 * 12);
    normals.reserve(label_triangles * 3 * 12);
    feature_index.reserve(label_triangles * 3 * 4);
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
    Eigen::Vector3f hi = -lo;
    int64_t vertex_count = 0;
    bool all_solid = true;
    for (size_t m = 0; m < model.meshes.size(); ++m) {
      const FeatureMesh& mesh = model.meshes[m];
      if (mesh.label != label || mesh.triangles.empty()) continue;
      all_solid = all_solid && mesh.solid;
      const float index = static_cast<float>(m);
      for (const auto& tri : mesh.triangles) {
        const Eigen::Vector3d& a = mesh.vertices[tri[0]];
        Eigen::Vector3d n = (mesh.vertices[tri[1]] - a).cross(mesh.vertices[tri[2]] - a);
        const double length = n.norm();
        // A zero-area triangle has no normal; any unit vector keeps the file valid.
        n = length > 0 && std::isfinite(length) ? Eigen::Vector3d(n / length)
                                                : Eigen::Vector3d::UnitZ();
        const Eigen::Vector3f nf = n.cast<float>().normalized();
        for (int v : tri) {
          const Eigen::Vector3f p = mesh.vertices[v].cast<float>();
          lo = lo.cwiseMin(p);
          hi = hi.cwiseMax(p);
          for (int i = 0; i < 3; ++i) {
            AppendLe(positions, p[i]);
            AppendLe(normals, nf[i]);
          }
          AppendLe(feature_index, index);
          ++vertex_count;
        }
      }
    }
    if (vertex_count == 0) continue;
    const int material = static_cast<int>(materials.size());
    const std::array<uint8_t, 3> rgb = LabelColour(label);
    materials.push_back(
        {{"name", label},
         {"pbrMetallicRoughness",
          {{"baseColorFactor",
            {SrgbToLinear(rgb[0]), SrgbToLinear(rgb[1]), SrgbToLinear(rgb[2]), 1.0}},
           {"metallicFactor", 0.0},
           {"roughnessFactor", 1.0}}},
         {"doubleSided", !all_solid}});
    const int position_view = add_view(positions);
    const int normal_view = add_view(normals);
    const int feature_view = add_view(feature_index);
    const int first_accessor = static_cast<int>(accessors.size());
    accessors.push_back({{"bufferView", position_view},
                         {"componentType", kComponentFloat},
                         {"count", vertex_count},
                         {"type", "VEC3"},
                         {"min", {lo.x(), lo.y(), lo.z()}},
                         {"max", {hi.x(), hi.y(), hi.z()}}});
    accessors.push_back({{"bufferView", normal_view},
                         {"componentType", kComponentFloat},
                         {"count", vertex_count},
                         {"type", "VEC3"}});
    accessors.push_back({{"bufferView", feature_view},
                         {"componentType", kComponentFloat},
                         {"count", vertex_count},
                         {"type", "SCALAR"}});
    primitives.push_back({{"attributes",
                           {{"POSITION", first_accessor},
                            {"NORMAL", first_accessor + 1},
                            {"_FEATURE_ID", first_accessor + 2}}},
                          {"material", material},
                          {"mode", kModeTriangles},
                          {"extras", {{"label", label}}}});
  }
  if (!primitives.empty()) {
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
    json buffer = json::object();
    buffer["byteLength"] = bin.size();
    doc["scene"] = 0;
    doc["scenes"] = json::array({std::move(scene)});
    doc["nodes"] = json::array({std::move(root)});
    doc["meshes"] = json::array({std::move(mesh)});
    doc["materials"] = std::move(materials);
    doc["accessors"] = std::move(accessors);
    doc["bufferViews"] = std::move(buffer_views);
    doc["buffers"] = json::array({std::move(buffer)});
  }

  std::string json_chunk = doc.dump();
  PadTo4(json_chunk, ' ');
  PadTo4(bin, '\0');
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

}  // namespace geolift::lift
