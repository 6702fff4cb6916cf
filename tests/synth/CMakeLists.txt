# Synthetic campus generator: owned by tests/synth.
# geolift_synth: scenes with exact ground truth (map polygons, posed cameras, observed points) and
# their writers; geolift-synth: the command that writes one to a folder; synth_test: its tests.
add_library(geolift_synth STATIC synthetic_campus.h synthetic_campus.cc synthetic_campus_io.cc)
target_include_directories(geolift_synth PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geolift_synth
  PUBLIC geolift_core Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
geolift_set_warnings(geolift_synth)

add_executable(geolift-synth synth_main.cc)
target_link_libraries(geolift-synth PRIVATE geolift_synth geolift_core)
geolift_set_warnings(geolift-synth)

geolift_add_test(synth_test
  SOURCES synthetic_campus_test.cc
  DEPS geolift_synth nlohmann_json::nlohmann_json
  LABELS unit)
if(TARGET synth_test)
  add_dependencies(synth_test geolift-synth)  # SynthCommandTest runs it
endif()
