// A camera file (core/camera_file.h), read as `geolift image add` and `geolift render` read it.
#include "core/camera_file.h"
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"

GEOLIFT_FUZZ_TARGET(camera_json) {
  using namespace geolift::fuzz;
  const auto path = WriteInput(FreshDir("camera_json"), "camera.json", input);
  RunParser([&] { geolift::ReadCameraFile(path); });
}
