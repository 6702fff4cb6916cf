// Helpers for the SfM reader tests: a temporary directory per test, file writing, a little-endian
// / big-endian byte encoder, and draining a PointSource.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "core/error.h"
#include "ingest/sfm/reconstruction.h"

namespace geolift::ingest::test {

namespace fs = std::filesystem;

// A fresh directory under the system's temp directory, removed with everything in it.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "none";
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    path_ = fs::temp_directory_path() / ("geolift_sfm_" + name + "_" + std::to_string(::getpid()) +
                                         "_" + std::to_string(counter++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

inline void WriteFile(const fs::path& path, std::string_view data) {
  fs::create_directories(path.parent_path());
  // A new file rather than a truncated one: ext4 flushes files rewritten after truncation to disk
  // on close (auto_da_alloc), which makes the cut-at-every-offset loops crawl.
  fs::remove(path);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(data.data(), static_cast<std::streamsize>(data.size()));
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

inline std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Appends values in little (default) or big endian order.
class Bytes {
 public:
  explicit Bytes(bool big_endian = false) : big_endian_(big_endian) {}

  template <typename T>
  Bytes& Put(T value) {
    char raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    const bool swap = big_endian_ != (std::endian::native == std::endian::big);
    if (swap) std::reverse(raw, raw + sizeof(T));
    data_.append(raw, sizeof(T));
    return *this;
  }
  Bytes& Append(std::string_view raw) {
    data_.append(raw);
    return *this;
  }
  // A string padded with NULs (or cut) to exactly `size` bytes.
  Bytes& Fixed(std::string_view s, size_t size) {
    std::string padded(s.substr(0, size));
    padded.resize(size, '\0');
    data_ += padded;
    return *this;
  }
  Bytes& Zeros(size_t n) {
    data_.append(n, '\0');
    return *this;
  }

  std::string& str() { return data_; }
  size_t size() const { return data_.size(); }

  // Overwrites the T at `offset` (little endian, or as configured).
  template <typename T>
  void PutAt(size_t offset, T value) {
    Bytes b(big_endian_);
    b.Put(value);
    data_.replace(offset, sizeof(T), b.str());
  }

 private:
  bool big_endian_;
  std::string data_;
};

// Every point of `source`, read in batches of `batch` to exercise batch boundaries.
inline std::vector<SfmPoint> ReadAllPoints(PointSource& source, size_t batch = 1000) {
  std::vector<SfmPoint> all, chunk;
  while (true) {
    chunk.clear();
    const size_t n = source.Read(chunk, batch);
    if (n == 0) break;
    EXPECT_EQ(n, chunk.size());
    all.insert(all.end(), chunk.begin(), chunk.end());
  }
  return all;
}

// The message of the geolift::Error that `f` throws; fails the test (and returns "") when `f`
// throws nothing.
template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const geolift::Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a geolift::Error";
  return "";
}

// Reads `path` fully (points included) so that every error surfaces.
inline Reconstruction ReadFully(const fs::path& path, SfmFormat format = SfmFormat::kAuto) {
  Reconstruction r = ReadReconstruction(path, format);
  if (r.points) {
    std::vector<SfmPoint> chunk;
    while (r.points->Read(chunk, 1 << 16) > 0) chunk.clear();
  }
  return r;
}

}  // namespace geolift::ingest::test
