# Detection context (issue 16, the paper's section 4): context features of detection boxes from
# the lifted model, their SVM rescoring, PASCAL VOC AP, and the baseline HOG people detector.
geolift_add_library(detect
  SOURCES detections.h detections.cc average_precision.h average_precision.cc
          context_features.h context_features.cc context_report.h context_report.cc rescore.h rescore.cc
          hog_detector.h hog_detector.cc test_figures.h
  PUBLIC_DEPS geolift_query geolift_core Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs opencv_ml opencv_objdetect fmt::fmt)

geolift_add_test(detect_test
  SOURCES detections_test.cc average_precision_test.cc context_features_test.cc rescore_test.cc
          hog_detector_test.cc
  DEPS geolift_detect opencv_core opencv_imgproc opencv_imgcodecs
  LABELS unit)
