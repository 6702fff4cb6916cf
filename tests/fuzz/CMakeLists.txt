# Fuzz targets, one per hand-written parser (README.md here). The ordinary build runs every target
# on its seeds and kept regressions (fuzz_replay_test); GEOLIFT_FUZZ=ON with clang builds one
# libFuzzer binary per target instead, with AddressSanitizer and UBSan (scripts/fuzz.sh, which
# replays the regressions there too).
set(GEOLIFT_FUZZ_TARGETS
  bundler camera_json colmap_binary colmap_text gcp_csv label_map las openmvg opensfm ply rules_yaml)

set(harness_sources fuzz_input.h fuzz_input.cc fuzz_target.h fuzz_target.cc sfm_fuzz.h sfm_fuzz.cc)

if(GEOLIFT_FUZZ)
  # The parsers and the core files they use, alone: a fuzz build compiles what it fuzzes and no
  # more, all of it instrumented.
  find_package(Boost 1.74 CONFIG REQUIRED)  # ingest/align.cc's distributions
  include(${PROJECT_SOURCE_DIR}/ingest/sfm/sources.cmake)
  list(TRANSFORM GEOLIFT_SFM_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/ingest/ OUTPUT_VARIABLE sfm_sources)
  set(core_sources labels.cc camera.cc camera_file.cc geometry.cc input_file.cc)
  list(TRANSFORM core_sources PREPEND ${PROJECT_SOURCE_DIR}/core/)
  # lift/rules.cc names the embedded default rules (as lift/CMakeLists.txt embeds them).
  set(default_rules_cc ${CMAKE_CURRENT_BINARY_DIR}/default_rules_data.cc)
  add_custom_command(
    OUTPUT ${default_rules_cc}
    COMMAND ${CMAKE_COMMAND} -DINPUT=${PROJECT_SOURCE_DIR}/lift/default_rules.yaml
            -DOUTPUT=${default_rules_cc} -DNAMESPACE=geolift::lift -DSYMBOL=kDefaultRulesYaml
            -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
    DEPENDS ${PROJECT_SOURCE_DIR}/lift/default_rules.yaml ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake)
  add_library(geolift_fuzz_parsers STATIC
    ${sfm_sources} ${core_sources} ${default_rules_cc}
    ${PROJECT_SOURCE_DIR}/ingest/label_map.cc ${PROJECT_SOURCE_DIR}/ingest/align.cc
    ${PROJECT_SOURCE_DIR}/lift/rules.cc ${harness_sources})
  target_include_directories(geolift_fuzz_parsers PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  target_link_libraries(geolift_fuzz_parsers PUBLIC fmt::fmt spdlog::spdlog Eigen3::Eigen
                        nlohmann_json::nlohmann_json yaml-cpp Boost::headers)
else()
  # The ordinary build: the harness on the project's own libraries (nothing compiled twice).
  add_library(geolift_fuzz_parsers STATIC ${harness_sources})
  target_include_directories(geolift_fuzz_parsers PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  target_link_libraries(geolift_fuzz_parsers PUBLIC geolift_ingest geolift_lift geolift_core)
endif()
geolift_set_warnings(geolift_fuzz_parsers)

if(GEOLIFT_FUZZ)
  foreach(target IN LISTS GEOLIFT_FUZZ_TARGETS)
    add_executable(fuzz_${target} ${target}_fuzz.cc libfuzzer_main.cc)
    target_link_libraries(fuzz_${target} PRIVATE geolift_fuzz_parsers)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    geolift_set_warnings(fuzz_${target})
  endforeach()
  add_custom_target(fuzz_all)
  list(TRANSFORM GEOLIFT_FUZZ_TARGETS PREPEND fuzz_ OUTPUT_VARIABLE fuzz_binaries)
  add_dependencies(fuzz_all ${fuzz_binaries})
  return()
endif()

if(NOT GEOLIFT_BUILD_TESTS)
  return()
endif()
list(TRANSFORM GEOLIFT_FUZZ_TARGETS APPEND _fuzz.cc OUTPUT_VARIABLE target_sources)
geolift_add_test(fuzz_replay_test
  SOURCES fuzz_replay_test.cc ${target_sources}
  DEPS geolift_fuzz_parsers
  LABELS unit fuzz)
