#include "core/input_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>

#include "core/error.h"

namespace geolift {
namespace {

const char* KindOf(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO (named pipe)";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}

struct stat StatOrFail(const std::filesystem::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    Fail("{}: cannot be read: {}", path.string(), std::strerror(errno));
  return st;
}

// The length of the UTF-8 sequence starting at text[i], or 0 when it is malformed.
size_t SequenceLength(std::string_view text, size_t i) {
  const auto byte = [&](size_t k) { return static_cast<unsigned char>(text[k]); };
  const unsigned char c = byte(i);
  if (c < 0x80) return 1;
  size_t n = 0;
  uint32_t cp = 0;
  if ((c & 0xE0) == 0xC0) {
    n = 2;
    cp = c & 0x1F;
  } else if ((c & 0xF0) == 0xE0) {
    n = 3;
    cp = c & 0x0F;
  } else if ((c & 0xF8) == 0xF0) {
    n = 4;
    cp = c & 0x07;
  } else {
    return 0;
  }
  if (i + n > text.size()) return 0;
  for (size_t k = 1; k < n; ++k) {
    if ((byte(i + k) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (byte(i + k) & 0x3F);
  }
  static const uint32_t kMinimum[5] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < kMinimum[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return n;
}

// The offset of the first malformed byte, or npos.
size_t FirstInvalidByte(std::string_view text) {
  for (size_t i = 0; i < text.size();) {
    const size_t n = SequenceLength(text, i);
    if (n == 0) return i;
    i += n;
  }
  return std::string_view::npos;
}

}  // namespace

void RequireRegularFile(const std::filesystem::path& path) {
  const struct stat st = StatOrFail(path);
  if (!S_ISREG(st.st_mode))
    Fail("{}: is {}; give a regular file", path.string(), KindOf(st.st_mode));
}

void RequireRegularFileOrDirectory(const std::filesystem::path& path) {
  const struct stat st = StatOrFail(path);
  if (!S_ISREG(st.st_mode) && !S_ISDIR(st.st_mode))
    Fail("{}: is {}; give a regular file or a directory", path.string(), KindOf(st.st_mode));
}

std::string ReadTextFile(const std::filesystem::path& path) {
  RequireRegularFile(path);
  // O_NONBLOCK: should the file have been swapped for a FIFO since the check, open does not wait.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) Fail("{}: cannot be opened: {}", path.string(), std::strerror(errno));
  std::string data;
  char buffer[1 << 16];
  while (true) {
    const ssize_t n = ::read(fd, buffer, sizeof(buffer));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int error = errno;
      ::close(fd);
      Fail("{}: read error: {}", path.string(), std::strerror(error));
    }
    if (n == 0) break;
    data.append(buffer, static_cast<size_t>(n));
  }
  ::close(fd);
  const std::string_view body = StripUtf8Bom(data);
  return std::string(body);
}

std::string_view StripUtf8Bom(std::string_view text) {
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  return text;
}

bool IsValidUtf8(std::string_view text) { return FirstInvalidByte(text) == std::string_view::npos; }

void CheckUtf8Text(std::string_view text, std::string_view what, std::string_view where) {
  const size_t bad = FirstInvalidByte(text);
  if (bad != std::string_view::npos)
    Fail("{}: {} is not valid UTF-8 (byte {} of it)", where, what, bad + 1);
  const size_t nul = text.find('\0');
  if (nul != std::string_view::npos)
    Fail("{}: {} holds a NUL character (byte {} of it)", where, what, nul + 1);
}

}  // namespace geolift
