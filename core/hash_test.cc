#include "core/hash.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <fstream>

#include "core/error.h"

namespace geolift {
namespace {

TEST(Hash, KnownSha256Vectors) {
  EXPECT_EQ(Sha256OfBytes(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256OfBytes("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Hash, FilesHashTheirContentAndBoundaries) {
  const auto dir = std::filesystem::temp_directory_path() / ("geolift-hash-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  auto write = [&](const char* name, const std::string& text) {
    std::ofstream(dir / name, std::ios::binary) << text;
    return dir / name;
  };
  const auto a = write("a", "hello"), b = write("b", "world"), c = write("c", "hellow"), d = write("d", "orld");
  const std::string ab = Sha256OfFiles({a, b});
  EXPECT_EQ(ab, Sha256OfFiles({a, b})) << "deterministic";
  EXPECT_NE(ab, Sha256OfFiles({b, a})) << "order matters";
  EXPECT_NE(ab, Sha256OfFiles({c, d})) << "moving a byte between files changes the hash";
  write("b", "World");
  EXPECT_NE(ab, Sha256OfFiles({a, b}));
  EXPECT_THROW(Sha256OfFiles({dir / "missing"}), Error);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace geolift
