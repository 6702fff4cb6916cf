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

# Ray-casting speed on a lifted model from the database (issue 5): bench/run_render_bench.sh.
add_executable(geolift-bench-render render_bench.cc)
target_link_libraries(geolift-bench-render
  PRIVATE geolift_query geolift_sql embree TBB::tbb CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)
target_compile_definitions(geolift-bench-render PRIVATE GEOLIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
geolift_set_warnings(geolift-bench-render)

# What the render benchmark's optimisations rely on: reused maps, files without fsync, the
# completeness check of a context folder.
geolift_add_test(render_bench_test
  SOURCES render_bench_test.cc
  DEPS geolift_query geolift_core
  LABELS unit)

# Loading a reconstruction's point descriptors, packed blocks against a row per point (issue 15).
add_executable(geolift-bench-descriptors descriptor_bench.cc)
target_link_libraries(geolift-bench-descriptors PRIVATE geolift_sql fmt::fmt)
geolift_set_warnings(geolift-bench-descriptors)

# Synthetic photos (issue 15): render speed, SIFT speed and matches between views:
# bench/run_synth_photos_bench.sh. COLMAP on the same photos: bench/build_synth_colmap.sh.
if(GEOLIFT_BUILD_TESTS)
  add_executable(geolift-bench-synth-photos synth_photos_bench.cc)
  target_link_libraries(geolift-bench-synth-photos
    PRIVATE geolift_synth_photos geolift_ingest opencv_imgcodecs nlohmann_json::nlohmann_json fmt::fmt)
  geolift_set_warnings(geolift-bench-synth-photos)
endif()

# The seg-context stack's speed on one frame's maps (issue 16): bench/run_seg_context_bench.sh.
add_executable(geolift-bench-seg-context seg_context_bench.cc)
target_link_libraries(geolift-bench-seg-context PRIVATE geolift_segment CLI11::CLI11 fmt::fmt)
geolift_set_warnings(geolift-bench-seg-context)
