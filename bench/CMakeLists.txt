# Benchmark helpers; the benchmarks themselves are the scripts beside this file.
add_executable(geolift-bench-points make_points.cc)
target_link_libraries(geolift-bench-points PRIVATE fmt::fmt)
geolift_set_warnings(geolift-bench-points)

add_executable(geolift-bench-read read_speed.cc)
target_link_libraries(geolift-bench-read PRIVATE geolift_ingest)
geolift_set_warnings(geolift-bench-read)
