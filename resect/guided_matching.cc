#include "resect/guided_matching.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace geolift::resect {

std::optional<size_t> ModelView::PixelOf(const Eigen::Vector2d& px) const {
  const int u = static_cast<int>(std::floor(px.x() * scale));
  const int v = static_cast<int>(std::floor(px.y() * scale));
  if (u < 0 || v < 0 || u >= maps->width || v >= maps->height) return std::nullopt;
  return static_cast<size_t>(v) * maps->width + u;
}

bool ModelView::Hides(const Eigen::Vector2d& px, double z_m, double margin_m) const {
  const auto at = PixelOf(px);
  if (!at) return false;
  // Where the model shows nothing the point is not on it (a tree, a lamp post): not hidden.
  const float surface = maps->depth_m[*at];
  return std::isfinite(surface) && z_m > surface + margin_m;
}

void GuidedMatchOptions::Check() const {
  if (!(radius_px > 0 && radius_px <= 100))
    FailUsage("the guided match radius must be in (0, 100] pixels");
  if (!(ratio > 0 && ratio <= 1)) FailUsage("the guided ratio test takes (0, 1], not {}", ratio);
  if (!(max_distance > 0)) FailUsage("the guided match distance must be positive");
  if (!(hidden_margin_m >= 0)) FailUsage("the hidden margin must be 0 or more metres");
}

namespace {

// The visible points' projections, bucketed in square cells of the match radius (a compressed
// row layout: the points of cell k are order[start[k] .. start[k + 1])).
struct ProjectionGrid {
  double cell_px = 1;
  int columns = 0, rows = 0;
  std::vector<int> start, order;
  std::vector<Eigen::Vector2d> pixel_of;  // per point; only the bucketed ones are read

  int CellOf(const Eigen::Vector2d& px) const {
    const int cx = std::clamp(static_cast<int>(px.x() / cell_px), 0, columns - 1);
    const int cy = std::clamp(static_cast<int>(px.y() / cell_px), 0, rows - 1);
    return cy * columns + cx;
  }
};

ProjectionGrid ProjectVisible(const ResectionPoints& points, const Camera& camera,
                              const Rigid3d& cam_from_local, const ModelView& view,
                              const GuidedMatchOptions& options) {
  ProjectionGrid grid;
  grid.cell_px = options.radius_px;
  grid.columns = static_cast<int>(std::ceil(camera.width / grid.cell_px));
  grid.rows = static_cast<int>(std::ceil(camera.height / grid.cell_px));
  const size_t n = points.points_local.size();
  grid.pixel_of.resize(n);
  std::vector<int> cell_of(n, -1);
  std::vector<int> count(static_cast<size_t>(grid.columns) * grid.rows + 1, 0);
  for (size_t p = 0; p < n; ++p) {
    const Eigen::Vector3d x_cam = cam_from_local * points.points_local[p];
    if (!(x_cam.z() > 0.1)) continue;
    const Eigen::Vector2d px = camera.ImgFromCam(x_cam);
    if (!(px.x() >= 0 && px.y() >= 0 && px.x() < camera.width && px.y() < camera.height)) continue;
    if (!view.PixelOf(px) || view.Hides(px, x_cam.z(), options.hidden_margin_m)) continue;
    grid.pixel_of[p] = px;
    cell_of[p] = grid.CellOf(px);
    ++count[cell_of[p] + 1];
  }
  for (size_t k = 1; k < count.size(); ++k) count[k] += count[k - 1];
  grid.start = count;
  grid.order.resize(count.back());
  for (size_t p = 0; p < n; ++p) {
    if (cell_of[p] >= 0) grid.order[count[cell_of[p]]++] = static_cast<int>(p);
  }
  return grid;
}

float DescriptorDistance(const uint8_t* a, const uint8_t* b) {
  int sum = 0;
  for (int i = 0; i < kSiftDims; ++i) {
    const int d = static_cast<int>(a[i]) - static_cast<int>(b[i]);
    sum += d * d;
  }
  return std::sqrt(static_cast<float>(sum));
}

}  // namespace

GuidedMatches MatchGuided(const ResectionPoints& points, const Camera& camera,
                          const Rigid3d& cam_from_local, const PhotoFeatures& photo,
                          const ModelView& view, const GuidedMatchOptions& options) {
  options.Check();
  if (!view.maps || view.maps->depth_m.size() != view.maps->Pixels())
    Fail("guided matching: the model's depth from the pose is missing");
  const ProjectionGrid grid = ProjectVisible(points, camera, cam_from_local, view, options);
  const double r2 = options.radius_px * options.radius_px;
  // The best keypoint per point (each point matched once), from each keypoint's best point.
  const size_t n_points = points.points_local.size();
  std::vector<int> keypoint_of(n_points, -1);
  std::vector<float> distance_of(n_points, std::numeric_limits<float>::infinity());
  for (size_t k = 0; k < photo.keypoints_px.size(); ++k) {
    const Eigen::Vector2d& kp = photo.keypoints_px[k];
    const int cx = static_cast<int>(kp.x() / grid.cell_px),
              cy = static_cast<int>(kp.y() / grid.cell_px);
    float best = std::numeric_limits<float>::infinity(), second = best;
    int best_point = -1;
    for (int y = std::max(0, cy - 1); y <= std::min(grid.rows - 1, cy + 1); ++y) {
      for (int x = std::max(0, cx - 1); x <= std::min(grid.columns - 1, cx + 1); ++x) {
        const int cell = y * grid.columns + x;
        for (int i = grid.start[cell]; i < grid.start[cell + 1]; ++i) {
          const int p = grid.order[i];
          if ((grid.pixel_of[p] - kp).squaredNorm() > r2) continue;
          const float d =
              DescriptorDistance(&photo.descriptors[k * kSiftDims],
                                 &points.descriptors[static_cast<size_t>(p) * kSiftDims]);
          if (d < best) {
            second = best;
            best = d;
            best_point = p;
          } else if (d < second) {
            second = d;
          }
        }
      }
    }
    if (best_point < 0 || best > options.max_distance || !(best < options.ratio * second)) continue;
    if (best < distance_of[best_point]) {
      distance_of[best_point] = best;
      keypoint_of[best_point] = static_cast<int>(k);
    }
  }
  GuidedMatches out;
  for (size_t p = 0; p < n_points; ++p) {
    if (keypoint_of[p] < 0) continue;
    out.keypoints.push_back(keypoint_of[p]);
    out.points.push_back(static_cast<int>(p));
  }
  return out;
}

}  // namespace geolift::resect
