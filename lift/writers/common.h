// Internal helpers shared by the writers (not part of the public API).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "lift/model.h"

namespace geolift::lift::writers_internal {

// A file written as a new temporary file beside OUT (created exclusively, never through a link)
// and renamed over OUT by Commit(); the temporary file is removed when the object goes away
// uncommitted (an exception while writing). OUT must be absent or a regular file
// (CheckOutputFile, at construction and again just before the rename). Errors name OUT.
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void Write(std::string_view bytes);
  void Commit();
  const std::filesystem::path& path() const { return path_; }
  const std::filesystem::path& temporary_path() const { return tmp_path_; }
  // Bytes written so far.
  int64_t bytes() const { return bytes_; }

 private:
  std::filesystem::path path_;
  std::filesystem::path tmp_path_;
  int fd_ = -1;
  int64_t bytes_ = 0;
  bool committed_ = false;
};

// A label of the model with the id the database gives it (labels.id) and its legend colour.
struct LegendEntry {
  int id = 0;
  std::string name;
  std::array<uint8_t, 3> rgb{};
};
// The labels the model's meshes use, by increasing id: ids and colours from model.labels, else
// the canonical ones (core/labels.h). Throws Error naming `out` for a label without an id.
std::vector<LegendEntry> Legend(const LiftedModel& model, const std::filesystem::path& out);

// Throws Error (naming `out`) when a mesh's triangles, kinds or vertices are unusable: an index out
// of range, a kinds list of the wrong length, a vertex that is not finite.
void CheckModel(const LiftedModel& model, const std::filesystem::path& out);

// One id per mesh: "<layer>.<source_id>" ("<layer>.<feature_id>" without a source id), with
// "-<feature_id>" (then "-2", "-3", ...) appended to the later of two equal ids.
std::vector<std::string> FeatureIds(const LiftedModel& model);

// Exact deduplication of local-frame vertices (-0 equals 0); indices in order of first Add.
class VertexTable {
 public:
  int Add(const Eigen::Vector3d& v);
  const std::vector<Eigen::Vector3d>& vertices() const { return vertices_; }

 private:
  struct Hash {
    size_t operator()(const std::array<double, 3>& k) const;
  };
  std::unordered_map<std::array<double, 3>, int, Hash> index_;
  std::vector<Eigen::Vector3d> vertices_;
};

// Little-endian binary output into a byte string.
void AppendLe(std::string& out, const void* value, size_t size);
template <typename T>
void AppendLe(std::string& out, T value) {
  AppendLe(out, &value, sizeof(T));
}

}  // namespace geolift::lift::writers_internal
