// OBJ and PLY exports, re-parsed here; and the atomic writes of every writer (glTF: gltf_test.cc).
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
    const auto rgb = test::ColourOf(model, label);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(kd[label][i], rgb[i] / 255.0, 1e-12) << label;
  }
  // The legend: the database's label ids, in both files, by increasing id.
  EXPECT_THAT(obj.comments, ::testing::IsSupersetOf({"# label 1 building", "# label 3 pavement",
                                                     "# label 4 water", "# label 16 grass_verge"}));
  EXPECT_THAT(test::ReadBytes(dir / "model.mtl"),
              HasSubstr("# label 1 building\n# label 3 pavement\n# label 4 water\n# label 16 "
                        "grass_verge\n"));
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
  // The labels by their database ids (labels.id), not by first appearance.
  EXPECT_EQ(labels, (std::map<int, std::string>{
                        {1, "building"}, {3, "pavement"}, {4, "water"}, {16, "grass_verge"}}));
  EXPECT_EQ(colours.at("water"), (std::array<int, 3>{0, 0, 255}));
  EXPECT_EQ(colours.at("grass_verge"), (std::array<int, 3>{20, 160, 60}));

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
      const auto rgb = test::ColourOf(model, mesh.label);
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
      {"model.gltf", WriteGltf},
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
  EXPECT_THAT(names, ::testing::ElementsAre("model.bin", "model.city.json", "model.glb",
                                            "model.gltf", "model.mtl", "model.obj", "model.ply"));
}

TEST(Writers, AnInterruptedWriteLeavesTheOldFileAndNoTemporary) {
  // What every writer does: the bytes go to a temporary file beside OUT; without Commit (an
  // exception on the way) the temporary goes and OUT keeps its old content.
  const auto path = test::FreshDir("atomic_interrupted") / "model.ply";
  std::ofstream(path) << "old";
  std::filesystem::path temporary;
  {
    writers_internal::AtomicFile file(path);
    file.Write("half a fi");
    temporary = file.temporary_path();
    EXPECT_EQ(temporary.parent_path(), path.parent_path());
    EXPECT_EQ(test::ReadBytes(temporary), "half a fi");
  }
  EXPECT_EQ(test::ReadBytes(path), "old");
  EXPECT_FALSE(std::filesystem::exists(temporary));
  // A model a writer refuses leaves the old file too.
  LiftedModel model = test::TestModel();
  model.meshes.back().feature_id = int64_t{1} << 40;  // beyond PLY's int feature_id
  EXPECT_THROW(WritePly(model, path), Error);
  EXPECT_EQ(test::ReadBytes(path), "old");
}

}  // namespace
}  // namespace geolift::lift
