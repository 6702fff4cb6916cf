# Synthetic campus generator: owned by tests/synth.
# geolift_synth: scenes with exact ground truth (map polygons, posed cameras, observed points) and
# their writers; geolift-synth: the command that writes one to a folder; synth_test: its tests.
add_library(geolift_synth STATIC synthetic_campus.h synthetic_campus.cc synthetic_campus_io.cc)
target_include_directories(geolift_synth PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geolift_synth
  PUBLIC geolift_core Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt Threads::Threads)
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

# geolift_synth_score: a pipeline run scored against a scene's exact truth (issue 12's acceptance);
# geolift-synth-score: the same from the command line, for bench/run_truth_campus.sh.
add_library(geolift_synth_score STATIC synth_score.h synth_score.cc)
target_link_libraries(geolift_synth_score
  PUBLIC geolift_synth geolift_sql geolift_query nlohmann_json::nlohmann_json fmt::fmt)
geolift_set_warnings(geolift_synth_score)

add_executable(geolift-synth-score synth_score_main.cc)
target_link_libraries(geolift-synth-score PRIVATE geolift_synth_score)
geolift_set_warnings(geolift-synth-score)
