// A COLMAP text model: cameras.txt, images.txt and points3D.txt, in that order in the input,
// separated by kPartSeparator.
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"
#include "tests/fuzz/sfm_fuzz.h"

GEOLIFT_FUZZ_TARGET(colmap_text) {
  using namespace geolift::fuzz;
  const auto parts = SplitParts(input, 3);
  const auto dir = FreshDir("colmap_text");
  WriteInput(dir, "cameras.txt", parts[0]);
  WriteInput(dir, "images.txt", parts[1]);
  WriteInput(dir, "points3D.txt", parts[2]);
  RunParser([&] { ReadAllOf(dir, geolift::ingest::SfmFormat::kColmap); });
}
