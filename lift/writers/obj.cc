// Wavefront OBJ + MTL writer. Coordinates stay in the local frame (viewers read OBJ into floats,
// which cannot hold 447000.123 to the millimetre); the "# origin" comment gives the CRS and the
// origin to add. Vertices are deduplicated exactly across features and written before the faces
// of the feature that first uses them; indices are 1-based and global. Materials are named by
// label; "# label <id> <name>" comments in both files give each label's database id.
#include <cctype>
#include <iterator>

#include "core/error.h"
#include "lift/writers/common.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

using writers_internal::AtomicFile;

// OBJ names end at white space: replace it (and control characters) with '_'.
std::string ObjName(const std::string& name) {
  std::string out = name.empty() ? std::string("_") : name;
  for (char& c : out) {
    if (std::isspace(static_cast<unsigned char>(c)) || std::iscntrl(static_cast<unsigned char>(c)))
      c = '_';
  }
  return out;
}

std::filesystem::path MtlPath(const std::filesystem::path& obj) {
  std::filesystem::path mtl = obj;
  mtl.replace_extension(".mtl");
  return mtl;
}

}  // namespace

void WriteObj(const LiftedModel& model, const std::filesystem::path& out) {
  writers_internal::CheckModel(model, out);
  const std::filesystem::path mtl_path = MtlPath(out);
  if (mtl_path == out) Fail("{}: an OBJ file cannot be named .mtl", out.string());
  const std::vector<std::string> ids = writers_internal::FeatureIds(model);

  AtomicFile obj(out);  // first, so that an unwritable place is reported under the OBJ's name
  AtomicFile mtl(mtl_path);
  const std::vector<writers_internal::LegendEntry> legend = writers_internal::Legend(model, out);
  std::string legend_text = "# labels: id (labels.id, as in the database) and name\n";
  for (const auto& entry : legend) {
    fmt::format_to(std::back_inserter(legend_text), "# label {} {}\n", entry.id,
                   ObjName(entry.name));
  }
  std::string text = "# geolift materials: one per label (Kd = the legend colour)\n" + legend_text;
  for (const auto& entry : legend) {
    fmt::format_to(
        std::back_inserter(text), "\nnewmtl {}\nKa 0 0 0\nKd {} {} {}\nKs 0 0 0\nd 1\nillum 1\n",
        ObjName(entry.name), entry.rgb[0] / 255.0, entry.rgb[1] / 255.0, entry.rgb[2] / 255.0);
  }
  mtl.Write(text);

  text = fmt::format(
      "# geolift model: local frame, metres; CRS coordinates = local + origin\n"
      "# origin {} {} {} {}\n"
      "{}"
      "mtllib {}\n",
      model.crs.empty() ? std::string("unknown") : ObjName(model.crs), model.origin.x(),
      model.origin.y(), model.origin.z(), legend_text, mtl_path.filename().string());
  writers_internal::VertexTable vertices;
  std::vector<int> index;  // a mesh's vertex -> the global vertex
  for (size_t m = 0; m < model.meshes.size(); ++m) {
    const FeatureMesh& mesh = model.meshes[m];
    fmt::format_to(std::back_inserter(text), "o {}\nusemtl {}\n", ObjName(ids[m]),
                   ObjName(mesh.label));
    index.assign(mesh.vertices.size(), -1);
    for (const auto& tri : mesh.triangles) {
      for (int v : tri) {
        if (index[v] >= 0) continue;
        const size_t before = vertices.vertices().size();
        index[v] = vertices.Add(mesh.vertices[v]);
        if (vertices.vertices().size() > before) {
          const Eigen::Vector3d& p = vertices.vertices().back();
          fmt::format_to(std::back_inserter(text), "v {} {} {}\n", p.x(), p.y(), p.z());
        }
      }
    }
    for (const auto& tri : mesh.triangles) {
      fmt::format_to(std::back_inserter(text), "f {} {} {}\n", index[tri[0]] + 1, index[tri[1]] + 1,
                     index[tri[2]] + 1);
    }
    if (text.size() > (1 << 20)) {
      obj.Write(text);
      text.clear();
    }
  }
  obj.Write(text);
  mtl.Commit();  // the materials first: an OBJ never names a missing .mtl
  obj.Commit();
}

}  // namespace geolift::lift
