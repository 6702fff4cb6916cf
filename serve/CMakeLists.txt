pkg_check_modules(CppHttplib REQUIRED IMPORTED_TARGET cpp-httplib)

geolift_add_library(serve
  SOURCES http_error.h pool.h pool.cc scene_cache.h scene_cache.cc server.h server.cc
          request_values.h request_values.cc context_routes.h context_routes.cc ogc_features.h
          ogc_features.cc
  PUBLIC_DEPS geolift_query geolift_lift geolift_sql geolift_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS PkgConfig::CppHttplib PostgreSQL::PostgreSQL spdlog::spdlog
               opencv_core opencv_imgcodecs GDAL::GDAL)
