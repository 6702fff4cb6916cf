// OpenMVG's sfm_data.json.
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"
#include "tests/fuzz/sfm_fuzz.h"

GEOLIFT_FUZZ_TARGET(openmvg) {
  using namespace geolift::fuzz;
  const auto path = WriteInput(FreshDir("openmvg"), "sfm_data.json", input);
  RunParser([&] { ReadAllOf(path, geolift::ingest::SfmFormat::kOpenMvg); });
}
