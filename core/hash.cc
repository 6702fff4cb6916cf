#include "core/hash.h"

#include <xxhash.h>

#include <cstdio>
#include <memory>

#include "core/error.h"

namespace geolift {
namespace {

struct StateDeleter {
  void operator()(XXH3_state_t* state) const { XXH3_freeState(state); }
};
struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

class Hasher {
 public:
  Hasher() : state_(XXH3_createState()) {
    if (!state_ || XXH3_128bits_reset(state_.get()) != XXH_OK)
      Fail("cannot initialise the content hash");
  }
  void Update(const void* data, size_t size) { XXH3_128bits_update(state_.get(), data, size); }
  std::string HexDigest() {
    XXH128_canonical_t canonical;
    XXH128_canonicalFromHash(&canonical, XXH3_128bits_digest(state_.get()));
    static constexpr char kHex[] = "0123456789abcdef";
    std::string out = "xxh128:";
    for (unsigned char byte : canonical.digest) {
      out.push_back(kHex[byte >> 4]);
      out.push_back(kHex[byte & 15]);
    }
    return out;
  }

 private:
  std::unique_ptr<XXH3_state_t, StateDeleter> state_;
};

}  // namespace

std::string ContentHashOfFiles(const std::vector<std::filesystem::path>& files) {
  Hasher hasher;
  std::vector<char> buffer(1 << 20);
  for (const auto& path : files) {
    std::unique_ptr<std::FILE, FileCloser> f(std::fopen(path.c_str(), "rb"));
    if (!f) Fail("{}: cannot be read", path.string());
    std::error_code ec;
    const uint64_t size = std::filesystem::file_size(path, ec);
    hasher.Update(&size, sizeof(size));
    size_t n;
    while ((n = std::fread(buffer.data(), 1, buffer.size(), f.get())) > 0)
      hasher.Update(buffer.data(), n);
    if (std::ferror(f.get())) Fail("{}: read error", path.string());
  }
  return hasher.HexDigest();
}

std::string ContentHashOfBytes(std::string_view bytes) {
  Hasher hasher;
  hasher.Update(bytes.data(), bytes.size());
  return hasher.HexDigest();
}

}  // namespace geolift
