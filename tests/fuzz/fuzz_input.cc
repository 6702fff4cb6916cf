#include "tests/fuzz/fuzz_input.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <system_error>

#include "core/error.h"

namespace geolift::fuzz {

namespace fs = std::filesystem;

std::vector<std::string_view> SplitParts(std::string_view input, size_t count) {
  std::vector<std::string_view> parts;
  while (parts.size() + 1 < count) {
    const size_t at = input.find(kPartSeparator);
    if (at == std::string_view::npos) break;
    parts.push_back(input.substr(0, at));
    input.remove_prefix(at + kPartSeparator.size());
  }
  parts.push_back(input);
  parts.resize(count);
  return parts;
}

namespace {

fs::path ProcessDir() {
  static const fs::path dir = [] {
    std::error_code ec;
    const fs::path base =
        fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    return base / ("geolift-fuzz-" + std::to_string(::getpid()));
  }();
  return dir;
}

// Removes a directory when the process exits normally (it holds its own copy of the path: statics
// are destroyed in reverse order of construction).
struct RemovedAtExit {
  fs::path dir;
  ~RemovedAtExit() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

bool EnvIsOne(const char* name) {
  const char* value = std::getenv(name);
  return value != nullptr && std::string_view(value) == "1";
}

}  // namespace

fs::path FreshDir(const std::string& target) {
  static const RemovedAtExit cleanup{ProcessDir()};
  const fs::path dir = ProcessDir() / target;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

fs::path WriteInput(const fs::path& dir, const std::string& name, std::string_view bytes) {
  const fs::path path = dir / name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) {
    std::fprintf(stderr, "geolift fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
  return path;
}

void RunParser(const std::function<void()>& parse) {
  try {
    parse();
  } catch (const Error& e) {
    // The expected answer to bad input.
    if (EnvIsOne("GEOLIFT_FUZZ_VERBOSE")) std::fprintf(stderr, "geolift fuzz: %s\n", e.what());
  } catch (const std::exception& e) {
    if (EnvIsOne("GEOLIFT_FUZZ_VERBOSE"))
      std::fprintf(stderr, "geolift fuzz: other: %s\n", e.what());
    if (!EnvIsOne("GEOLIFT_FUZZ_STRICT")) return;
    std::fprintf(stderr, "geolift fuzz: an exception other than geolift::Error: %s\n", e.what());
    std::abort();
  }
}

}  // namespace geolift::fuzz
