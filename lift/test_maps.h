// Small hand-built maps for the lift's tests: rectangles, features, grids of points.
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "lift/lifter.h"

namespace geolift::lift::test {

inline PolygonRings Rect(double x0, double y0, double x1, double y1) {
  return {{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}};
}

inline LiftFeature Feature(int64_t id, const std::string& label, std::vector<PolygonRings> parts,
                           nlohmann::json attrs = nlohmann::json::object()) {
  LiftFeature f;
  f.id = id;
  f.source_id = std::to_string(id);
  f.layer = "test";
  f.label = label;
  f.parts = std::move(parts);
  f.attributes = std::move(attrs);
  return f;
}

// Points on a grid of `step` over [x0, x1] x [y0, y1] (cell centres), of class `cls`, at z(x, y).
inline void AddPoints(PointCloud& cloud, double x0, double y0, double x1, double y1, double step,
                      int16_t cls, const std::function<double(double, double)>& z) {
  for (double x = x0 + step / 2; x < x1; x += step) {
    for (double y = y0 + step / 2; y < y1; y += step) {
      cloud.xyz.emplace_back(x, y, z(x, y));
      cloud.classification.push_back(cls);
    }
  }
}

}  // namespace geolift::lift::test
