// A PLY point cloud (ASCII or binary, either byte order).
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"
#include "tests/fuzz/sfm_fuzz.h"

GEOLIFT_FUZZ_TARGET(ply) {
  using namespace geolift::fuzz;
  const auto path = WriteInput(FreshDir("ply"), "cloud.ply", input);
  RunParser([&] { ReadAllOf(path, geolift::ingest::SfmFormat::kPly); });
}
