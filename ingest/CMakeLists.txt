# SfM and point-cloud readers live in sfm/ and list themselves in sfm/sources.cmake.
include(${CMAKE_CURRENT_SOURCE_DIR}/sfm/sources.cmake)

# Boost.Math (header-only, installed with CGAL) for the GCP test's chi-square and F quantiles.
find_package(Boost 1.74 CONFIG REQUIRED)

# The point classifier needs neither GDAL nor PROJ: a library of its own (geolift_classify), so that
# the front binary (cli/main.cc) runs `geolift classify` without loading them.
geolift_add_library(classify
  SOURCES classify.h classify.cc classify_db.h classify_db.cc
  PUBLIC_DEPS geolift_sql geolift_core nlohmann_json::nlohmann_json)

geolift_add_library(ingest
  SOURCES gdal_util.h gdal_util.cc crs.h crs.cc label_map.h label_map.cc gis.h gis.cc
          sfm_ingest.h sfm_ingest.cc align.h align.cc align_db.h align_db.cc ${GEOLIFT_SFM_SOURCES}
          sqlite.h sqlite.cc colmap_database.h colmap_database.cc point_descriptors.h
          point_descriptors.cc sift_features.h sift_features.cc
  PUBLIC_DEPS geolift_classify geolift_sql geolift_core GDAL::GDAL opencv_core opencv_features2d
  PRIVATE_DEPS nlohmann_json::nlohmann_json yaml-cpp PkgConfig::GeographicLib Boost::headers
               SQLite::SQLite3 opencv_imgcodecs)

geolift_add_test(sfm_readers_test
  SOURCES ${GEOLIFT_SFM_TEST_SOURCES}
  DEPS geolift_ingest nlohmann_json::nlohmann_json
  LABELS unit)

geolift_add_test(align_test
  SOURCES align_test.cc
  DEPS geolift_ingest geolift_synth
  LABELS unit)

geolift_add_test(gcp_outlier_test
  SOURCES gcp_outlier_test.cc
  DEPS geolift_ingest
  LABELS unit)

geolift_add_test(classify_test
  SOURCES classify_test.cc
  DEPS geolift_ingest
  LABELS unit)
