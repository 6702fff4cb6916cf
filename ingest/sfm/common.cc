// Helpers shared by the SfM and point-cloud readers (see readers.h).
#include <algorithm>
#include <cerrno>
#include <cstring>

#include "core/input_file.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

// --- COLMAP model lookup -----------------------------------------------------------------------

namespace {

bool HasAll(const fs::path& dir, const char* ext) {
  std::error_code ec;
  for (const char* stem : {"cameras", "images", "points3D"}) {
    if (!fs::is_regular_file(dir / (std::string(stem) + ext), ec)) return false;
  }
  return true;
}

}  // namespace

std::optional<ColmapModelFiles> FindColmapModelIn(const fs::path& dir) {
  if (HasAll(dir, ".bin")) return ColmapModelFiles{dir, true};
  if (HasAll(dir, ".txt")) return ColmapModelFiles{dir, false};
  return std::nullopt;
}

std::optional<ColmapModelFiles> FindColmapModel(const fs::path& dir) {
  if (auto model = FindColmapModelIn(dir)) return model;
  // One or two levels down, as in COLMAP's own layout (sparse/0, sparse/1, ...).
  std::vector<ColmapModelFiles> found;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (!entry.is_directory(ec)) continue;
    if (auto model = FindColmapModelIn(entry.path())) {
      found.push_back(*model);
      continue;
    }
    for (const auto& inner : fs::directory_iterator(entry.path(), ec)) {
      if (!inner.is_directory(ec)) continue;
      if (auto model = FindColmapModelIn(inner.path())) found.push_back(*model);
    }
  }
  if (found.empty()) return std::nullopt;
  if (found.size() > 1) {
    std::sort(found.begin(), found.end(),
              [](const auto& a, const auto& b) { return a.dir < b.dir; });
    std::string names;
    for (const auto& model : found) {
      names += (names.empty() ? "" : ", ") + fs::relative(model.dir, dir, ec).string();
    }
    Fail("{}: holds {} COLMAP models ({}); name the one to read", dir.string(), found.size(),
         names);
  }
  return found.front();
}

// --- Files -------------------------------------------------------------------------------------

UniqueFile OpenFile(const fs::path& path) {
  RequireRegularFile(path);
  UniqueFile file(std::fopen(path.c_str(), "rb"));
  if (!file) Fail("{}: cannot open: {}", path.string(), std::strerror(errno));
  return file;
}

std::string ReadWholeFile(const fs::path& path) {
  UniqueFile file = OpenFile(path);
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);
  std::string data;
  if (!ec) data.reserve(size);
  char buffer[1 << 16];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file.get())) > 0) data.append(buffer, n);
  if (std::ferror(file.get())) Fail("{}: read error: {}", path.string(), std::strerror(errno));
  return data;
}

std::string ReadFilePrefix(const fs::path& path, size_t max_bytes) {
  UniqueFile file = OpenFile(path);
  std::string data(max_bytes, '\0');
  const size_t n = std::fread(data.data(), 1, max_bytes, file.get());
  if (std::ferror(file.get())) Fail("{}: read error: {}", path.string(), std::strerror(errno));
  data.resize(n);
  return data;
}

std::string DescribeStart(std::string_view bytes) {
  if (bytes.empty()) return "it is empty";
  std::string quoted = "\"";
  for (unsigned char c : bytes.substr(0, 16)) {
    if (c == '"' || c == '\\') {
      quoted += '\\';
      quoted += static_cast<char>(c);
    } else if (c == '\n') {
      quoted += "\\n";
    } else if (c >= 0x20 && c < 0x7f) {
      quoted += static_cast<char>(c);
    } else {
      quoted += fmt::format("\\x{:02x}", c);
    }
  }
  quoted += bytes.size() > 16 ? "...\"" : "\"";
  return "it starts with " + quoted;
}

ChunkedFile::ChunkedFile(const fs::path& path, size_t chunk_bytes)
    : path_(path), file_(OpenFile(path)) {
  // Our buffer is the only one needed.
  std::setvbuf(file_.get(), nullptr, _IONBF, 0);
  std::error_code ec;
  size_ = fs::file_size(path, ec);
  if (ec) Fail("{}: cannot read its size: {}", path.string(), ec.message());
  // No larger than the file (small files are common in tests and tools), grown by Fill if needed.
  capacity_ = static_cast<size_t>(std::clamp<uint64_t>(size_, 4096, chunk_bytes));
  buffer_ = std::make_unique_for_overwrite<char[]>(capacity_);
}

size_t ChunkedFile::Fill(size_t min_bytes) {
  if (available() >= min_bytes || eof_) return available();
  if (begin_ > 0) {
    std::memmove(buffer_.get(), buffer_.get() + begin_, available());
    end_ -= begin_;
    begin_ = 0;
  }
  if (capacity_ < min_bytes) {
    const size_t capacity = std::max(min_bytes, 2 * capacity_);
    auto larger = std::make_unique_for_overwrite<char[]>(capacity);
    std::memcpy(larger.get(), buffer_.get(), end_);
    buffer_ = std::move(larger);
    capacity_ = capacity;
  }
  while (end_ < min_bytes && !eof_) {
    const size_t n = std::fread(buffer_.get() + end_, 1, capacity_ - end_, file_.get());
    if (n == 0) {
      if (std::ferror(file_.get())) {
        Fail("{}: read error at byte {}: {}", path_.string(), offset_ + available(),
             std::strerror(errno));
      }
      eof_ = true;
    }
    end_ += n;
  }
  return available();
}

void ChunkedFile::Seek(uint64_t offset) {
  if (fseeko(file_.get(), static_cast<off_t>(offset), SEEK_SET) != 0) {
    Fail("{}: cannot seek to byte {}: {}", path_.string(), offset, std::strerror(errno));
  }
  begin_ = end_ = 0;
  offset_ = offset;
  eof_ = false;
}

// --- Text --------------------------------------------------------------------------------------

void SplitWhitespace(std::string_view line, std::vector<std::string_view>& tokens) {
  tokens.clear();
  size_t i = 0;
  const size_t n = line.size();
  while (i < n) {
    while (i < n && IsSpace(line[i])) ++i;
    if (i >= n) break;
    const size_t start = i;
    while (i < n && !IsSpace(line[i])) ++i;
    tokens.push_back(line.substr(start, i - start));
  }
}

// --- Geometry ----------------------------------------------------------------------------------

std::optional<Eigen::Quaterniond> NormalizedQuaternion(double w, double x, double y, double z) {
  if (!AllFinite({w, x, y, z})) return std::nullopt;
  const double norm = std::sqrt(w * w + x * x + y * y + z * z);
  if (!std::isfinite(norm) || norm < 1e-12) return std::nullopt;
  return Eigen::Quaterniond(w / norm, x / norm, y / norm, z / norm);
}

std::optional<Eigen::Quaterniond> QuaternionFromRotationMatrix(const Eigen::Matrix3d& r) {
  if (!r.allFinite()) return std::nullopt;
  const double off = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (off > 1e-5 || r.determinant() <= 0) return std::nullopt;
  Eigen::Quaterniond q(r);
  q.normalize();
  return q;
}

Eigen::Quaterniond QuaternionFromAxisAngle(const Eigen::Vector3d& axis_angle) {
  const double angle = axis_angle.norm();
  if (angle < 1e-300) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis_angle / angle));
}

}  // namespace geolift::ingest::sfm_internal
