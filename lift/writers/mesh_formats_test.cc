// OBJ, PLY and glTF exports, re-parsed here; and the atomic writes of every writer.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

#include "core/error.h"
#include "lift/writers/common.h"
#include "lift/writers/test_models.h"
#include "lift/writers/validate.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

// The distinct local-frame vertices the model's triangles use.
size_t DistinctUsedVertices(const LiftedModel& model) {
  std::set<std::array<double, 3>> distinct;
  for (const FeatureMesh& mesh : model.meshes) {
    for (const auto& tri : mesh.triangles) {
      for (int v : tri) {
        const Eigen::Vector3d& p = mesh.vertices[v];
        distinct.insert({p.x(), p.y(), p.z()});
      }
    }
  }
  return distinct.size();
}

size_t TriangleCount(const LiftedModel& model) {
  size_t n = 0;
  for (const FeatureMesh& mesh : model.meshes) n += mesh.triangles.size();
  return n;
}

// ---------------------------------------------------------------------------------------------
// OBJ

struct ObjFile {
  std::vector<std::string> comments;
  std::string mtllib;
  std::vector<Eigen::Vector3d> vertices;
  struct Object {
    std::string name, material;
    std::vector<std::array<int64_t, 3>> faces;  // 1-based, as written
  };
  std::vector<Object> objects;
};

ObjFile ParseObj(const std::filesystem::path& path) {
  ObjFile obj;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream words(line);
    std::string tag;
    words >> tag;
    if (tag == "#") {
      obj.comments.push_back(line);
    } else if (tag == "mtllib") {
      words >> obj.mtllib;
    } else if (tag == "v") {
      std::string x, y, z;
      words >> x >> y >> z;
      obj.vertices.emplace_back(std::stod(x), std::stod(y), std::stod(z));
    } else if (tag == "o") {
      obj.objects.emplace_back();
      words >> obj.objects.back().name;
    } else if (tag == "usemtl") {
      EXPECT_FALSE(obj.objects.empty()) << "usemtl before any object";
      if (!obj.objects.empty()) words >> obj.objects.back().material;
    } else if (tag == "f") {
      std::array<int64_t, 3> f{};
      words >> f[0] >> f[1] >> f[2];
      std::string extra;
      EXPECT_FALSE(words >> extra) << "not a triangle: " << line;
      if (!obj.objects.empty()) obj.objects.back().faces.push_back(f);
    } else if (!tag.empty()) {
      ADD_FAILURE() << "unexpected OBJ line: " << line;
    }
  }
  return obj;
}

TEST(WriteObj, WritesDeduplicatedLocalVerticesObjectsAndMaterials) {
  const LiftedModel model = test::TestModel();
  const auto dir = test::FreshDir("obj");
  WriteObj(model, dir / "model.obj");
  const ObjFile obj = ParseObj(dir / "model.obj");

  EXPECT_THAT(obj.comments, ::testing::Contains("# origin EPSG:28992 85000.25 447500.5 0"));
  EXPECT_EQ(obj.mtllib, "model.mtl");
  EXPECT_EQ(obj.vertices.size(), DistinctUsedVertices(model));
  ASSERT_EQ(obj.objects.size(), model.meshes.size());
  for (size_t m = 0; m < model.meshes.size(); ++m) {
    const FeatureMesh& mesh = model.meshes[m];
    const ObjFile::Object& o = obj.objects[m];
    EXPECT_EQ(o.material, mesh.label);
    ASSERT_EQ(o.faces.size(), mesh.triangles.size());
    for (size_t t = 0; t < o.faces.size(); ++t) {
      for (int k = 0; k < 3; ++k) {
        const int64_t index = o.faces[t][k];
        ASSERT_GE(index, 1);
        ASSERT_LE(index, static_cast<int64_t>(obj.vertices.size()));
        // Written with round-trip precision: the same double comes back.
        EXPECT_EQ(obj.vertices[index - 1], mesh.vertices[mesh.triangles[t][k]]);
      }
    }
  }
  EXPECT_EQ(obj.objects[0].name, "bgt_pand.cube");
  EXPECT_EQ(obj.objects[4].name, "bgt_wegdeel.w1-203");

  // One material per label, with the legend colour.
  std::ifstream mtl(dir / "model.mtl");
  ASSERT_TRUE(mtl);
  std::map<std::string, Eigen::Vector3d> kd;
  std::string line, current;
  while (std::getline(mtl, line)) {
    std::istringstream words(line);
    std::string tag;
    words >> tag;
    if (tag == "newmtl") words >> current;
    if (tag == "Kd") words >> kd[current].x() >> kd[current].y() >> kd[current].z();
  }
  EXPECT_EQ(kd.size(), 4u);
  for (const std::string label : {"building", "pavement", "water", "grass_verge"}) {
    ASSERT_EQ(kd.count(label), 1u) << label;
    const auto rgb = LabelColour(label);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(kd[label][i], rgb[i] / 255.0, 1e-12) << label;
  }
}

// ---------------------------------------------------------------------------------------------
// PLY

template <typename T>
T ReadLe(const std::string& bytes, size_t& at) {
  T value;
  EXPECT_LE(at + sizeof(T), bytes.size());
  if (at + sizeof(T) > bytes.size()) return T{};
  std::memcpy(&value, bytes.data() + at, sizeof(T));  // the tests run on little-endian hosts
  at += sizeof(T);
  return value;
}

TEST(WritePly, WritesLabelsFeatureIdsAndKindsPerFace) {
  static_assert(std::endian::native == std::endian::little);
  const LiftedModel model = test::TestModel();
  const auto path = test::FreshDir("ply") / "model.ply";
  WritePly(model, path);
  const std::string bytes = test::ReadBytes(path);
  const size_t end = bytes.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  std::istringstream header(bytes.substr(0, end));
  std::string line;
  std::map<int, std::string> labels;
  std::map<std::string, std::array<int, 3>> colours;
  int64_t vertex_count = -1, face_count = -1;
  std::vector<std::string> properties;
  std::getline(header, line);
  EXPECT_EQ(line, "ply");
  std::getline(header, line);
  EXPECT_EQ(line, "format binary_little_endian 1.0");
  bool has_origin = false;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string tag, what;
    words >> tag;
    if (tag == "comment") {
      words >> what;
      if (what == "label") {
        int i;
        words >> i;
        words >> labels[i];
      } else if (what == "label_colour") {
        int i;
        std::array<int, 3> rgb;
        words >> i >> rgb[0] >> rgb[1] >> rgb[2];
        colours[labels.at(i)] = rgb;
      } else if (what == "origin") {
        has_origin = line == "comment origin 85000.25 447500.5 0";
      }
    } else if (tag == "element") {
      words >> what;
      (what == "vertex" ? vertex_count : face_count) = [&] {
        int64_t n;
        words >> n;
        return n;
      }();
    } else if (tag == "property") {
      properties.push_back(line);
    }
  }
  EXPECT_TRUE(has_origin);
  EXPECT_EQ(vertex_count, static_cast<int64_t>(DistinctUsedVertices(model)));
  EXPECT_EQ(face_count, static_cast<int64_t>(TriangleCount(model)));
  EXPECT_THAT(properties, ::testing::ElementsAre(
                              "property double x", "property double y", "property double z",
                              "property list uchar int vertex_indices", "property uchar label",
                              "property int feature_id", "property uchar kind",
                              "property uchar red", "property uchar green", "property uchar blue"));
  EXPECT_EQ(labels.size(), 4u);
  EXPECT_EQ(colours.at("water"), (std::array<int, 3>{0, 0, 255}));

  size_t at = end + std::strlen("end_header\n");
  std::vector<Eigen::Vector3d> vertices;
  for (int64_t v = 0; v < vertex_count; ++v) {
    const double x = ReadLe<double>(bytes, at), y = ReadLe<double>(bytes, at),
                 z = ReadLe<double>(bytes, at);
    vertices.emplace_back(x, y, z);
  }
  for (const FeatureMesh& mesh : model.meshes) {
    for (size_t t = 0; t < mesh.triangles.size(); ++t) {
      ASSERT_EQ(ReadLe<uint8_t>(bytes, at), 3);
      for (int k = 0; k < 3; ++k) {
        const int32_t index = ReadLe<int32_t>(bytes, at);
        ASSERT_GE(index, 0);
        ASSERT_LT(index, vertex_count);
        EXPECT_EQ(vertices[index], mesh.vertices[mesh.triangles[t][k]]);
      }
      EXPECT_EQ(labels.at(ReadLe<uint8_t>(bytes, at)), mesh.label);
      EXPECT_EQ(ReadLe<int32_t>(bytes, at), mesh.feature_id);
      EXPECT_EQ(ReadLe<uint8_t>(bytes, at), static_cast<uint8_t>(mesh.kinds[t]));
      const auto rgb = LabelColour(mesh.label);
      for (int i = 0; i < 3; ++i) EXPECT_EQ(ReadLe<uint8_t>(bytes, at), rgb[i]);
    }
  }
  EXPECT_EQ(at, bytes.size());
}

TEST(WritePly, RefusesAFeatureIdBeyondInt32) {
  LiftedModel model = test::TestModel();
  model.meshes[1].feature_id = int64_t{1} << 40;
  const auto path = test::FreshDir("ply_bigid") / "model.ply";
  EXPECT_THROW(WritePly(model, path), Error);
  EXPECT_FALSE(std::filesystem::exists(path));
}

// ---------------------------------------------------------------------------------------------
// glTF

struct Glb {
  json doc;
  std::string bin;
};

Glb ParseGlb(const std::string& bytes) {
  Glb glb;
  size_t at = 0;
  EXPECT_EQ(ReadLe<uint32_t>(bytes, at), 0x46546C67u) << "magic glTF";
  EXPECT_EQ(ReadLe<uint32_t>(bytes, at), 2u) << "version";
  EXPECT_EQ(ReadLe<uint32_t>(bytes, at), bytes.size()) << "length";
  const uint32_t json_length = ReadLe<uint32_t>(bytes, at);
  EXPECT_EQ(ReadLe<uint32_t>(bytes, at), 0x4E4F534Au) << "JSON chunk";
  EXPECT_EQ(json_length % 4, 0u);
  const std::string json_text = bytes.substr(at, json_length);
  const size_t json_end = json_text.rfind('}') + 1;
  EXPECT_EQ(json_text.find_first_not_of(' ', json_end), std::string::npos) << "padded with spaces";
  glb.doc = json::parse(json_text);
  at += json_length;
  if (at < bytes.size()) {
    const uint32_t bin_length = ReadLe<uint32_t>(bytes, at);
    EXPECT_EQ(ReadLe<uint32_t>(bytes, at), 0x004E4942u) << "BIN chunk";
    EXPECT_EQ(bin_length % 4, 0u);
    EXPECT_EQ(at + bin_length, bytes.size());
    glb.bin = bytes.substr(at, bin_length);
  }
  return glb;
}

std::vector<float> AccessorFloats(const Glb& glb, int accessor_index, int components) {
  const json& accessor = glb.doc["accessors"][accessor_index];
  const json& view = glb.doc["bufferViews"][accessor["bufferView"].get<int>()];
  EXPECT_EQ(accessor["componentType"], 5126);
  const size_t count = accessor["count"].get<size_t>() * components;
  const size_t offset = view["byteOffset"].get<size_t>() + accessor.value("byteOffset", 0);
  EXPECT_LE(offset + count * 4,
            view["byteOffset"].get<size_t>() + view["byteLength"].get<size_t>());
  std::vector<float> values(count);
  if (offset + count * 4 <= glb.bin.size()) {
    std::memcpy(values.data(), glb.bin.data() + offset, count * 4);
  }
  return values;
}

TEST(WriteGltf, WritesAValidGlbWithFlatNormalsAndFeatureIds) {
  const LiftedModel model = test::TestModel();
  const auto path = test::FreshDir("gltf") / "model.glb";
  WriteGltf(model, path);
  const Glb glb = ParseGlb(test::ReadBytes(path));
  const json& doc = glb.doc;
  EXPECT_EQ(doc["asset"]["version"], "2.0");
  EXPECT_EQ(doc["extras"]["crs"], "EPSG:28992");
  EXPECT_EQ(doc["extras"]["origin"], json::array({85000.25, 447500.5, 0.0}));
  // z-up to y-up on the root node.
  ASSERT_EQ(doc["scenes"][0]["nodes"], json::array({0}));
  const json& rotation = doc["nodes"][0]["rotation"];
  EXPECT_NEAR(rotation[0].get<double>(), -0.7071068, 1e-7);
  EXPECT_NEAR(rotation[3].get<double>(), 0.7071068, 1e-7);

  ASSERT_EQ(doc["buffers"].size(), 1u);
  const size_t buffer_length = doc["buffers"][0]["byteLength"].get<size_t>();
  EXPECT_LE(buffer_length, glb.bin.size());
  for (const json& view : doc["bufferViews"]) {
    EXPECT_EQ(view["byteOffset"].get<size_t>() % 4, 0u);
    EXPECT_LE(view["byteOffset"].get<size_t>() + view["byteLength"].get<size_t>(), buffer_length);
  }

  const json& primitives = doc["meshes"][0]["primitives"];
  EXPECT_EQ(primitives.size(), 4u);  // one per label
  const json& features = doc["extras"]["features"];
  ASSERT_EQ(features.size(), model.meshes.size());
  size_t triangles = 0;
  for (const json& primitive : primitives) {
    EXPECT_EQ(primitive["mode"], 4);
    const std::string label = primitive["extras"]["label"];
    const json& material = doc["materials"][primitive["material"].get<int>()];
    EXPECT_EQ(material["name"], label);
    const auto rgb = LabelColour(label);
    for (int i = 0; i < 3; ++i) {
      // sRGB legend colour to glTF's linear factor.
      const double s = rgb[i] / 255.0;
      const double linear = s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
      EXPECT_NEAR(material["pbrMetallicRoughness"]["baseColorFactor"][i].get<double>(), linear,
                  1e-12);
    }

    const json& attributes = primitive["attributes"];
    const int position_accessor = attributes["POSITION"].get<int>();
    const std::vector<float> positions = AccessorFloats(glb, position_accessor, 3);
    const std::vector<float> normals = AccessorFloats(glb, attributes["NORMAL"].get<int>(), 3);
    const std::vector<float> ids = AccessorFloats(glb, attributes["_FEATURE_ID"].get<int>(), 1);
    const size_t vertex_count = positions.size() / 3;
    ASSERT_EQ(vertex_count % 3, 0u);
    triangles += vertex_count / 3;
    // min/max are those of the positions.
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
    for (size_t v = 0; v < vertex_count; ++v) {
      const Eigen::Vector3f p(positions[3 * v], positions[3 * v + 1], positions[3 * v + 2]);
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
      const Eigen::Vector3f n(normals[3 * v], normals[3 * v + 1], normals[3 * v + 2]);
      EXPECT_NEAR(n.norm(), 1.0f, 1e-6f);
      const int feature = static_cast<int>(ids[v]);
      ASSERT_GE(feature, 0);
      ASSERT_LT(feature, static_cast<int>(features.size()));
      EXPECT_EQ(features[feature]["label"], label);
    }
    const json& accessor = doc["accessors"][position_accessor];
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(accessor["min"][i].get<float>(), lo[i]);
      EXPECT_EQ(accessor["max"][i].get<float>(), hi[i]);
    }
    // Flat shading: a triangle's three normals are its face normal.
    for (size_t t = 0; t < vertex_count / 3; ++t) {
      Eigen::Vector3f p[3], n[3];
      for (int k = 0; k < 3; ++k) {
        const size_t v = 3 * t + k;
        p[k] = {positions[3 * v], positions[3 * v + 1], positions[3 * v + 2]};
        n[k] = {normals[3 * v], normals[3 * v + 1], normals[3 * v + 2]};
      }
      const Eigen::Vector3f face = (p[1] - p[0]).cross(p[2] - p[0]).normalized();
      for (int k = 0; k < 3; ++k) EXPECT_LT((n[k] - face).norm(), 1e-5f);
    }
  }
  EXPECT_EQ(triangles, TriangleCount(model));
  EXPECT_EQ(features[0]["id"], "bgt_pand.cube");
  EXPECT_EQ(features[0]["feature_id"], 101);
}

TEST(WriteGltf, AnEmptyModelIsAJsonOnlyGlb) {
  LiftedModel model;
  model.crs = "EPSG:28992";
  const auto path = test::FreshDir("gltf_empty") / "empty.glb";
  WriteGltf(model, path);
  const Glb glb = ParseGlb(test::ReadBytes(path));
  EXPECT_EQ(glb.doc["asset"]["version"], "2.0");
  EXPECT_FALSE(glb.doc.contains("meshes"));
  EXPECT_TRUE(glb.bin.empty());
}

// ---------------------------------------------------------------------------------------------
// Atomic writes

struct NamedWriter {
  const char* name;
  std::function<void(const LiftedModel&, const std::filesystem::path&)> write;
};

const std::vector<NamedWriter>& AllWriters() {
  static const std::vector<NamedWriter> kWriters = {
      {"model.city.json", [](const auto& m, const auto& p) { WriteCityJson(m, p); }},
      {"model.obj", WriteObj},
      {"model.ply", WritePly},
      {"model.glb", WriteGltf},
  };
  return kWriters;
}

TEST(Writers, AFailingWriteThrowsNamingThePathAndLeavesNoFile) {
  const auto dir = test::FreshDir("atomic_fail") / "no such directory";
  for (const NamedWriter& writer : AllWriters()) {
    const auto path = dir / writer.name;
    try {
      writer.write(test::TestModel(), path);
      ADD_FAILURE() << writer.name << ": no error";
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr(path.string())) << writer.name;
    }
    EXPECT_FALSE(std::filesystem::exists(path)) << writer.name;
    EXPECT_FALSE(std::filesystem::exists(path.string() + ".tmp")) << writer.name;
  }
}

TEST(Writers, ReplaceAnExistingFileAndLeaveNoTemporaryFile) {
  const auto dir = test::FreshDir("atomic_replace");
  for (const NamedWriter& writer : AllWriters()) {
    const auto path = dir / writer.name;
    std::ofstream(path) << "old";
    writer.write(test::TestModel(), path);
    EXPECT_NE(test::ReadBytes(path), "old") << writer.name;
    EXPECT_FALSE(std::filesystem::exists(path.string() + ".tmp")) << writer.name;
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "model.mtl"));
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  EXPECT_THAT(names, ::testing::ElementsAre("model.city.json", "model.glb", "model.mtl",
                                            "model.obj", "model.ply"));
}

TEST(Writers, AnInterruptedWriteLeavesTheOldFileAndNoTemporary) {
  // What every writer does: the bytes go to OUT.tmp; without Commit (an exception on the way)
  // the temporary goes and OUT keeps its old content.
  const auto path = test::FreshDir("atomic_interrupted") / "model.ply";
  std::ofstream(path) << "old";
  {
    writers_internal::AtomicFile file(path);
    file.Write("half a fi");
    EXPECT_TRUE(std::filesystem::exists(path.string() + ".tmp"));
  }
  EXPECT_EQ(test::ReadBytes(path), "old");
  EXPECT_FALSE(std::filesystem::exists(path.string() + ".tmp"));
  // A model a writer refuses leaves the old file too.
  LiftedModel model = test::TestModel();
  model.meshes.back().feature_id = int64_t{1} << 40;  // beyond PLY's int feature_id
  EXPECT_THROW(WritePly(model, path), Error);
  EXPECT_EQ(test::ReadBytes(path), "old");
}

}  // namespace
}  // namespace geolift::lift
