#include "core/hash.h"

#include <openssl/evp.h>

#include <array>
#include <cstdio>
#include <memory>

#include "core/error.h"

namespace geolift {
namespace {

struct MdCtxDeleter {
  void operator()(EVP_MD_CTX* ctx) const { EVP_MD_CTX_free(ctx); }
};
struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

class Sha256 {
 public:
  Sha256() : ctx_(EVP_MD_CTX_new()) {
    if (!ctx_ || EVP_DigestInit_ex(ctx_.get(), EVP_sha256(), nullptr) != 1) {
      Fail("cannot initialise SHA-256");
    }
  }
  void Update(const void* data, size_t size) { EVP_DigestUpdate(ctx_.get(), data, size); }
  std::string HexDigest() {
    std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
    unsigned int size = 0;
    EVP_DigestFinal_ex(ctx_.get(), digest.data(), &size);
    static constexpr char kHex[] = "0123456789abcdef";
    std::string out;
    for (unsigned int i = 0; i < size; ++i) {
      out.push_back(kHex[digest[i] >> 4]);
      out.push_back(kHex[digest[i] & 15]);
    }
    return out;
  }

 private:
  std::unique_ptr<EVP_MD_CTX, MdCtxDeleter> ctx_;
};

}  // namespace

std::string Sha256OfFiles(const std::vector<std::filesystem::path>& files) {
  Sha256 sha;
  std::vector<char> buffer(1 << 20);
  for (const auto& path : files) {
    std::unique_ptr<std::FILE, FileCloser> f(std::fopen(path.c_str(), "rb"));
    if (!f) Fail("{}: cannot be read", path.string());
    std::error_code ec;
    const uint64_t size = std::filesystem::file_size(path, ec);
    sha.Update(&size, sizeof(size));
    size_t n;
    while ((n = std::fread(buffer.data(), 1, buffer.size(), f.get())) > 0) sha.Update(buffer.data(), n);
    if (std::ferror(f.get())) Fail("{}: read error", path.string());
  }
  return sha.HexDigest();
}

std::string Sha256OfBytes(std::string_view bytes) {
  Sha256 sha;
  sha.Update(bytes.data(), bytes.size());
  return sha.HexDigest();
}

}  // namespace geolift
