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
#include <functional>
#include <nlohmann/json.hpp>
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

// Rewrites `path` `iterations` times with a few random bytes of `original` (within its first
// `region` bytes; 0: anywhere) replaced, with a fixed seed, and reads `read_path` fully each time:
// the reader may accept the input or throw geolift::Error, but any other exception (or a crash,
// under the sanitizers) fails the test. Returns how many reads failed.
inline int FuzzBytes(const fs::path& path, const std::string& original, int iterations,
                     const fs::path& read_path, SfmFormat format, size_t region = 0) {
  uint32_t state = 12345;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return state >> 8;
  };
  const size_t span = region == 0 ? original.size() : std::min(region, original.size());
  int errors = 0;
  for (int i = 0; i < iterations && span > 0; ++i) {
    std::string data = original;
    const int flips = 1 + static_cast<int>(next() % 4);
    for (int f = 0; f < flips; ++f) data[next() % span] = static_cast<char>(next() & 0xff);
    WriteFile(path, data);
    try {
      ReadFully(read_path, format);
    } catch (const geolift::Error&) {
      ++errors;
    }
  }
  WriteFile(path, original);
  return errors;
}

// Like FuzzBytes for JSON formats: replaces random nodes of `doc` (objects, arrays and leaves) by
// values of other types or removes object members, writes it to `path` and reads it.
inline int FuzzJson(const nlohmann::json& doc, const fs::path& path, int iterations,
                    SfmFormat format) {
  using Json = nlohmann::json;
  std::vector<Json::json_pointer> nodes;
  std::function<void(const Json&, const Json::json_pointer&)> collect =
      [&](const Json& j, const Json::json_pointer& at) {
        nodes.push_back(at);
        if (j.is_object()) {
          for (const auto& [key, value] : j.items()) collect(value, at / key);
        } else if (j.is_array()) {
          for (size_t i = 0; i < j.size(); ++i) collect(j[i], at / i);
        }
      };
  collect(doc, Json::json_pointer());
  const Json replacements[] = {
      nullptr, "text", -1, 4294967295u, 1e300, Json::array(), Json::object(), Json::array({1, 2}),
      true,    0.5};
  uint32_t state = 777;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return state >> 8;
  };
  int errors = 0;
  for (int i = 0; i < iterations; ++i) {
    Json mutated = doc;
    const Json::json_pointer& at = nodes[1 + next() % (nodes.size() - 1)];
    if (next() % 4 == 0 && mutated.at(at.parent_pointer()).is_object()) {
      mutated.at(at.parent_pointer()).erase(at.back());
    } else {
      mutated.at(at) = replacements[next() % std::size(replacements)];
    }
    WriteFile(path, mutated.dump());
    try {
      ReadFully(path, format);
    } catch (const geolift::Error&) {
      ++errors;
    }
  }
  return errors;
}

}  // namespace geolift::ingest::test
