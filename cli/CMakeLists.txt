add_executable(geolift main.cc context.h db_command.cc init_command.cc info_command.cc ingest_command.cc
  align_command.cc image_command.cc lift_command.cc
  export_command.cc build_command.cc reports.h render_command.cc eval_command.cc)
target_link_libraries(geolift PRIVATE geolift_ingest geolift_query geolift_lift geolift_sql geolift_core
                      CLI11::CLI11 nlohmann_json::nlohmann_json TBB::tbb)
geolift_set_warnings(geolift)
