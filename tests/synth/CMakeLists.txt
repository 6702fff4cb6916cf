# Synthetic campus generator: owned by tests/synth.
# geolift_synth: scenes with exact ground truth (map polygons, posed cameras, observed points) and
# their writers; geolift-synth: the command that writes one to a folder; synth_test: its tests.
add_library(geolift_synth STATIC synthetic_campus.h synthetic_campus.cc synthetic_campus_io.cc
  synth_rng.h)
target_include_directories(geolift_synth PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geolift_synth
  PUBLIC geolift_core Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt Threads::Threads)
geolift_set_warnings(geolift_synth)

# geolift_synth_photos (issue 15): photo-like renders of a scene (Embree, procedural textures), SIFT
# on them, tracks from the exact geometry, and a COLMAP project (images/, database.db, sparse/).
find_package(SQLite3 REQUIRED)  # CMake's module; libsqlite3-dev
add_library(geolift_synth_photos STATIC
  synthetic_textures.h synthetic_textures.cc synthetic_photos.h synthetic_photos.cc
  synthetic_photo_db.h synthetic_photo_db.cc colmap_database.h colmap_database.cc
  synthetic_recognition.h synthetic_recognition.cc)
target_link_libraries(geolift_synth_photos
  PUBLIC geolift_synth geolift_core opencv_core
  PRIVATE nlohmann_json::nlohmann_json geolift_query geolift_lift opencv_imgproc opencv_imgcodecs opencv_features2d TBB::tbb
          SQLite::SQLite3 fmt::fmt)
geolift_set_warnings(geolift_synth_photos)

add_executable(geolift-synth synth_main.cc)
target_link_libraries(geolift-synth PRIVATE geolift_synth geolift_synth_photos geolift_core)
geolift_set_warnings(geolift-synth)

geolift_add_test(synth_test
  SOURCES synthetic_campus_test.cc
  DEPS geolift_synth nlohmann_json::nlohmann_json
  LABELS unit)
if(TARGET synth_test)
  add_dependencies(synth_test geolift-synth)  # SynthCommandTest runs it
endif()

geolift_add_test(synth_photos_test
  SOURCES synthetic_photos_test.cc
  DEPS geolift_synth_photos geolift_ingest geolift_test_support geolift_core opencv_core opencv_imgcodecs
       opencv_imgproc SQLite::SQLite3
  LABELS unit)
if(TARGET synth_photos_test)
  add_dependencies(synth_photos_test geolift-synth)  # the command test runs it
endif()

geolift_add_test(synth_recognition_test
  SOURCES synthetic_recognition_test.cc
  DEPS geolift_synth_photos geolift_query geolift_test_support geolift_core opencv_core
       opencv_imgcodecs nlohmann_json::nlohmann_json
  LABELS unit)
if(TARGET synth_recognition_test)
  add_dependencies(synth_recognition_test geolift-synth)  # the command test runs it
endif()

# geolift_synth_score: a pipeline run scored against a scene's exact truth (issue 12's acceptance);
# geolift-synth-score: the same from the command line, for bench/run_truth_campus.sh.
add_library(geolift_synth_score STATIC synth_score.h synth_score.cc)
target_link_libraries(geolift_synth_score
  PUBLIC geolift_synth geolift_sql geolift_query nlohmann_json::nlohmann_json fmt::fmt)
geolift_set_warnings(geolift_synth_score)

add_executable(geolift-synth-score synth_score_main.cc)
target_link_libraries(geolift-synth-score PRIVATE geolift_synth_score)
geolift_set_warnings(geolift-synth-score)
