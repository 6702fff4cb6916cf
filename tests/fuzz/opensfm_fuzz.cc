// OpenSfM's reconstruction.json.
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"
#include "tests/fuzz/sfm_fuzz.h"

GEOLIFT_FUZZ_TARGET(opensfm) {
  using namespace geolift::fuzz;
  const auto path = WriteInput(FreshDir("opensfm"), "reconstruction.json", input);
  RunParser([&] { ReadAllOf(path, geolift::ingest::SfmFormat::kOpenSfm); });
}
