// Writes the same N synthetic SfM-like points three ways, for the ingest benchmark:
//   OUT.ply  binary little-endian PLY (x, y, z double; red, green, blue uchar) for `geolift ingest
//   sfm` OUT.csv  CSV of the columns geolift's point partition receives (point_id,x,y,z,rgb) for
//   psql \copy OUT.bin  PostgreSQL binary COPY of the same columns for psql \copy (FORMAT binary)
// Usage: geolift-bench-points N OUT
#include <fmt/format.h>

#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace {

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

File Open(const std::string& path) {
  File f(std::fopen(path.c_str(), "wb"));
  if (!f) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(1);
  }
  return f;
}

template <typename T>
void Be(std::string& out, T v) {
  if constexpr (sizeof(T) == 2) v = std::bit_cast<T>(__builtin_bswap16(std::bit_cast<uint16_t>(v)));
  if constexpr (sizeof(T) == 4) v = std::bit_cast<T>(__builtin_bswap32(std::bit_cast<uint32_t>(v)));
  if constexpr (sizeof(T) == 8) v = std::bit_cast<T>(__builtin_bswap64(std::bit_cast<uint64_t>(v)));
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s N OUT\n", argv[0]);
    return 2;
  }
  const int64_t n = std::atoll(argv[1]);
  const std::string out = argv[2];
  File ply = Open(out + ".ply"), csv = Open(out + ".csv"), bin = Open(out + ".bin");
  fmt::print(ply.get(),
             "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\n"
             "property double y\nproperty double z\nproperty uchar red\nproperty uchar green\n"
             "property uchar blue\nend_header\n",
             n);
  std::string header("PGCOPY\n\377\r\n\0", 11);
  Be<int32_t>(header, 0);
  Be<int32_t>(header, 0);
  std::fwrite(header.data(), 1, header.size(), bin.get());

  std::mt19937_64 rng(42);
  std::string ply_buf, csv_buf, bin_buf;
  for (int64_t i = 0; i < n; ++i) {
    // A campus-sized cloud in a local frame: 500 m x 500 m x 40 m.
    const double x = (rng() >> 11) * 0x1.0p-53 * 500.0;
    const double y = (rng() >> 11) * 0x1.0p-53 * 500.0;
    const double z = (rng() >> 11) * 0x1.0p-53 * 40.0;
    const uint64_t c = rng();
    const uint8_t r = c & 255, g = (c >> 8) & 255, b = (c >> 16) & 255;
    ply_buf.append(reinterpret_cast<const char*>(&x), 8);
    ply_buf.append(reinterpret_cast<const char*>(&y), 8);
    ply_buf.append(reinterpret_cast<const char*>(&z), 8);
    ply_buf.push_back(static_cast<char>(r));
    ply_buf.push_back(static_cast<char>(g));
    ply_buf.push_back(static_cast<char>(b));
    const int32_t rgb = (r << 16) | (g << 8) | b;
    csv_buf += fmt::format("{},{},{},{},{}\n", i, x, y, z, rgb);
    Be<int16_t>(bin_buf, 5);
    Be<int32_t>(bin_buf, 8);
    Be<int64_t>(bin_buf, i);
    for (double v : {x, y, z}) {
      Be<int32_t>(bin_buf, 8);
      Be<double>(bin_buf, v);
    }
    Be<int32_t>(bin_buf, 4);
    Be<int32_t>(bin_buf, rgb);
    if (ply_buf.size() > (1 << 22)) {
      std::fwrite(ply_buf.data(), 1, ply_buf.size(), ply.get());
      std::fwrite(csv_buf.data(), 1, csv_buf.size(), csv.get());
      std::fwrite(bin_buf.data(), 1, bin_buf.size(), bin.get());
      ply_buf.clear();
      csv_buf.clear();
      bin_buf.clear();
    }
  }
  Be<int16_t>(bin_buf, -1);
  std::fwrite(ply_buf.data(), 1, ply_buf.size(), ply.get());
  std::fwrite(csv_buf.data(), 1, csv_buf.size(), csv.get());
  std::fwrite(bin_buf.data(), 1, bin_buf.size(), bin.get());
  return 0;
}
