// A COLMAP binary model: cameras.bin, images.bin and points3D.bin, in that order in the input,
// separated by kPartSeparator.
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"
#include "tests/fuzz/sfm_fuzz.h"

GEOLIFT_FUZZ_TARGET(colmap_binary) {
  using namespace geolift::fuzz;
  const auto parts = SplitParts(input, 3);
  const auto dir = FreshDir("colmap_binary");
  WriteInput(dir, "cameras.bin", parts[0]);
  WriteInput(dir, "images.bin", parts[1]);
  WriteInput(dir, "points3D.bin", parts[2]);
  RunParser([&] { ReadAllOf(dir, geolift::ingest::SfmFormat::kColmap); });
}
