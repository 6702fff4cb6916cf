// Every fuzz target on its seed corpus (seeds/<target>/) and on the inputs that once crashed it
// (regressions/<target>/), in the ordinary build: a crash fails the test (scripts/fuzz.sh replays
// the same files under AddressSanitizer and UBSan).
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "tests/fuzz/fuzz_target.h"

namespace geolift::fuzz {
namespace {

namespace fs = std::filesystem;

const fs::path kFuzzDir = fs::path(GEOLIFT_SOURCE_DIR) / "tests" / "fuzz";

std::vector<fs::path> FilesIn(const fs::path& dir) {
  std::vector<fs::path> files;
  if (!fs::is_directory(dir)) return files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.is_regular_file()) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class FuzzReplay : public ::testing::TestWithParam<std::string> {};

TEST_P(FuzzReplay, SeedsAndRegressions) {
  const FuzzFunction target = Targets().at(GetParam());
  const std::vector<fs::path> seeds = FilesIn(kFuzzDir / "seeds" / GetParam());
  EXPECT_FALSE(seeds.empty()) << "no seed corpus in " << (kFuzzDir / "seeds" / GetParam());
  std::vector<fs::path> inputs = seeds;
  for (const fs::path& p : FilesIn(kFuzzDir / "regressions" / GetParam())) inputs.push_back(p);
  for (const fs::path& input : inputs) {
    SCOPED_TRACE(input.string());
    target(ReadBytes(input));
  }
}

std::vector<std::string> TargetNames() {
  std::vector<std::string> names;
  for (const auto& [name, function] : Targets()) names.push_back(name);
  return names;
}

INSTANTIATE_TEST_SUITE_P(Targets, FuzzReplay, ::testing::ValuesIn(TargetNames()),
                         [](const auto& info) { return info.param; });

TEST(FuzzTargets, OnePerParser) {
  const std::vector<std::string> expected = {
      "bundler", "camera_json", "colmap_binary", "colmap_text", "gcp_csv",   "label_map",
      "las",     "openmvg",     "opensfm",       "ply",         "rules_yaml"};
  EXPECT_EQ(TargetNames(), expected);
}

}  // namespace
}  // namespace geolift::fuzz
