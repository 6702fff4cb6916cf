# Benchmark helpers; the benchmarks themselves are the scripts beside this file.
add_executable(geolift-bench-points make_points.cc)
target_link_libraries(geolift-bench-points PRIVATE fmt::fmt)
geolift_set_warnings(geolift-bench-points)

add_executable(geolift-bench-read read_speed.cc)
target_link_libraries(geolift-bench-read PRIVATE geolift_ingest)
geolift_set_warnings(geolift-bench-read)

# Quality measures of a CityJSON model against classified lidar (bench/delft_metrics.cc): the
# measures live in a small library shared with the test; the tool is the same source with main().
add_library(geolift_bench_delft_metrics STATIC delft_metrics.h delft_metrics.cc)
target_link_libraries(geolift_bench_delft_metrics
  PUBLIC geolift_ingest nlohmann_json::nlohmann_json fmt::fmt)
geolift_set_warnings(geolift_bench_delft_metrics)

add_executable(geolift-bench-delft-metrics delft_metrics.cc)
target_compile_definitions(geolift-bench-delft-metrics PRIVATE GEOLIFT_DELFT_METRICS_MAIN)
target_link_libraries(geolift-bench-delft-metrics
  PRIVATE geolift_ingest nlohmann_json::nlohmann_json fmt::fmt)
geolift_set_warnings(geolift-bench-delft-metrics)

geolift_add_test(delft_metrics_test
  SOURCES delft_metrics_test.cc
  DEPS geolift_bench_delft_metrics
  LABELS unit)
