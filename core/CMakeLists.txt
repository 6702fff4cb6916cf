pkg_check_modules(libzip REQUIRED IMPORTED_TARGET libzip)  # .npz archives (core/npy)

geolift_add_library(core
  SOURCES error.h log.h log.cc progress.h progress.cc hash.h hash.cc labels.h labels.cc
          process.h process.cc geometry.h geometry.cc camera.h camera.cc
          camera_file.h camera_file.cc input_file.h input_file.cc json_file.h json_file.cc npy.h npy.cc float16.h float16.cc parallel.h heap.h heap.cc
          colmap_text.h colmap_text.cc bbox.h bbox.cc
  PUBLIC_DEPS fmt::fmt spdlog::spdlog Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_DEPS PkgConfig::xxHash PkgConfig::libzip)

geolift_add_test(core_test
  SOURCES labels_test.cc hash_test.cc process_test.cc geometry_test.cc camera_test.cc
          camera_file_test.cc camera_limits_test.cc input_file_test.cc npy_test.cc float16_test.cc parallel_test.cc heap_test.cc
          bbox_test.cc
  DEPS geolift_core
  LABELS unit)
