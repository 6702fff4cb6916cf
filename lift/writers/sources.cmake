# Sources of the model writers (paths relative to lift/).
set(GEOLIFT_WRITER_SOURCES
    writers/writers.h writers/validate.h writers/common.h writers/common.cc
    writers/cityjson.cc writers/obj.cc writers/ply.cc writers/gltf.cc writers/validate.cc)
set(GEOLIFT_WRITER_TEST_SOURCES
    writers/test_models.h writers/test_models.cc writers/validate_test.cc
    writers/cityjson_test.cc writers/mesh_formats_test.cc writers/gltf_test.cc
    writers/output_safety_test.cc)
