geolift_add_library(query
  SOURCES info.h info.cc
  PUBLIC_DEPS geolift_sql nlohmann_json::nlohmann_json)
