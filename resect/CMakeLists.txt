# Resection of new photos against a reconstruction, with the map's veto (issue 15).
geolift_add_library(resect
  SOURCES absolute_pose.h absolute_pose.cc descriptor_match.h descriptor_match.cc
          camera_clusters.h camera_clusters.cc plausibility.h plausibility.cc resection.h resection.cc guided_matching.h guided_matching.cc twin_shifts.h twin_shifts.cc photo.h photo.cc
          resection_db.h resection_db.cc resection_run.h resection_run.cc
  PUBLIC_DEPS geolift_query geolift_sql geolift_core Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS geolift_ingest opengv opencv_core opencv_flann opencv_features2d opencv_imgcodecs
               opencv_imgproc GDAL::GDAL fmt::fmt)

geolift_add_test(resect_test
  SOURCES absolute_pose_test.cc descriptor_match_test.cc camera_clusters_test.cc plausibility_test.cc
          resection_test.cc guided_matching_test.cc twin_shifts_test.cc photo_test.cc test_boxes.h
  DEPS geolift_resect opencv_core opencv_features2d opencv_imgcodecs opencv_imgproc GDAL::GDAL
  LABELS unit)
