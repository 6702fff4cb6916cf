# Sources of the model writers (paths relative to lift/).
set(GEOLIFT_WRITER_SOURCES)
set(GEOLIFT_WRITER_TEST_SOURCES writers/placeholder_test.cc)
