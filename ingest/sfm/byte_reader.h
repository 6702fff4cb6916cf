// Bounds-checked little-endian decoding of binary files held in memory (COLMAP .bin, LAS headers),
// and unchecked load helpers for the hot loops of the streaming readers (PLY, LAS).
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>

#include "core/error.h"

namespace geolift::ingest::sfm_internal {

template <typename T>
inline T ByteSwap(T value) {
  static_assert(std::is_trivially_copyable_v<T>);
  if constexpr (sizeof(T) == 1) {
    return value;
  } else if constexpr (sizeof(T) == 2) {
    uint16_t u;
    std::memcpy(&u, &value, 2);
    u = __builtin_bswap16(u);
    std::memcpy(&value, &u, 2);
    return value;
  } else if constexpr (sizeof(T) == 4) {
    uint32_t u;
    std::memcpy(&u, &value, 4);
    u = __builtin_bswap32(u);
    std::memcpy(&value, &u, 4);
    return value;
  } else {
    static_assert(sizeof(T) == 8);
    uint64_t u;
    std::memcpy(&u, &value, 8);
    u = __builtin_bswap64(u);
    std::memcpy(&value, &u, 8);
    return value;
  }
}

// Reads a T stored little endian at `p` (no bounds check: the caller has checked).
template <typename T>
inline T LoadLittleEndian(const char* p) {
  T value;
  std::memcpy(&value, p, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) value = ByteSwap(value);
  return value;
}

template <typename T>
inline T LoadBigEndian(const char* p) {
  T value;
  std::memcpy(&value, p, sizeof(T));
  if constexpr (std::endian::native == std::endian::little) value = ByteSwap(value);
  return value;
}

// Sequential reader over `data` (the whole file). Every read checks the bytes remaining and fails
// with "FILE: byte OFFSET (RECORD INDEX): file ends inside the WHAT".
class ByteReader {
 public:
  ByteReader(std::string_view data, std::string file_label)
      : data_(data), file_(std::move(file_label)) {}

  uint64_t offset() const { return pos_; }
  uint64_t remaining() const { return data_.size() - pos_; }
  bool AtEnd() const { return pos_ == data_.size(); }
  const std::string& file() const { return file_; }

  // The record being decoded, named in error messages ("point 17"); kind must be a literal.
  void SetRecord(const char* kind, int64_t index) {
    record_kind_ = kind;
    record_index_ = index;
  }
  void ClearRecord() { record_kind_ = nullptr; }

  template <typename T>
  T Read(const char* what) {
    if (remaining() < sizeof(T)) FailTruncated(what);
    T value = LoadLittleEndian<T>(data_.data() + pos_);
    pos_ += sizeof(T);
    return value;
  }

  void Skip(uint64_t bytes, const char* what) {
    if (remaining() < bytes) FailTruncated(what);
    pos_ += bytes;
  }

  // A NUL-terminated string; fails when no NUL comes before the end of the file.
  std::string ReadCString(const char* what) {
    const size_t nul = data_.find('\0', pos_);
    if (nul == std::string_view::npos) {
      FailAt(pos_,
             fmt::format("the {} has no terminating NUL byte before the end of the file", what));
    }
    std::string s(data_.substr(pos_, nul - pos_));
    pos_ = nul + 1;
    return s;
  }

  // Checks, before anything is allocated, that `count` records of at least `min_bytes_each` bytes
  // fit in what is left of the file.
  void CheckCount(uint64_t count, uint64_t min_bytes_each, const char* what) const {
    if (min_bytes_each != 0 && count > remaining() / min_bytes_each) {
      FailAt(pos_, fmt::format("{} {} need at least {} bytes each but only {} bytes remain "
                               "(corrupt count or truncated file)",
                               count, what, min_bytes_each, remaining()));
    }
  }

  // "FILE: byte OFFSET (RECORD INDEX)".
  std::string Where(uint64_t offset) const {
    if (record_kind_ == nullptr) return fmt::format("{}: byte {}", file_, offset);
    return fmt::format("{}: byte {} ({} {})", file_, offset, record_kind_, record_index_);
  }

  [[noreturn]] void FailAt(uint64_t offset, std::string_view reason) const {
    Fail("{}: {}", Where(offset), reason);
  }

 private:
  [[noreturn]] void FailTruncated(const char* what) const {
    FailAt(pos_, fmt::format("file ends inside the {}", what));
  }

  std::string_view data_;
  std::string file_;
  uint64_t pos_ = 0;
  const char* record_kind_ = nullptr;
  int64_t record_index_ = 0;
};

}  // namespace geolift::ingest::sfm_internal
