# Sources of the SfM / point-cloud readers (paths relative to ingest/).
set(GEOLIFT_SFM_SOURCES
  sfm/reconstruction.h
  sfm/format.cc)
set(GEOLIFT_SFM_TEST_SOURCES
  sfm/format_test.cc)
