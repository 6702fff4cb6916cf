# geolift_lift: procedural lifting of map features into 3D meshes, and the model writers.
# Writers list themselves in writers/sources.cmake.
include(${CMAKE_CURRENT_SOURCE_DIR}/writers/sources.cmake)

geolift_add_library(lift
  SOURCES model.h model.cc ${GEOLIFT_WRITER_SOURCES}
  PUBLIC_DEPS geolift_sql geolift_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS CGAL::CGAL)

geolift_add_test(writers_test
  SOURCES ${GEOLIFT_WRITER_TEST_SOURCES}
  DEPS geolift_lift nlohmann_json::nlohmann_json
  LABELS unit)
