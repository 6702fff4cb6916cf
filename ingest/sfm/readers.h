// Private to ingest/sfm: one reader per format, and what they share (file access, number parsing,
// rotation checks, a chunked file for the streaming point-cloud readers).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "core/error.h"
#include "ingest/sfm/reconstruction.h"

namespace geolift::ingest::sfm_internal {

namespace fs = std::filesystem;

// --- Readers (one file each) -------------------------------------------------------------------

// `model_dir` holds cameras/images/points3D as .bin or .txt (binary preferred).
Reconstruction ReadColmap(const fs::path& model_dir);
Reconstruction ReadOpenMvg(const fs::path& sfm_data_json);
Reconstruction ReadOpenSfm(const fs::path& reconstruction_json);
Reconstruction ReadBundler(const fs::path& bundle_out);
Reconstruction ReadPly(const fs::path& ply_file);
Reconstruction ReadLas(const fs::path& las_file);

// --- COLMAP model lookup (shared by detection and the reader) ----------------------------------

struct ColmapModelFiles {
  fs::path dir;
  bool binary = false;
};
// The model directly in `dir`: all three .bin files (preferred) or all three .txt files; nullopt
// when `dir` has neither complete set.
std::optional<ColmapModelFiles> FindColmapModelIn(const fs::path& dir);
// The model in `dir`, or in exactly one subfolder up to two levels down (sparse/0); fails naming
// the candidates when there are several, and nullopt when there is none.
std::optional<ColmapModelFiles> FindColmapModel(const fs::path& dir);

// --- Files -------------------------------------------------------------------------------------

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using UniqueFile = std::unique_ptr<std::FILE, FileCloser>;

// Opens for binary reading; fails naming the path and the system's reason.
UniqueFile OpenFile(const fs::path& path);
// The whole file; fails on a read error.
std::string ReadWholeFile(const fs::path& path);
// At most `max_bytes` from the start of the file.
std::string ReadFilePrefix(const fs::path& path, size_t max_bytes);
// "it starts with \"PK\x03\x04...\"" (the first 16 bytes, non-printable ones escaped) or "it is
// empty", for "X: not a LAS file (...)" messages.
std::string DescribeStart(std::string_view bytes);

// Sequential reads through a buffer of a few MB, for files that must not be loaded whole.
class ChunkedFile {
 public:
  explicit ChunkedFile(const fs::path& path, size_t chunk_bytes = 4 << 20);

  // Makes at least `min_bytes` available at data() unless the file ends first; reads a whole
  // chunk when it reads at all. Returns available().
  size_t Fill(size_t min_bytes);
  const char* data() const { return buffer_.get() + begin_; }
  size_t available() const { return end_ - begin_; }
  void Consume(size_t bytes) {
    begin_ += bytes;
    offset_ += bytes;
  }
  // The file offset of data().
  uint64_t offset() const { return offset_; }
  uint64_t size() const { return size_; }
  // Drops the buffer and continues at `offset`.
  void Seek(uint64_t offset);
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
  UniqueFile file_;
  std::unique_ptr<char[]> buffer_;  // not zero-filled
  size_t capacity_ = 0;
  size_t begin_ = 0;
  size_t end_ = 0;
  uint64_t offset_ = 0;
  uint64_t size_ = 0;
  bool eof_ = false;
};

// --- Text --------------------------------------------------------------------------------------

inline bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v';
}

inline std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// Splits on runs of whitespace into `tokens` (cleared first).
void SplitWhitespace(std::string_view line, std::vector<std::string_view>& tokens);

// Parses the whole token as a number (a leading '+' is accepted); false on anything else.
template <typename T>
bool ParseNumber(std::string_view token, T& value) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  return ec == std::errc() && end == token.data() + token.size();
}

// Iterates over the lines of a text held in memory, counting line numbers from 1.
class TextLines {
 public:
  explicit TextLines(std::string_view text) : text_(text) {}
  // The next raw line (without its '\n'); false at the end.
  bool Next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    const size_t nl = text_.find('\n', pos_);
    const size_t end = nl == std::string_view::npos ? text_.size() : nl;
    line = text_.substr(pos_, end - pos_);
    pos_ = nl == std::string_view::npos ? text_.size() : nl + 1;
    ++line_number_;
    return true;
  }
  // The next line that is neither blank nor a '#' comment, trimmed.
  bool NextContent(std::string_view& line) {
    while (Next(line)) {
      line = Trim(line);
      if (!line.empty() && line.front() != '#') return true;
    }
    return false;
  }
  int64_t line_number() const { return line_number_; }

 private:
  std::string_view text_;
  size_t pos_ = 0;
  int64_t line_number_ = 0;
};

// --- Geometry ----------------------------------------------------------------------------------

inline bool AllFinite(std::initializer_list<double> values) {
  for (double v : values) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

// The unit quaternion w,x,y,z normalised; nullopt when a component is not finite or the norm is
// too small to normalise.
std::optional<Eigen::Quaterniond> NormalizedQuaternion(double w, double x, double y, double z);

// The rotation `r` as a unit quaternion; nullopt when `r` is not finite or not a rotation matrix
// (orthonormal within 1e-5, determinant +1; the result is re-normalised).
std::optional<Eigen::Quaterniond> QuaternionFromRotationMatrix(const Eigen::Matrix3d& r);

// The rotation of an axis-angle vector (direction = axis, norm = angle in radians).
Eigen::Quaterniond QuaternionFromAxisAngle(const Eigen::Vector3d& axis_angle);

// "1e-3" style for messages, short but exact enough.
inline std::string Num(double v) { return fmt::format("{}", v); }

}  // namespace geolift::ingest::sfm_internal
