geolift_add_library(query
  SOURCES info.h info.cc context_maps.h context_maps.cc
  PUBLIC_DEPS geolift_sql geolift_core nlohmann_json::nlohmann_json)
