// Test images for the HOG baseline: dark pedestrian silhouettes (head, torso, arms, legs) on a
// light grey ground, which OpenCV's default people detector finds. For hog_detector_test.cc and
// tests/detect_context_db_test.cc.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "detect/detections.h"

namespace geolift::detect::test_figures {

struct Figure {
  int centre_x = 0, top_y = 0, height_px = 200;
};

// The two figures of the test image: 200 px tall at x = 160, 160 px tall at x = 420.
inline std::vector<Figure> TwoFigures() { return {{160, 100, 200}, {420, 150, 160}}; }

struct GreyImage {
  int width = 0, height = 0;
  std::vector<uint8_t> pixels;  // row-major
};

inline void FillRect(GreyImage& g, int x0, int y0, int x1, int y1, uint8_t value) {
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) g.pixels[static_cast<size_t>(y) * g.width + x] = value;
}

// The parts of a figure in proportion to a 200 px one; its extent is FigureBox.
inline void DrawFigure(GreyImage& g, const Figure& f) {
  const double s = f.height_px / 200.0;
  const int cx = f.centre_x, top = f.top_y;
  auto at = [&](double offset) { return static_cast<int>(offset * s); };
  const int head_y = top + at(14), r = at(13);
  for (int y = head_y - r; y <= head_y + r; ++y)
    for (int x = cx - r; x <= cx + r; ++x)
      if ((x - cx) * (x - cx) + (y - head_y) * (y - head_y) <= r * r)
        g.pixels[static_cast<size_t>(y) * g.width + x] = 40;
  const uint8_t v = 40;
  FillRect(g, cx - at(22), top + at(28), cx + at(22), top + at(110), v);  // torso
  FillRect(g, cx - at(30), top + at(30), cx - at(22), top + at(100), v);  // arms
  FillRect(g, cx + at(22), top + at(30), cx + at(30), top + at(100), v);
  FillRect(g, cx - at(20), top + at(110), cx - at(3), top + f.height_px, v);  // legs
  FillRect(g, cx + at(3), top + at(110), cx + at(20), top + f.height_px, v);
}

// The figure's extent in pixel coordinates (pixel x covers [x, x + 1)).
inline Box FigureBox(const Figure& f) {
  const double s = f.height_px / 200.0;
  auto at = [&](double offset) { return static_cast<int>(offset * s); };
  return {static_cast<double>(f.centre_x - at(30)), static_cast<double>(f.top_y + at(14) - at(13)),
          static_cast<double>(f.centre_x + at(30)), static_cast<double>(f.top_y + f.height_px)};
}

// A 640 x 480 image with the figures.
inline GreyImage FiguresImage(const std::vector<Figure>& figures) {
  GreyImage g{640, 480, std::vector<uint8_t>(640 * 480, 200)};
  for (const Figure& f : figures) DrawFigure(g, f);
  return g;
}

// The image as a binary PGM file's bytes (OpenCV reads it whatever the file is called).
inline std::string ToPgm(const GreyImage& g) {
  std::string out = "P5\n" + std::to_string(g.width) + " " + std::to_string(g.height) + "\n255\n";
  out.append(g.pixels.begin(), g.pixels.end());
  return out;
}

}  // namespace geolift::detect::test_figures
