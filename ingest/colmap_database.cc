#include "ingest/colmap_database.h"

#include <cmath>
#include <cstring>

#include "core/error.h"

namespace geolift::ingest {

namespace {

// The tables and columns geolift reads, as COLMAP 3.x creates them.
void CheckTables(SqliteDatabase& db) {
  const struct {
    const char* table;
    std::initializer_list<std::string_view> columns;
  } tables[] = {{"images", {"image_id", "name"}},
                {"keypoints", {"image_id", "rows", "cols", "data"}},
                {"descriptors", {"image_id", "rows", "cols", "data"}}};
  for (const auto& t : tables) {
    if (!db.HasColumns(t.table, t.columns)) {
      std::string columns;
      for (std::string_view c : t.columns)
        columns += (columns.empty() ? "" : ", ") + std::string(c);
      Fail("{}: not a COLMAP database: it has no table {} ({})", db.path(), t.table, columns);
    }
  }
}

// Checks a matrix row's rows/cols against its blob; `what` is "table keypoints, image 'a.jpg'".
void CheckMatrix(const SqliteStatement& row, size_t value_bytes, const std::string& file,
                 const std::string& what) {
  const int64_t rows = row.Int64(0);
  const int64_t cols = row.Int64(1);
  if (rows < 0 || cols < 0) Fail("{}: {}: {} rows x {} cols", file, what, rows, cols);
  const size_t bytes = row.Blob(2).size();
  // Bytes the blob must hold, computed so that huge rows or cols cannot wrap around.
  if (cols != 0 &&
      static_cast<uint64_t>(rows) > bytes / static_cast<uint64_t>(cols) / value_bytes) {
    Fail("{}: {}: {} rows x {} cols of {} bytes, but its data holds only {} bytes (truncated?)",
         file, what, rows, cols, value_bytes, bytes);
  }
  if (static_cast<uint64_t>(rows * cols) * value_bytes != bytes) {
    Fail("{}: {}: {} rows x {} cols of {} bytes, but its data holds {} bytes", file, what, rows,
         cols, value_bytes, bytes);
  }
}

}  // namespace

ColmapDatabase::ColmapDatabase(const std::filesystem::path& path)
    : db_(path, SqliteDatabase::Mode::kRead) {
  CheckTables(db_);
  SqliteStatement images = db_.Prepare("SELECT image_id, name FROM images", "reading table images");
  while (images.Step()) image_ids_[images.Text(1)] = images.Int64(0);
  keypoints_ = db_.Prepare("SELECT rows, cols, data FROM keypoints WHERE image_id = ?1",
                           "reading table keypoints");
  descriptors_ = db_.Prepare("SELECT rows, cols, data FROM descriptors WHERE image_id = ?1",
                             "reading table descriptors");
}

std::optional<int64_t> ColmapDatabase::ImageId(const std::string& name) const {
  const auto it = image_ids_.find(name);
  if (it == image_ids_.end()) return std::nullopt;
  return it->second;
}

void ColmapDatabase::ReadKeypoints(int64_t image_id, const std::string& name,
                                   ColmapImageFeatures& out) {
  const std::string what = fmt::format("table keypoints, image '{}' (id {})", name, image_id);
  SqliteStatement& row = *keypoints_;
  row.Reset();
  row.BindInt64(1, image_id);
  if (!row.Step()) Fail("{}: {}: no row: the image has no keypoints", path(), what);
  const int64_t cols = row.Int64(1);
  if (cols != 2 && cols != 4 && cols != 6)
    Fail("{}: {}: {} columns (COLMAP writes 2, 4 or 6)", path(), what, cols);
  CheckMatrix(row, sizeof(float), path(), what);
  out.count = static_cast<size_t>(row.Int64(0));
  out.keypoint_cols = static_cast<int>(cols);
  const std::string_view blob = row.Blob(2);
  out.keypoints.resize(blob.size() / sizeof(float));
  std::memcpy(out.keypoints.data(), blob.data(), blob.size());
  for (size_t i = 0; i < out.count; ++i) {
    if (!std::isfinite(out.X(i)) || !std::isfinite(out.Y(i)))
      Fail("{}: {}: keypoint {} is at ({}, {})", path(), what, i, out.X(i), out.Y(i));
  }
}

void ColmapDatabase::ReadDescriptors(int64_t image_id, const std::string& name,
                                     ColmapImageFeatures& out) {
  const std::string what = fmt::format("table descriptors, image '{}' (id {})", name, image_id);
  SqliteStatement& row = *descriptors_;
  row.Reset();
  row.BindInt64(1, image_id);
  if (!row.Step()) Fail("{}: {}: no row: the image has no descriptors", path(), what);
  if (row.Int64(1) != 128)
    Fail("{}: {}: descriptors of {} bytes (SIFT's are 128)", path(), what, row.Int64(1));
  if (row.Int64(0) != static_cast<int64_t>(out.count)) {
    Fail("{}: {}: {} descriptors for {} keypoints", path(), what, row.Int64(0), out.count);
  }
  CheckMatrix(row, 1, path(), what);
  const std::string_view blob = row.Blob(2);
  out.descriptors.assign(blob.begin(), blob.end());
}

ColmapImageFeatures ColmapDatabase::Read(int64_t image_id, const std::string& name) {
  ColmapImageFeatures out;
  ReadKeypoints(image_id, name, out);
  ReadDescriptors(image_id, name, out);
  return out;
}

}  // namespace geolift::ingest
