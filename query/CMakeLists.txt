geolift_add_library(query
  SOURCES info.h info.cc context_maps.h context_maps.cc
          eval.h eval.cc
          raycaster.h raycaster.cc scene_db.h scene_db.cc
          context_output.h context_output.cc context_batch.h context_batch.cc context_settings.h context_settings.cc visibility.h visibility.cc
          context_images.h context_images.cc context_files.h
  PUBLIC_DEPS geolift_sql geolift_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS embree TBB::tbb opencv_core opencv_imgproc GDAL::GDAL)

geolift_add_test(query_images_test
  SOURCES context_images_test.cc
  DEPS geolift_query opencv_core opencv_imgproc opencv_imgcodecs GDAL::GDAL
  LABELS unit)

geolift_add_test(query_test
  SOURCES eval_test.cc
  DEPS geolift_query
  LABELS unit)

geolift_add_test(raycaster_test
  SOURCES raycaster_test.cc
  DEPS geolift_query
  LABELS unit)

geolift_add_test(query_context_files_test
  SOURCES context_files_test.cc
  DEPS geolift_query GDAL::GDAL
  LABELS unit)
