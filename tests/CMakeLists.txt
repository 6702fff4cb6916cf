# Cross-module and database tests, the test harness (support/) and the synthetic scene generator
# (synth/).
add_subdirectory(synth)

add_library(geolift_test_support STATIC support/pg_test.h support/pg_test.cc support/lawn_map.h
            support/query_scene.h support/serve_process.h support/child_process.h
            support/serve_process.cc)
target_include_directories(geolift_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geolift_test_support PUBLIC geolift_sql geolift_core GTest::gtest nlohmann_json::nlohmann_json)
target_compile_definitions(geolift_test_support PUBLIC
  GEOLIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}" GEOLIFT_BINARY_DIR="${PROJECT_BINARY_DIR}")

# The shared PostGIS cluster: started once before the database tests, stopped after them.
add_test(NAME postgis_start COMMAND ${CMAKE_COMMAND} -E env GEOLIFT_HOME=${PROJECT_BINARY_DIR}/test-pg
         $<TARGET_FILE:geolift> db start)
set_tests_properties(postgis_start PROPERTIES FIXTURES_SETUP postgis TIMEOUT 300)
add_test(NAME postgis_stop COMMAND ${CMAKE_COMMAND} -E env GEOLIFT_HOME=${PROJECT_BINARY_DIR}/test-pg
         $<TARGET_FILE:geolift> db stop)
set_tests_properties(postgis_stop PROPERTIES FIXTURES_CLEANUP postgis)

# geolift_add_db_test(NAME SOURCES ...): a test binary that talks to the shared PostGIS cluster.
function(geolift_add_db_test NAME)
  # PROPERTIES: more ctest properties for every test of the binary (e.g. RESOURCE_LOCK).
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PROPERTIES" ${ARGN})
  add_executable(${NAME} ${ARG_SOURCES})
  target_link_libraries(${NAME} PRIVATE geolift_test_support ${ARG_DEPS} GTest::gtest GTest::gmock
                        GTest::gtest_main)
  geolift_set_warnings(${NAME})
  add_dependencies(${NAME} geolift)
  include(GoogleTest)
  gtest_discover_tests(${NAME} DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS db FIXTURES_REQUIRED postgis TIMEOUT 600 ${ARG_PROPERTIES})
endfunction()

geolift_add_db_test(sql_test SOURCES sql_test.cc DEPS geolift_sql)
geolift_add_db_test(gis_ingest_test SOURCES gis_ingest_test.cc DEPS geolift_ingest geolift_query)
geolift_add_db_test(sfm_ingest_test SOURCES sfm_ingest_test.cc DEPS geolift_ingest geolift_query geolift_synth)
geolift_add_db_test(cli_test SOURCES cli_test.cc DEPS geolift_ingest nlohmann_json::nlohmann_json)
geolift_add_db_test(cli_usage_test SOURCES cli_usage_test.cc DEPS geolift_core)
geolift_add_db_test(align_db_test SOURCES align_db_test.cc DEPS geolift_synth geolift_ingest nlohmann_json::nlohmann_json)
geolift_add_db_test(lift_db_test SOURCES lift_db_test.cc DEPS geolift_synth geolift_lift geolift_bench_delft_metrics nlohmann_json::nlohmann_json)
geolift_add_db_test(build_db_test SOURCES build_db_test.cc DEPS geolift_lift geolift_bench_delft_metrics nlohmann_json::nlohmann_json)
geolift_add_db_test(icp_test SOURCES icp_test.cc DEPS geolift_synth geolift_lift nlohmann_json::nlohmann_json)
geolift_add_db_test(cli_eval_test SOURCES cli_eval_test.cc DEPS geolift_core nlohmann_json::nlohmann_json)
geolift_add_db_test(render_db_test SOURCES render_db_test.cc DEPS geolift_synth geolift_core nlohmann_json::nlohmann_json)
# Issue 16, section 5: geolift seg-context, context --outputs seg_features, segment train|apply.
geolift_add_db_test(seg_context_db_test SOURCES seg_context_db_test.cc DEPS geolift_core nlohmann_json::nlohmann_json)
geolift_add_db_test(segment_cli_test SOURCES segment_cli_test.cc DEPS geolift_segment opencv_core opencv_imgcodecs nlohmann_json::nlohmann_json)
geolift_add_db_test(classify_db_test SOURCES classify_db_test.cc DEPS geolift_synth geolift_core nlohmann_json::nlohmann_json)
geolift_add_db_test(sparse_ground_db_test SOURCES sparse_ground_db_test.cc DEPS geolift_synth geolift_core nlohmann_json::nlohmann_json)
# Issue 14: the SQL API (migration 0008).
geolift_add_db_test(query_sql_db_test SOURCES query_sql_db_test.cc DEPS geolift_core)
# geolift serve: OGC API - Features (Part 1 core + GeoJSON, Part 2 CRS) through GDAL's OAPIF driver
# and curl.
geolift_add_db_test(serve_ogc_db_test SOURCES serve_ogc_db_test.cc DEPS geolift_core nlohmann_json::nlohmann_json)
# Issue 12's acceptance on exact truth (the targets are asserted: see the file's head).
geolift_add_db_test(acceptance_db_test SOURCES acceptance_db_test.cc DEPS geolift_synth_score nlohmann_json::nlohmann_json)
if(TARGET acceptance_db_test)
  add_dependencies(acceptance_db_test geolift-full)
endif()
# Issue 13: concurrent commands, --db safety (on the shared cluster), and the embedded cluster's
# safety, whose tests make clusters of their own (so no shared fixture).
geolift_add_db_test(concurrency_db_test SOURCES concurrency_db_test.cc)
geolift_add_db_test(external_db_test SOURCES external_db_test.cc DEPS geolift_sql)
add_executable(embedded_safety_test embedded_safety_test.cc)
target_link_libraries(embedded_safety_test PRIVATE geolift_test_support geolift_sql GTest::gtest
                      GTest::gtest_main)
geolift_set_warnings(embedded_safety_test)
add_dependencies(embedded_safety_test geolift)
include(GoogleTest)
gtest_discover_tests(embedded_safety_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS db TIMEOUT 600)
# Issue 13's bad inputs through the CLI: refused with the reason, the database unchanged.
geolift_add_db_test(bad_input_db_test SOURCES bad_input_db_test.cc DEPS geolift_synth nlohmann_json::nlohmann_json)
# Issue 13, interoperability: points as typed geometry for GIS tools, the COLMAP export, the 3D CRS
# and the mesh quality of CityJSON.
geolift_add_db_test(point_geometry_db_test SOURCES point_geometry_db_test.cc DEPS geolift_synth geolift_core)
geolift_add_db_test(colmap_export_db_test SOURCES colmap_export_db_test.cc DEPS geolift_synth geolift_core nlohmann_json::nlohmann_json)
geolift_add_db_test(cityjson_quality_db_test SOURCES cityjson_quality_db_test.cc DEPS geolift_lift nlohmann_json::nlohmann_json)

# docker/: pinned bases, no password, GEOLIFT_HOME on a volume (read with python3-yaml; Docker is
# not needed).
add_test(NAME docker_config_test
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/docker_config_test.py ${PROJECT_SOURCE_DIR})
set_tests_properties(docker_config_test PROPERTIES LABELS unit)
# Issue 13: export selections, label ids and output safety; build's recovery after a kill.
geolift_add_db_test(export_db_test SOURCES export_db_test.cc support/tiny_map.h DEPS nlohmann_json::nlohmann_json)
geolift_add_db_test(build_recovery_db_test SOURCES build_recovery_db_test.cc support/tiny_map.h DEPS geolift_lift nlohmann_json::nlohmann_json)
# Issue 15: the points' SIFT descriptors, from COLMAP's database.db and from `geolift features`.
geolift_add_db_test(descriptors_db_test SOURCES descriptors_db_test.cc DEPS geolift_ingest geolift_synth opencv_imgcodecs opencv_imgproc nlohmann_json::nlohmann_json)
if(TARGET descriptors_db_test)
  add_dependencies(descriptors_db_test geolift-full)
endif()

# Issue 15: geolift resection on the synthetic campus built from its exact geometry.
geolift_add_db_test(resection_db_test SOURCES resection_db_test.cc support/resection_scene.h DEPS geolift_core nlohmann_json::nlohmann_json)
if(TARGET resection_db_test)
  add_dependencies(resection_db_test geolift-synth geolift-full)
endif()
# The row of twins with buildings across the street: only the map tells the twin spots apart.
geolift_add_db_test(resection_twins_db_test SOURCES resection_twins_db_test.cc DEPS geolift_core fmt::fmt nlohmann_json::nlohmann_json)
if(TARGET resection_twins_db_test)
  add_dependencies(resection_twins_db_test geolift-synth geolift-full)
endif()

# geolift serve over loopback (a child process, real clients): the context routes against the
# CLI's answers, a new lift while clients render, the database going away; and a storm of
# malformed requests.
pkg_check_modules(TestCppHttplib REQUIRED IMPORTED_TARGET cpp-httplib)
geolift_add_db_test(serve_context_db_test SOURCES serve_context_db_test.cc support/serve_test.h
  DEPS PkgConfig::TestCppHttplib opencv_imgcodecs GDAL::GDAL nlohmann_json::nlohmann_json)
geolift_add_db_test(serve_abuse_db_test SOURCES serve_abuse_db_test.cc support/serve_test.h
  DEPS PkgConfig::TestCppHttplib nlohmann_json::nlohmann_json)

# Issue 16: detect-context, eval detections and rescore on the query scene (exact answers).
geolift_add_db_test(detect_context_db_test SOURCES detect_context_db_test.cc DEPS geolift_core nlohmann_json::nlohmann_json)
if(TARGET detect_context_db_test)
  add_dependencies(detect_context_db_test geolift-full)
endif()
# Issue 17: work units in the database and geolift worker (context and index jobs, leases, kills).
geolift_add_db_test(jobs_db_test SOURCES jobs_db_test.cc support/jobs_scene.h DEPS geolift_jobs nlohmann_json::nlohmann_json)
if(TARGET jobs_db_test)
  add_dependencies(jobs_db_test geolift-full)
endif()
# Issue 17, a sharded lift: tiles lifted by two workers store the one-process lift's meshes.
geolift_add_db_test(lift_jobs_db_test SOURCES lift_jobs_db_test.cc DEPS geolift_sql nlohmann_json::nlohmann_json)
if(TARGET lift_jobs_db_test)
  add_dependencies(lift_jobs_db_test geolift-full)
endif()
# Issue 17: resection jobs on the resection scene, against one-process geolift resection.
geolift_add_db_test(resection_jobs_db_test SOURCES resection_jobs_db_test.cc support/resection_scene.h support/jobs_scene.h DEPS geolift_core nlohmann_json::nlohmann_json)
if(TARGET resection_jobs_db_test)
  add_dependencies(resection_jobs_db_test geolift-synth geolift-full)
endif()
# Issue 17 on Slurm: a one-node cluster (tests/support/start_slurm.sh), started and stopped by the
# test.
# Each cluster test starts and stops the one localhost cluster (tests/support/start_slurm.sh): two at
# once would stop each other's daemons mid-job, hence the lock.
geolift_add_db_test(slurm_db_test SOURCES slurm_db_test.cc support/jobs_scene.h DEPS geolift_core nlohmann_json::nlohmann_json
  PROPERTIES RESOURCE_LOCK slurm)
if(TARGET slurm_db_test)
  add_dependencies(slurm_db_test geolift-full)
endif()
