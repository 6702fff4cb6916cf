#include "lift/writers/common.h"

#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <unordered_set>

#include "core/error.h"

namespace geolift::lift::writers_internal {

AtomicFile::AtomicFile(std::filesystem::path path)
    : path_(std::move(path)), tmp_path_(path_.string() + ".tmp") {
  errno = 0;
  stream_.open(tmp_path_, std::ios::binary | std::ios::trunc);
  if (!stream_) {
    const int error = errno;
    Fail("{}: cannot be written ({})", path_.string(),
         error != 0 ? std::strerror(error) : "cannot create " + tmp_path_.string());
  }
}

AtomicFile::~AtomicFile() {
  if (committed_) return;
  stream_.close();
  std::error_code ignored;
  std::filesystem::remove(tmp_path_, ignored);
}

void AtomicFile::CheckStream(const char* doing) {
  if (stream_) return;
  const int error = errno;
  Fail("{}: {} {} failed ({})", path_.string(), doing, tmp_path_.string(),
       error != 0 ? std::strerror(error) : "I/O error");
}

void AtomicFile::Write(std::string_view bytes) {
  stream_.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  CheckStream("writing");
}

void AtomicFile::Commit() {
  stream_.flush();
  CheckStream("writing");
  stream_.close();
  CheckStream("closing");
  std::error_code error;
  std::filesystem::rename(tmp_path_, path_, error);
  if (error) {
    Fail("{}: cannot be written (renaming {} failed: {})", path_.string(), tmp_path_.string(),
         error.message());
  }
  committed_ = true;
}

void CheckModel(const LiftedModel& model, const std::filesystem::path& out) {
  for (const FeatureMesh& mesh : model.meshes) {
    const auto where = [&] {
      return fmt::format("{}: feature {} ({}.{})", out.string(), mesh.feature_id, mesh.layer,
                         mesh.source_id);
    };
    if (mesh.kinds.size() != mesh.triangles.size()) {
      Fail("{} has {} surface kinds for {} triangles", where(), mesh.kinds.size(),
           mesh.triangles.size());
    }
    for (size_t v = 0; v < mesh.vertices.size(); ++v) {
      if (!mesh.vertices[v].allFinite()) Fail("{}: vertex {} is not finite", where(), v);
    }
    const int64_t vertex_count = static_cast<int64_t>(mesh.vertices.size());
    for (size_t t = 0; t < mesh.triangles.size(); ++t) {
      for (int index : mesh.triangles[t]) {
        if (index < 0 || index >= vertex_count) {
          Fail("{}: triangle {} uses vertex {}, outside its {} vertices", where(), t, index,
               vertex_count);
        }
      }
    }
  }
}

std::vector<std::string> FeatureIds(const LiftedModel& model) {
  std::vector<std::string> ids;
  std::unordered_set<std::string> taken;
  for (const FeatureMesh& mesh : model.meshes) {
    const std::string base =
        mesh.layer + "." +
        (mesh.source_id.empty() ? std::to_string(mesh.feature_id) : mesh.source_id);
    std::string id = base;
    if (taken.count(id) > 0) id = base + "-" + std::to_string(mesh.feature_id);
    for (int n = 2; taken.count(id) > 0; ++n) {
      id = base + "-" + std::to_string(mesh.feature_id) + "-" + std::to_string(n);
    }
    taken.insert(id);
    ids.push_back(std::move(id));
  }
  return ids;
}

std::vector<std::string> LabelsInOrder(const LiftedModel& model) {
  std::vector<std::string> labels;
  std::unordered_set<std::string> seen;
  for (const FeatureMesh& mesh : model.meshes) {
    if (seen.insert(mesh.label).second) labels.push_back(mesh.label);
  }
  return labels;
}

size_t VertexTable::Hash::operator()(const std::array<double, 3>& k) const {
  size_t h = 0;
  for (double d : k) {
    h ^= std::hash<double>{}(d) + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
  }
  return h;
}

int VertexTable::Add(const Eigen::Vector3d& v) {
  // + 0.0 turns -0 into +0, so that the two zeros are one key.
  const std::array<double, 3> key = {v.x() + 0.0, v.y() + 0.0, v.z() + 0.0};
  if (vertices_.size() >= static_cast<size_t>(std::numeric_limits<int>::max())) {
    Fail("the model has more than {} distinct vertices", std::numeric_limits<int>::max());
  }
  const auto [it, inserted] = index_.emplace(key, static_cast<int>(vertices_.size()));
  if (inserted) vertices_.emplace_back(key[0], key[1], key[2]);
  return it->second;
}

void AppendLe(std::string& out, const void* value, size_t size) {
  const char* bytes = static_cast<const char*>(value);
  if constexpr (std::endian::native == std::endian::little) {
    out.append(bytes, size);
  } else {
    for (size_t i = size; i > 0; --i) out.push_back(bytes[i - 1]);
  }
}

}  // namespace geolift::lift::writers_internal
