geolift_add_library(core
  SOURCES error.h log.h log.cc progress.h progress.cc hash.h hash.cc labels.h labels.cc
          process.h process.cc
  PUBLIC_DEPS fmt::fmt spdlog::spdlog Eigen3::Eigen
  PRIVATE_DEPS PkgConfig::xxHash)

geolift_add_test(core_test
  SOURCES labels_test.cc hash_test.cc process_test.cc
  DEPS geolift_core
  LABELS unit)
