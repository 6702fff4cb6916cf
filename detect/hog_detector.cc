#include "detect/hog_detector.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "core/error.h"
#include "core/input_file.h"

namespace geolift::detect {

void HogOptions::Check() const {
  if (!std::isfinite(hit_threshold)) Fail("the hit threshold must be finite");
  if (!(scale > 1.0 && scale <= 2.0)) Fail("the pyramid scale must be in (1, 2], not {}", scale);
  if (win_stride_px < 1 || win_stride_px > 64)
    Fail("the window stride must be 1 to 64 pixels, not {}", win_stride_px);
  if (group_threshold < 0 || group_threshold > 100)
    Fail("the group threshold must be 0 to 100, not {}", group_threshold);
  if (!(max_megapixels > 0)) Fail("max_megapixels must be positive");
}

std::vector<Detection> DetectPeople(const ImageView& image, const HogOptions& o) {
  o.Check();
  if (image.width <= 0 || image.height <= 0 || !image.pixels ||
      (image.channels != 1 && image.channels != 3))
    Fail("an image needs a positive size and 1 or 3 channels");
  std::vector<Detection> out;
  if (image.width < 64 || image.height < 128) return out;  // smaller than one window
  const cv::Mat mat(image.height, image.width, image.channels == 1 ? CV_8UC1 : CV_8UC3,
                    const_cast<uint8_t*>(image.pixels));
  cv::HOGDescriptor hog;
  hog.setSVMDetector(cv::HOGDescriptor::getDefaultPeopleDetector());
  std::vector<cv::Rect> found;
  std::vector<double> weights;
  hog.detectMultiScale(mat, found, weights, o.hit_threshold,
                       cv::Size(o.win_stride_px, o.win_stride_px), cv::Size(0, 0), o.scale,
                       o.group_threshold);
  for (size_t i = 0; i < found.size(); ++i) {
    double x0 = found[i].x, y0 = found[i].y, x1 = found[i].x + found[i].width,
           y1 = found[i].y + found[i].height;
    if (o.tighten) {
      const double dx = (x1 - x0) / 8, dy = (y1 - y0) / 8;
      x0 += dx, x1 -= dx, y0 += dy, y1 -= dy;
    }
    Detection d;
    d.box = {std::clamp(x0, 0.0, double(image.width)), std::clamp(y0, 0.0, double(image.height)),
             std::clamp(x1, 0.0, double(image.width)), std::clamp(y1, 0.0, double(image.height))};
    if (!(d.box.x1 > d.box.x0 && d.box.y1 > d.box.y0)) continue;
    // Grouped boxes come without weights in some OpenCV versions: their score is then unknown.
    d.score = i < weights.size() ? weights[i] : 0.0;
    out.push_back(d);
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Detection& a, const Detection& b) { return a.score > b.score; });
  return out;
}

std::vector<Detection> DetectPeopleInFile(const std::filesystem::path& path, const HogOptions& o) {
  o.Check();
  RequireRegularFile(path);
  const cv::Mat mat = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (mat.empty()) Fail("{}: not an image OpenCV can read", path.string());
  if (static_cast<double>(mat.cols) * mat.rows > o.max_megapixels * 1e6)
    Fail("{}: {} x {} is more than {} megapixels", path.string(), mat.cols, mat.rows,
         o.max_megapixels);
  const cv::Mat contiguous = mat.isContinuous() ? mat : mat.clone();
  return DetectPeople({contiguous.cols, contiguous.rows, 3, contiguous.data}, o);
}

}  // namespace geolift::detect
