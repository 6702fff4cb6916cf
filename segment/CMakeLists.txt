# The segmentation context of the paper's section 5 (seg-context) and the baseline segmenter.
geolift_add_library(segment
  SOURCES detections_file.h detections_file.cc disc_histograms.h disc_histograms.cc
          depth_hog.h depth_hog.cc seg_context.h seg_context.cc label_image.h label_image.cc
          segmenter.h segmenter.cc
  PUBLIC_DEPS geolift_query geolift_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS geolift_detect geolift_ingest opencv_core opencv_imgproc opencv_imgcodecs opencv_ml GDAL::GDAL)

geolift_add_test(segment_test
  SOURCES disc_histograms_test.cc seg_context_test.cc detections_file_test.cc segmenter_test.cc
  DEPS geolift_segment opencv_core opencv_imgcodecs
  LABELS unit)
