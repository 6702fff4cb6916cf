// A LAS point cloud (1.0 to 1.4, point formats 0 to 10).
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"
#include "tests/fuzz/sfm_fuzz.h"

GEOLIFT_FUZZ_TARGET(las) {
  using namespace geolift::fuzz;
  const auto path = WriteInput(FreshDir("las"), "cloud.las", input);
  RunParser([&] { ReadAllOf(path, geolift::ingest::SfmFormat::kLas); });
}
