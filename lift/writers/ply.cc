// Binary little-endian PLY writer. The vertices that triangles use (double, local frame) are
// deduplicated exactly across features. Per face: the vertex indices, the label id (labels.id, as
// in the database and labels.npy; the "comment label <id> <name>" lines are the legend), the
// feature id (features.id, int32), the SurfaceKind, and the label
// colour as red/green/blue (which MeshLab and CloudCompare show).
#include <cctype>
#include <iterator>
#include <limits>
#include <unordered_map>

#include "core/error.h"
#include "lift/writers/common.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

// A word for a header line: white space and control characters would end or break the line.
std::string HeaderWord(const std::string& text) {
  std::string word = text.empty() ? std::string("_") : text;
  for (char& c : word) {
    if (std::isspace(static_cast<unsigned char>(c)) || std::iscntrl(static_cast<unsigned char>(c)))
      c = '_';
  }
  return word;
}

}  // namespace

void WritePly(const LiftedModel& model, const std::filesystem::path& out) {
  using writers_internal::AppendLe;
  writers_internal::CheckModel(model, out);
  const std::vector<writers_internal::LegendEntry> legend = writers_internal::Legend(model, out);
  std::unordered_map<std::string, uint8_t> label_id;
  for (const auto& entry : legend) {
    if (entry.id < 0 || entry.id > 255) {
      Fail("{}: label {} has id {}, outside PLY's uchar label", out.string(), entry.name, entry.id);
    }
    label_id[entry.name] = static_cast<uint8_t>(entry.id);
  }

  writers_internal::VertexTable vertices;
  std::vector<std::vector<int>> global(model.meshes.size());
  int64_t face_count = 0;
  for (size_t m = 0; m < model.meshes.size(); ++m) {
    const FeatureMesh& mesh = model.meshes[m];
    if (mesh.feature_id < std::numeric_limits<int32_t>::min() ||
        mesh.feature_id > std::numeric_limits<int32_t>::max()) {
      Fail("{}: feature id {} does not fit PLY's int feature_id", out.string(), mesh.feature_id);
    }
    global[m].assign(mesh.vertices.size(), -1);
    for (const auto& tri : mesh.triangles) {
      for (int v : tri) {
        if (global[m][v] < 0) global[m][v] = vertices.Add(mesh.vertices[v]);
      }
    }
    face_count += static_cast<int64_t>(mesh.triangles.size());
  }

  std::string header =
      "ply\n"
      "format binary_little_endian 1.0\n"
      "comment geolift model: local frame, metres; CRS coordinates = local + origin\n";
  fmt::format_to(std::back_inserter(header), "comment crs {}\ncomment origin {} {} {}\n",
                 model.crs.empty() ? std::string("unknown") : HeaderWord(model.crs),
                 model.origin.x(), model.origin.y(), model.origin.z());
  for (const auto& entry : legend) {
    fmt::format_to(std::back_inserter(header), "comment label {} {}\n", entry.id,
                   HeaderWord(entry.name));
  }
  for (const auto& entry : legend) {
    fmt::format_to(std::back_inserter(header), "comment label_colour {} {} {} {}\n", entry.id,
                   entry.rgb[0], entry.rgb[1], entry.rgb[2]);
  }
  for (int k = 0; k <= static_cast<int>(SurfaceKind::kTread); ++k) {
    fmt::format_to(std::back_inserter(header), "comment kind {} {}\n", k,
                   SurfaceKindName(static_cast<SurfaceKind>(k)));
  }
  fmt::format_to(std::back_inserter(header),
                 "element vertex {}\n"
                 "property double x\nproperty double y\nproperty double z\n"
                 "element face {}\n"
                 "property list uchar int vertex_indices\n"
                 "property uchar label\n"
                 "property int feature_id\n"
                 "property uchar kind\n"
                 "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                 "end_header\n",
                 vertices.vertices().size(), face_count);

  writers_internal::AtomicFile file(out);
  file.Write(header);
  std::string body;
  const auto flush_if_large = [&] {
    if (body.size() > (1 << 20)) {
      file.Write(body);
      body.clear();
    }
  };
  for (const Eigen::Vector3d& v : vertices.vertices()) {
    AppendLe(body, v.x());
    AppendLe(body, v.y());
    AppendLe(body, v.z());
    flush_if_large();
  }
  for (size_t m = 0; m < model.meshes.size(); ++m) {
    const FeatureMesh& mesh = model.meshes[m];
    const uint8_t label = label_id.at(mesh.label);
    std::array<uint8_t, 3> rgb{};
    for (const auto& entry : legend) {
      if (entry.id == label) rgb = entry.rgb;
    }
    for (size_t t = 0; t < mesh.triangles.size(); ++t) {
      AppendLe(body, uint8_t{3});
      for (int v : mesh.triangles[t]) AppendLe(body, static_cast<int32_t>(global[m][v]));
      AppendLe(body, label);
      AppendLe(body, static_cast<int32_t>(mesh.feature_id));
      AppendLe(body, static_cast<uint8_t>(mesh.kinds[t]));
      for (uint8_t c : rgb) AppendLe(body, c);
      flush_if_large();
    }
  }
  file.Write(body);
  file.Commit();
}

}  // namespace geolift::lift
