add_executable(geolift main.cc)
target_link_libraries(geolift PRIVATE geolift_ingest geolift_query geolift_lift geolift_sql geolift_core
                      CLI11::CLI11 nlohmann_json::nlohmann_json GDAL::GDAL)
geolift_set_warnings(geolift)
