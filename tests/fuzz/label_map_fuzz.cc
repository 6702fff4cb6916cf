// A label map (`geolift ingest gis --label-map`), flat or structured.
#include "ingest/label_map.h"
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"

GEOLIFT_FUZZ_TARGET(label_map) {
  using namespace geolift::fuzz;
  const auto path = WriteInput(FreshDir("label_map"), "labels.yaml", input);
  RunParser([&] { geolift::ingest::LabelMap::Load(path).ExtraLabels(); });
}
