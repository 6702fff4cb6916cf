// A ground-control-point CSV (`geolift align --gcp`), and the same bytes as a GPS CSV (`--gps`).
#include "ingest/align.h"
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_target.h"

GEOLIFT_FUZZ_TARGET(gcp_csv) {
  using namespace geolift::fuzz;
  const auto path = WriteInput(FreshDir("gcp_csv"), "gcp.csv", input);
  RunParser([&] { geolift::ingest::ReadGcpCsv(path); });
  RunParser([&] { geolift::ingest::ReadGpsCsv(path); });
}
