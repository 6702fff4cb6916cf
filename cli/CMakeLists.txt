# geolift-full: every command. geolift: the commands that need neither GDAL nor OpenCV nor Embree
# (lift, export, db), linked without them; it runs geolift-full for the others (cli/main.cc).
# The commands both have are compiled once.
add_library(geolift_cli_common OBJECT context.h reports.h empty_values.cc db_command.cc lift_command.cc
            export_command.cc export_colmap.h export_colmap.cc classify_command.cc query_command.cc)
target_link_libraries(geolift_cli_common PUBLIC geolift_lift geolift_classify geolift_sql geolift_core CLI11::CLI11
                      nlohmann_json::nlohmann_json)
geolift_set_warnings(geolift_cli_common)

add_executable(geolift-full main.cc init_command.cc info_command.cc ingest_command.cc
  align_command.cc image_command.cc build_command.cc render_options.h render_options.cc render_command.cc index_command.cc eval_command.cc serve_command.cc
  resection_options.h resection_options.cc
  resection_command.cc features_command.cc detect_command.cc photo_files.h jobs_command.cc segment_command.cc)
target_link_libraries(geolift-full PRIVATE geolift_cli_common geolift_ingest geolift_query geolift_serve geolift_resect geolift_detect geolift_jobs geolift_segment GDAL::GDAL TBB::tbb)
geolift_set_warnings(geolift-full)

add_executable(geolift main.cc)
target_compile_definitions(geolift PRIVATE GEOLIFT_FRONT)
target_link_libraries(geolift PRIVATE geolift_cli_common)
# The tests and the scripts run geolift, which needs geolift-full beside it.
add_dependencies(geolift geolift-full)
geolift_set_warnings(geolift)
