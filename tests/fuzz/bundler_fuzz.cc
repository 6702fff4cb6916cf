// Bundler: bundle.out, then list.txt (separated by kPartSeparator; without a separator there is no
// list.txt and the images are named by index).
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"
#include "tests/fuzz/sfm_fuzz.h"

GEOLIFT_FUZZ_TARGET(bundler) {
  using namespace geolift::fuzz;
  const auto dir = FreshDir("bundler") / "model";
  std::filesystem::create_directories(dir);
  const size_t separator = input.find(kPartSeparator);
  const auto path = WriteInput(dir, "bundle.out", input.substr(0, separator));
  if (separator != std::string_view::npos) {
    WriteInput(dir, "list.txt", input.substr(separator + kPartSeparator.size()));
  }
  RunParser([&] { ReadAllOf(path, geolift::ingest::SfmFormat::kBundler); });
}
