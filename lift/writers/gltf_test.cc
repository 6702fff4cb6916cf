// The glTF writer: .gltf (JSON + .bin) and .glb hold the same indexed model, read back here, with
// EXT_mesh_features ids and the database's label ids; the Khronos validator finds no error.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include "core/error.h"
#include "core/process.h"
#include "lift/writers/test_models.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;

struct Gltf {
  json doc;
  std::string bin;
};

template <typename T>
T ReadLe(const std::string& bytes, size_t at) {
  T value{};
  EXPECT_LE(at + sizeof(T), bytes.size());
  if (at + sizeof(T) <= bytes.size()) std::memcpy(&value, bytes.data() + at, sizeof(T));
  return value;
}

Gltf ReadGlb(const fs::path& path) {
  static_assert(std::endian::native == std::endian::little);
  const std::string bytes = test::ReadBytes(path);
  Gltf gltf;
  EXPECT_EQ(ReadLe<uint32_t>(bytes, 0), 0x46546C67u) << "magic glTF";
  EXPECT_EQ(ReadLe<uint32_t>(bytes, 4), 2u) << "version";
  EXPECT_EQ(ReadLe<uint32_t>(bytes, 8), bytes.size()) << "length";
  const uint32_t json_length = ReadLe<uint32_t>(bytes, 12);
  EXPECT_EQ(ReadLe<uint32_t>(bytes, 16), 0x4E4F534Au) << "JSON chunk";
  EXPECT_EQ(json_length % 4, 0u);
  gltf.doc = json::parse(bytes.substr(20, json_length));
  const size_t at = 20 + json_length;
  if (at < bytes.size()) {
    const uint32_t bin_length = ReadLe<uint32_t>(bytes, at);
    EXPECT_EQ(ReadLe<uint32_t>(bytes, at + 4), 0x004E4942u) << "BIN chunk";
    EXPECT_EQ(at + 8 + bin_length, bytes.size());
    gltf.bin = bytes.substr(at + 8, bin_length);
  }
  return gltf;
}

Gltf ReadGltfJson(const fs::path& path) {
  Gltf gltf;
  gltf.doc = json::parse(test::ReadBytes(path));
  if (gltf.doc.contains("buffers")) {
    EXPECT_EQ(gltf.doc["buffers"].size(), 1u);
    const fs::path bin = path.parent_path() / path.stem().concat(".bin");
    gltf.bin = test::ReadBytes(bin);
    EXPECT_EQ(gltf.doc["buffers"][0]["byteLength"].get<size_t>(), gltf.bin.size());
  }
  return gltf;
}

// An accessor's values, widened to double.
std::vector<double> Values(const Gltf& gltf, int accessor_index) {
  const json& accessor = gltf.doc["accessors"][accessor_index];
  const json& view = gltf.doc["bufferViews"][accessor["bufferView"].get<int>()];
  const int components = accessor["type"] == "VEC3" ? 3 : 1;
  const int type = accessor["componentType"].get<int>();
  const size_t size = type == 5123 ? 2 : 4;
  const size_t count = accessor["count"].get<size_t>() * components;
  const size_t offset = view["byteOffset"].get<size_t>() + accessor.value("byteOffset", 0);
  EXPECT_LE(count * size, view["byteLength"].get<size_t>());
  std::vector<double> values;
  for (size_t i = 0; i < count; ++i) {
    const size_t at = offset + i * size;
    if (type == 5126) values.push_back(ReadLe<float>(gltf.bin, at));
    if (type == 5125) values.push_back(ReadLe<uint32_t>(gltf.bin, at));
    if (type == 5123) values.push_back(ReadLe<uint16_t>(gltf.bin, at));
  }
  return values;
}

// Writes the test model as `name` in a fresh directory and reads it back.
Gltf WriteAndRead(const LiftedModel& model, const std::string& dir, const std::string& name) {
  const fs::path path = test::FreshDir(dir) / name;
  WriteGltf(model, path);
  return path.extension() == ".glb" ? ReadGlb(path) : ReadGltfJson(path);
}

TEST(WriteGltf, GltfIsJsonWithItsBinBesideItAndGlbTheSameInOneFile) {
  const LiftedModel model = test::TestModel();
  const fs::path dir = test::FreshDir("gltf_both");
  WriteGltf(model, dir / "model.gltf");
  WriteGltf(model, dir / "model.glb");
  EXPECT_EQ(test::ReadBytes(dir / "model.gltf").front(), '{') << "JSON, not GLB bytes";
  const Gltf text = ReadGltfJson(dir / "model.gltf");
  const Gltf binary = ReadGlb(dir / "model.glb");
  EXPECT_EQ(text.doc["buffers"][0]["uri"], "model.bin");
  EXPECT_FALSE(binary.doc["buffers"][0].contains("uri"));
  json without_uri = text.doc;
  without_uri["buffers"][0].erase("uri");
  EXPECT_EQ(without_uri, binary.doc);
  EXPECT_EQ(text.bin, binary.bin);
  // A name that is not a plain URI is percent-encoded in buffers[0].uri.
  WriteGltf(model, dir / "my model #2.GLTF");
  EXPECT_EQ(json::parse(test::ReadBytes(dir / "my model #2.GLTF"))["buffers"][0]["uri"],
            "my%20model%20%232.bin");
  EXPECT_TRUE(fs::exists(dir / "my model #2.bin"));
}

TEST(WriteGltf, AnyOtherExtensionIsAUsageErrorAndWritesNothing) {
  const fs::path dir = test::FreshDir("gltf_extension");
  for (const char* name : {"model.gl", "model", "model.gltf.tmp", "model.obj"}) {
    EXPECT_THROW(WriteGltf(test::TestModel(), dir / name), UsageError) << name;
  }
  EXPECT_TRUE(fs::is_empty(dir));
}

TEST(WriteGltf, IndexedTrianglesShareAFeaturesVerticesAndCarryItsFeatureId) {
  const LiftedModel model = test::TestModel();
  const Gltf gltf = WriteAndRead(model, "gltf_indexed", "model.glb");
  const json& doc = gltf.doc;
  EXPECT_EQ(doc["asset"]["version"], "2.0");
  EXPECT_EQ(doc["extras"]["crs"], "EPSG:28992");
  EXPECT_EQ(doc["extras"]["origin"], json::array({85000.25, 447500.5, 0.0}));
  EXPECT_EQ(doc["extensionsUsed"], json::array({"EXT_mesh_features"}));
  EXPECT_FALSE(doc.contains("extensionsRequired"));
  const json& rotation = doc["nodes"][0]["rotation"];  // z-up to y-up on the root node
  EXPECT_NEAR(rotation[0].get<double>(), -std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(rotation[3].get<double>(), std::sqrt(0.5), 1e-12);
  for (const json& view : doc["bufferViews"]) EXPECT_EQ(view["byteOffset"].get<size_t>() % 4, 0u);

  const json& features = doc["extras"]["features"];
  ASSERT_EQ(features.size(), model.meshes.size());
  EXPECT_EQ(features[0]["id"], "bgt_pand.cube");
  EXPECT_EQ(features[0]["feature_id"], 101);
  size_t triangles = 0, vertices = 0;
  for (const json& primitive : doc["meshes"][0]["primitives"]) {
    EXPECT_EQ(primitive["mode"], 4);
    const std::string label = primitive["extras"]["label"];
    const json& attributes = primitive["attributes"];
    EXPECT_FALSE(attributes.contains("NORMAL")) << "viewers shade unnormalled triangles flat";
    const std::vector<double> positions = Values(gltf, attributes["POSITION"].get<int>());
    const std::vector<double> ids = Values(gltf, attributes["_FEATURE_ID_0"].get<int>());
    const std::vector<double> indices = Values(gltf, primitive["indices"].get<int>());
    ASSERT_EQ(positions.size(), 3 * ids.size());
    vertices += ids.size();
    // EXT_mesh_features names the attribute and counts the primitive's features.
    const json& ext = primitive["extensions"]["EXT_mesh_features"]["featureIds"];
    ASSERT_EQ(ext.size(), 1u);
    EXPECT_EQ(ext[0]["attribute"], 0);
    std::set<int> in_primitive(ids.begin(), ids.end());
    EXPECT_EQ(ext[0]["featureCount"], in_primitive.size());
    // The triangles of the primitive are those of its label's features, in order, exact in
    // float32, each triangle's three vertices of one feature.
    size_t t = 0;
    for (size_t m = 0; m < model.meshes.size(); ++m) {
      const FeatureMesh& mesh = model.meshes[m];
      if (mesh.label != label) continue;
      EXPECT_EQ(features[m]["label"], label);
      std::set<std::array<float, 3>> distinct;
      for (const auto& tri : mesh.triangles) {
        ASSERT_LT(3 * t + 2, indices.size());
        for (int k = 0; k < 3; ++k) {
          const size_t v = static_cast<size_t>(indices[3 * t + k]);
          ASSERT_LT(v, ids.size());
          EXPECT_EQ(ids[v], static_cast<double>(m)) << "the vertex's feature";
          const Eigen::Vector3f want = mesh.vertices[tri[k]].cast<float>();
          for (int i = 0; i < 3; ++i) EXPECT_EQ(positions[3 * v + i], want[i]);
          distinct.insert({want.x(), want.y(), want.z()});
        }
        ++t;
      }
      EXPECT_EQ(std::count(ids.begin(), ids.end(), static_cast<double>(m)),
                static_cast<std::ptrdiff_t>(distinct.size()))
          << "each vertex of a feature once";
    }
    EXPECT_EQ(3 * t, indices.size());
    triangles += t;
    // min/max are those of the positions.
    const json& accessor = doc["accessors"][attributes["POSITION"].get<int>()];
    for (int i = 0; i < 3; ++i) {
      double lo = 1e30, hi = -1e30;
      for (size_t v = i; v < positions.size(); v += 3) {
        lo = std::min(lo, positions[v]);
        hi = std::max(hi, positions[v]);
      }
      EXPECT_EQ(accessor["min"][i].get<double>(), lo);
      EXPECT_EQ(accessor["max"][i].get<double>(), hi);
    }
  }
  size_t model_triangles = 0;
  for (const FeatureMesh& mesh : model.meshes) model_triangles += mesh.triangles.size();
  EXPECT_EQ(triangles, model_triangles);
  EXPECT_LT(vertices, 3 * triangles / 2) << "vertices are shared, not three per triangle";
}

TEST(WriteGltf, LabelsAreNumberedByTheirDatabaseIdsWithTheLegendInExtras) {
  const LiftedModel model = test::TestModel();
  const Gltf gltf = WriteAndRead(model, "gltf_labels", "model.gltf");
  const json& doc = gltf.doc;
  const json& labels = doc["extras"]["labels"];
  ASSERT_EQ(labels.size(), 4u);
  const std::vector<std::pair<int, std::string>> want = {
      {1, "building"}, {3, "pavement"}, {4, "water"}, {16, "grass_verge"}};
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ(labels[i]["id"], want[i].first);
    EXPECT_EQ(labels[i]["name"], want[i].second);
    const json& primitive = doc["meshes"][0]["primitives"][i];
    EXPECT_EQ(primitive["extras"]["label_id"], want[i].first);
    const json& material = doc["materials"][primitive["material"].get<int>()];
    EXPECT_EQ(material["name"], want[i].second);
    EXPECT_EQ(material["extras"]["label_id"], want[i].first);
    const auto rgb = test::ColourOf(model, want[i].second);
    EXPECT_EQ(labels[i]["colour"], json(rgb));
    for (int c = 0; c < 3; ++c) {
      // sRGB legend colour to glTF's linear factor.
      const double s = rgb[c] / 255.0;
      const double linear = s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
      EXPECT_NEAR(material["pbrMetallicRoughness"]["baseColorFactor"][c].get<double>(), linear,
                  1e-12);
    }
  }
  for (const json& f : doc["extras"]["features"]) {
    const int want_id = f["label"] == "grass_verge" ? 16 : f["label"] == "building" ? 1 : -1;
    if (want_id >= 0) {
      EXPECT_EQ(f["label_id"], want_id);
    }
  }
  // The numbering does not depend on which labels are exported.
  LiftedModel only_water = model;
  std::erase_if(only_water.meshes, [](const FeatureMesh& m) { return m.label != "water"; });
  const Gltf water = WriteAndRead(only_water, "gltf_labels_water", "water.glb");
  EXPECT_EQ(water.doc["extras"]["labels"][0]["id"], 4);
  // A label the model has no id for is an error, not a new number.
  LiftedModel unknown = model;
  unknown.labels.pop_back();
  try {
    WriteGltf(unknown, test::FreshDir("gltf_labels_unknown") / "m.glb");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("grass_verge"));
  }
}

TEST(WriteGltf, AnEmptyModelIsJsonOnly) {
  LiftedModel model;
  model.crs = "EPSG:28992";
  const fs::path dir = test::FreshDir("gltf_empty");
  WriteGltf(model, dir / "empty.glb");
  WriteGltf(model, dir / "empty.gltf");
  for (const Gltf& gltf : {ReadGlb(dir / "empty.glb"), ReadGltfJson(dir / "empty.gltf")}) {
    EXPECT_EQ(gltf.doc["asset"]["version"], "2.0");
    EXPECT_FALSE(gltf.doc.contains("meshes"));
    EXPECT_TRUE(gltf.bin.empty());
  }
  EXPECT_FALSE(fs::exists(dir / "empty.bin"));
}

// The Khronos glTF validator (npm gltf-validator, installed by scripts/install-npm-tools.sh) on
// both kinds of file: no error (warnings and infos are printed).
TEST(WriteGltf, TheKhronosValidatorFindsNoError) {
  RunOptions quick;
  quick.timeout_s = 60;
  quick.split_stderr = true;
  const RunResult where = RunProcess({"/bin/sh", "-c", "command -v node && npm root -g"}, quick);
  std::istringstream lines(where.output);
  std::string node, root;
  std::getline(lines, node);
  std::getline(lines, root);
  if (where.exit_code != 0 || !fs::exists(fs::path(root) / "gltf-validator" / "package.json")) {
    GTEST_SKIP() << "the npm package gltf-validator is not installed (node: '" << node
                 << "', npm root -g: '" << root
                 << "'); scripts/install-npm-tools.sh installs it from the npm registry";
  }
  const fs::path script = fs::path(GEOLIFT_SOURCE_DIR) / "lift" / "writers" / "gltf_validate.js";
  const fs::path dir = test::FreshDir("gltf_validator");
  for (const char* name : {"model.gltf", "model.glb"}) {
    WriteGltf(test::TestModel(), dir / name);
    RunOptions options;
    options.timeout_s = 120;
    options.env = {"NODE_PATH=" + root};
    const RunResult r = RunProcess({node, script.string(), (dir / name).string()}, options);
    EXPECT_EQ(r.exit_code, 0) << name << ": " << r.output;
    const json issues = json::parse(r.output.substr(0, r.output.find('\n')), nullptr, false);
    ASSERT_TRUE(issues.is_object()) << r.output;
    EXPECT_EQ(issues["numErrors"], 0) << name << ": " << r.output;
    std::cout << name << ": " << issues["numWarnings"] << " warnings, " << issues["numInfos"]
              << " infos: " << issues["messages"].dump() << "\n";
  }
}

}  // namespace
}  // namespace geolift::lift
