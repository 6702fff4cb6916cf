#include "core/hash.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

#include "core/error.h"

namespace geolift {
namespace {

TEST(Hash, KnownXxh3Vectors) {
  // XXH3-128 of "" with seed 0 (xxHash's reference value, canonical big-endian form).
  EXPECT_EQ(ContentHashOfBytes(""), "xxh128:99aa06d3014798d86001c324468d497f");
  EXPECT_EQ(ContentHashOfBytes("abc"), ContentHashOfBytes("abc"));
  EXPECT_NE(ContentHashOfBytes("abc"), ContentHashOfBytes("abd"));
  EXPECT_EQ(ContentHashOfBytes("abc").size(), 7u + 32u);
}

TEST(Hash, FilesHashTheirContentAndBoundaries) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("geolift-hash-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  auto write = [&](const char* name, const std::string& text) {
    std::ofstream(dir / name, std::ios::binary) << text;
    return dir / name;
  };
  const auto a = write("a", "hello"), b = write("b", "world"), c = write("c", "hellow"),
             d = write("d", "orld");
  const std::string ab = ContentHashOfFiles({a, b});
  EXPECT_EQ(ab, ContentHashOfFiles({a, b})) << "deterministic";
  EXPECT_NE(ab, ContentHashOfFiles({b, a})) << "order matters";
  EXPECT_NE(ab, ContentHashOfFiles({c, d})) << "moving a byte between files changes the hash";
  write("b", "World");
  EXPECT_NE(ab, ContentHashOfFiles({a, b}));
  EXPECT_THROW(ContentHashOfFiles({dir / "missing"}), Error);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace geolift
