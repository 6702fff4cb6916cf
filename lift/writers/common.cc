#include "lift/writers/common.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <bit>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <unordered_set>

#include "core/error.h"
#include "core/labels.h"
#include "lift/writers/writers.h"

namespace geolift::lift::writers_internal {

namespace {

// A name for the temporary file beside `path` that no other writer uses.
std::filesystem::path TemporaryName(const std::filesystem::path& path, int attempt) {
  static std::atomic<int> counter{0};
  return path.string() +
         fmt::format(".tmp-{}-{}-{}", static_cast<long>(getpid()), counter++, attempt);
}

}  // namespace

AtomicFile::AtomicFile(std::filesystem::path path) : path_(std::move(path)) {
  CheckOutputFile(path_);
  for (int attempt = 0; attempt < 100 && fd_ < 0; ++attempt) {
    tmp_path_ = TemporaryName(path_, attempt);
    // O_EXCL | O_NOFOLLOW: a new file, never one that a link or an earlier file stands for.
    fd_ = ::open(tmp_path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0666);
    if (fd_ < 0 && errno != EEXIST) {
      Fail("{}: cannot be written ({}: {})", path_.string(), tmp_path_.string(),
           std::strerror(errno));
    }
  }
  if (fd_ < 0) Fail("{}: cannot be written (no free temporary name beside it)", path_.string());
}

AtomicFile::~AtomicFile() {
  if (committed_) return;
  if (fd_ >= 0) ::close(fd_);
  std::error_code ignored;
  std::filesystem::remove(tmp_path_, ignored);
}

void AtomicFile::Write(std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      Fail("{}: writing {} failed ({})", path_.string(), tmp_path_.string(), std::strerror(errno));
    }
    bytes.remove_prefix(static_cast<size_t>(n));
    bytes_ += n;
  }
}

void AtomicFile::Commit() {
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) {
    Fail("{}: closing {} failed ({})", path_.string(), tmp_path_.string(), std::strerror(errno));
  }
  CheckOutputFile(path_);  // again: it may have become something else while we wrote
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

std::vector<LegendEntry> Legend(const LiftedModel& model, const std::filesystem::path& out) {
  std::map<int, LegendEntry> by_id;
  std::unordered_set<std::string> seen;
  for (const FeatureMesh& mesh : model.meshes) {
    if (!seen.insert(mesh.label).second) continue;
    const auto known = [&](const std::vector<LabelInfo>& labels) -> const LabelInfo* {
      for (const LabelInfo& l : labels) {
        if (l.name == mesh.label) return &l;
      }
      return nullptr;
    };
    const LabelInfo* info = known(model.labels);
    if (info == nullptr) info = known(CanonicalLabels());
    if (info == nullptr) {
      Fail("{}: label '{}' (feature {}) has no id in the model's labels", out.string(), mesh.label,
           mesh.feature_id);
    }
    by_id[info->id] = {info->id, info->name, info->rgb};
  }
  std::vector<LegendEntry> legend;
  for (auto& [id, entry] : by_id) legend.push_back(std::move(entry));
  return legend;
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

namespace geolift::lift {
namespace {

const char* FileKindName(mode_t mode) {
  if (S_ISLNK(mode)) return "symbolic link";
  if (S_ISDIR(mode)) return "directory";
  if (S_ISFIFO(mode)) return "FIFO";
  if (S_ISCHR(mode)) return "character device";
  if (S_ISBLK(mode)) return "block device";
  if (S_ISSOCK(mode)) return "socket";
  return "special file";
}

std::string LowerExtension(const std::filesystem::path& out) {
  std::string ext = out.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

}  // namespace

void CheckOutputFile(const std::filesystem::path& path) {
  struct stat st {};
  // A path that does not exist (or whose directory does not) is for the open to report.
  if (::lstat(path.c_str(), &st) != 0) return;
  if (S_ISREG(st.st_mode)) return;
  Fail(
      "{}: is a {}, not a regular file; geolift writes only new or regular files (it never writes "
      "through a link or replaces a special file): remove it or choose another name",
      path.string(), FileKindName(st.st_mode));
}

ModelFormat ModelFormatFor(const std::string& format, const std::filesystem::path& out) {
  const std::string ext = LowerExtension(out);
  if (format == "cityjson" && (ext == ".json" || ext == ".cityjson")) return ModelFormat::kCityJson;
  if (format == "obj" && ext == ".obj") return ModelFormat::kObj;
  if (format == "ply" && ext == ".ply") return ModelFormat::kPly;
  if (format == "gltf" && ext == ".gltf") return ModelFormat::kGltfJson;
  if (format == "gltf" && ext == ".glb") return ModelFormat::kGlb;
  static const std::map<std::string, std::string> kExtensions = {
      {"cityjson", ".json (.city.json) or .cityjson"},
      {"obj", ".obj"},
      {"ply", ".ply"},
      {"gltf", ".gltf (JSON glTF with a .bin beside it) or .glb (binary glTF)"}};
  const auto it = kExtensions.find(format);
  if (it == kExtensions.end()) FailUsage("unknown model format '{}'", format);
  FailUsage("{}: a {} file is named {}", out.string(), format, it->second);
}

std::vector<std::filesystem::path> FilesWritten(ModelFormat format,
                                                const std::filesystem::path& out) {
  std::filesystem::path side = out;
  switch (format) {
    case ModelFormat::kObj:
      return {out, side.replace_extension(".mtl")};
    case ModelFormat::kGltfJson:
      return {out, side.replace_extension(".bin")};
    default:
      return {out};
  }
}

}  // namespace geolift::lift
