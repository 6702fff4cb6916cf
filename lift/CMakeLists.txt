# geolift_lift: procedural lifting of map features into 3D meshes, and the model writers.
# Writers list themselves in writers/sources.cmake.
include(${CMAKE_CURRENT_SOURCE_DIR}/writers/sources.cmake)

set(GEOLIFT_DEFAULT_RULES_CC ${CMAKE_CURRENT_BINARY_DIR}/default_rules_data.cc)
add_custom_command(
  OUTPUT ${GEOLIFT_DEFAULT_RULES_CC}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/default_rules.yaml
          -DOUTPUT=${GEOLIFT_DEFAULT_RULES_CC} -DNAMESPACE=geolift::lift -DSYMBOL=kDefaultRulesYaml
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/default_rules.yaml ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  COMMENT "Embedding the default lifting rules")

geolift_add_library(lift
  SOURCES model.h model.cc rules.h rules.cc triangulate.h triangulate.cc
          lifter.h lifter.cc lift_db.h lift_db.cc model_load.cc icp.h icp.cc ${GEOLIFT_DEFAULT_RULES_CC}
          # The lift's passes, in order (lifter.cc's LiftMeshes calls them), and what they share.
          points.h points.cc assign_rules.h assign_rules.cc overlay.h overlay.cc
          partition.h partition.cc point_sources.h point_sources.cc heights.h heights.cc
          stitching.h stitching.cc mesh_builder.h mesh_builder.cc
          stairs.h stairs.cc weld.h weld.cc meshes.h meshes.cc
          # A tile's share of a sharded lift (jobs/lift_jobs.h runs them).
          shard.h shard.cc
          ${GEOLIFT_WRITER_SOURCES}
  PUBLIC_DEPS geolift_sql geolift_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS CGAL::CGAL GEOS::geos_c yaml-cpp)

geolift_add_test(writers_test
  SOURCES ${GEOLIFT_WRITER_TEST_SOURCES}
  DEPS geolift_lift nlohmann_json::nlohmann_json
  LABELS unit)

geolift_add_test(lifter_test
  SOURCES lifter_test.cc
  DEPS geolift_lift
  LABELS unit)

geolift_add_test(overlay_test
  SOURCES overlay_test.cc
  DEPS geolift_lift
  LABELS unit)

# One test file per pass of the lift.
geolift_add_test(lift_passes_test
  SOURCES test_maps.h assign_rules_test.cc partition_test.cc heights_test.cc stitching_test.cc
          stairs_test.cc meshes_test.cc point_sources_test.cc
  DEPS geolift_lift
  LABELS unit)

geolift_add_test(icp_targets_test
  SOURCES icp_targets_test.cc
  DEPS geolift_lift
  LABELS unit)

geolift_add_test(weld_test
  SOURCES weld_test.cc
  DEPS geolift_lift
  LABELS unit)
