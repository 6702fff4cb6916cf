#include "ingest/classify.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <tuple>
#include <unordered_map>

#include "core/error.h"

namespace geolift::ingest {

void GroundFilterOptions::Check() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0) || !std::isfinite(v)) FailUsage("{} must be a positive number (got {})", name, v);
  };
  auto non_negative = [](double v, const char* name) {
    if (!(v >= 0) || !std::isfinite(v)) FailUsage("{} must be zero or more (got {})", name, v);
  };
  positive(cell_m, "the cell size");
  positive(slope, "the slope threshold");
  positive(max_window_m, "the largest window");
  if (max_window_m < cell_m) FailUsage("the largest window must be at least one cell");
  non_negative(elevation_threshold_m, "the elevation threshold");
  non_negative(elevation_scaling, "the elevation scaling");
  non_negative(seed_buffer_m, "the seed buffer");
  non_negative(building_buffer_m, "the building buffer");
  non_negative(building_min_height_m, "the building height threshold");
  non_negative(vegetation_min_height_m, "the vegetation height threshold");
  positive(mask_cell_m, "the mask cell size");
  non_negative(facade_band_m, "the facade band");
  non_negative(facade_band_rise_m, "the facade band's rise");
  non_negative(camera_eye_height_m, "the cameras' eye height");
  non_negative(camera_ground_max_m, "the cameras' height above the ground");
  positive(camera_search_m, "the cameras' search radius");
  non_negative(camera_rise_m, "the ground's rise from the cameras' feet");
  non_negative(camera_slope, "the ground's slope from the cameras' feet");
}

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// A row-major grid of nx by ny cells of `cell` metres whose corner is `origin`.
struct Grid {
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();
  double cell = 1;
  int nx = 0, ny = 0;

  size_t size() const { return static_cast<size_t>(nx) * ny; }
  int Col(double x) const {
    return std::clamp(static_cast<int>((x - origin.x()) / cell), 0, nx - 1);
  }
  int Row(double y) const {
    return std::clamp(static_cast<int>((y - origin.y()) / cell), 0, ny - 1);
  }
  size_t Index(double x, double y) const {
    return static_cast<size_t>(Row(y)) * nx + static_cast<size_t>(Col(x));
  }
};

// The grids stay below this many cells (the minimum surface is a few float copies of its grid).
constexpr double kMaxCells = 5e7;

// The extent to classify: every point's, or, when that would make a grid of more than kMaxCells
// (an SfM model with a few points far off), the central 99.8% of the points in x and y, so that
// stray points cannot make the grid of the site too large; the points outside stay unclassified.
std::pair<Eigen::Vector2d, Eigen::Vector2d> Extent(const std::vector<Eigen::Vector3d>& xyz,
                                                   double cell) {
  Eigen::Vector2d lo = xyz[0].head<2>(), hi = lo;
  for (const Eigen::Vector3d& p : xyz) {
    lo = lo.cwiseMin(p.head<2>());
    hi = hi.cwiseMax(p.head<2>());
  }
  if (!lo.allFinite() || !hi.allFinite()) Fail("a point has a non-finite coordinate");
  if ((hi - lo).prod() / (cell * cell) <= kMaxCells / 2) return {lo, hi};
  for (int axis = 0; axis < 2; ++axis) {
    std::vector<double> v(xyz.size());
    for (size_t i = 0; i < xyz.size(); ++i) v[i] = xyz[i][axis];
    const size_t a = v.size() / 1000, b = v.size() - 1 - v.size() / 1000;
    std::nth_element(v.begin(), v.begin() + a, v.end());
    lo[axis] = v[a];
    std::nth_element(v.begin(), v.begin() + b, v.end());
    hi[axis] = v[b];
  }
  return {lo, hi};
}

bool Within(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, const Eigen::Vector3d& p) {
  return p.x() >= lo.x() && p.y() >= lo.y() && p.x() <= hi.x() && p.y() <= hi.y();
}

Grid MakeGrid(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, double cell, double margin) {
  Grid g;
  g.cell = cell;
  g.origin = lo - Eigen::Vector2d::Constant(margin);
  const double nx = std::floor((hi.x() + margin - g.origin.x()) / cell) + 1;
  const double ny = std::floor((hi.y() + margin - g.origin.y()) / cell) + 1;
  if (nx * ny > kMaxCells)
    Fail("the points span {:.0f} x {:.0f} m: too large a grid at {} m cells (use larger cells)",
         hi.x() - lo.x(), hi.y() - lo.y(), cell);
  g.nx = static_cast<int>(nx);
  g.ny = static_cast<int>(ny);
  return g;
}

// --- Morphology: running min / max over windows of 2r+1 cells (van Herk / Gil-Werman: three
// comparisons per cell whatever the window), along rows; columns by transposing.

template <bool kMin>
void RunningExtremum1d(const float* in, float* out, int n, int r, std::vector<float>& pad,
                       std::vector<float>& fwd, std::vector<float>& bwd) {
  const float identity = kMin ? kInf : -kInf;
  auto pick = [](float a, float b) { return kMin ? std::min(a, b) : std::max(a, b); };
  const int k = 2 * r + 1;
  const int m = n + 2 * r;
  pad.assign(m, identity);
  std::copy(in, in + n, pad.begin() + r);
  fwd.resize(m);
  bwd.resize(m);
  for (int j = 0; j < m; ++j) fwd[j] = (j % k == 0) ? pad[j] : pick(fwd[j - 1], pad[j]);
  for (int j = m - 1; j >= 0; --j)
    bwd[j] = (j % k == k - 1 || j == m - 1) ? pad[j] : pick(bwd[j + 1], pad[j]);
  for (int i = 0; i < n; ++i) out[i] = pick(bwd[i], fwd[i + 2 * r]);
}

template <bool kMin>
void RunningExtremumRows(std::vector<float>& data, int nx, int ny, int r) {
  std::vector<float> row(nx), pad, fwd, bwd;
  for (int y = 0; y < ny; ++y) {
    float* p = data.data() + static_cast<size_t>(y) * nx;
    std::copy(p, p + nx, row.begin());
    RunningExtremum1d<kMin>(row.data(), p, nx, r, pad, fwd, bwd);
  }
}

std::vector<float> Transpose(const std::vector<float>& in, int nx, int ny) {
  std::vector<float> out(in.size());
  constexpr int kBlock = 32;
  for (int y0 = 0; y0 < ny; y0 += kBlock)
    for (int x0 = 0; x0 < nx; x0 += kBlock)
      for (int y = y0; y < std::min(ny, y0 + kBlock); ++y)
        for (int x = x0; x < std::min(nx, x0 + kBlock); ++x)
          out[static_cast<size_t>(x) * ny + y] = in[static_cast<size_t>(y) * nx + x];
  return out;
}

// Opening (erosion then dilation) by a square of radius r cells. Cells without data are +inf: the
// erosion ignores them, and the dilation ignores cells the erosion left without data, so the
// opening never rises above the surface where it has data.
std::vector<float> Open(const std::vector<float>& surface, int nx, int ny, int r) {
  std::vector<float> a = surface;
  RunningExtremumRows<true>(a, nx, ny, r);
  a = Transpose(a, nx, ny);
  RunningExtremumRows<true>(a, ny, nx, r);
  for (float& v : a)
    if (v == kInf) v = -kInf;
  RunningExtremumRows<false>(a, ny, nx, r);
  a = Transpose(a, ny, nx);
  RunningExtremumRows<false>(a, nx, ny, r);
  return a;
}

// --- The harmonic fill: cells not `known` get values that make the surface smooth between the
// known ones (the discrete Laplace equation), solved coarse to fine: each level starts from the
// coarser level's solution and relaxes it by Gauss-Seidel sweeps.
void Relax(std::vector<float>& v, const std::vector<uint8_t>& known, int nx, int ny, int sweeps) {
  for (int s = 0; s < sweeps; ++s) {
    for (int y = 0; y < ny; ++y) {
      for (int x = 0; x < nx; ++x) {
        const size_t i = static_cast<size_t>(y) * nx + x;
        if (known[i]) continue;
        float sum = 0;
        int n = 0;
        if (x > 0) sum += v[i - 1], ++n;
        if (x + 1 < nx) sum += v[i + 1], ++n;
        if (y > 0) sum += v[i - nx], ++n;
        if (y + 1 < ny) sum += v[i + nx], ++n;
        if (n) v[i] = sum / n;
      }
    }
  }
}

void HarmonicFill(std::vector<float>& v, const std::vector<uint8_t>& known, int nx, int ny) {
  if (nx <= 2 && ny <= 2) {
    double sum = 0;
    int n = 0;
    for (size_t i = 0; i < v.size(); ++i)
      if (known[i]) sum += v[i], ++n;
    for (size_t i = 0; i < v.size(); ++i)
      if (!known[i]) v[i] = n ? static_cast<float>(sum / n) : 0.0f;
    return;
  }
  const int cx = (nx + 1) / 2, cy = (ny + 1) / 2;
  std::vector<float> coarse(static_cast<size_t>(cx) * cy, 0.0f);
  std::vector<uint8_t> coarse_known(coarse.size(), 0);
  std::vector<int> counts(coarse.size(), 0);
  for (int y = 0; y < ny; ++y) {
    for (int x = 0; x < nx; ++x) {
      const size_t i = static_cast<size_t>(y) * nx + x;
      if (!known[i]) continue;
      const size_t c = static_cast<size_t>(y / 2) * cx + x / 2;
      coarse[c] += v[i];
      ++counts[c];
    }
  }
  for (size_t c = 0; c < coarse.size(); ++c) {
    if (counts[c]) {
      coarse[c] /= counts[c];
      coarse_known[c] = 1;
    }
  }
  HarmonicFill(coarse, coarse_known, cx, cy);
  for (int y = 0; y < ny; ++y) {
    for (int x = 0; x < nx; ++x) {
      const size_t i = static_cast<size_t>(y) * nx + x;
      if (!known[i]) v[i] = coarse[static_cast<size_t>(y / 2) * cx + x / 2];
    }
  }
  Relax(v, known, nx, ny, 6);
}

// --- The map as a raster of flags, for the point tests.
enum MaskBit : uint8_t {
  kInsideBuilding = 1,
  kNearBuildingEdge = 2,  // within building_buffer_m of a footprint's edge
  kNearSeedEdge = 4,      // within seed_buffer_m of a footprint's edge
  kInsideWater = 8,
  kInsideVegetation = 16,
  kNearFacadeBand = 32,  // within facade_band_m of a footprint's edge
};

// Sets `bit` on the cells whose centre is inside the polygon (even-odd over all its rings).
void FillPolygon(std::vector<uint8_t>& mask, const Grid& g, const MapPolygon& polygon,
                 uint8_t bit) {
  double ymin = std::numeric_limits<double>::infinity(), ymax = -ymin;
  for (const auto& ring : polygon)
    for (const auto& p : ring) ymin = std::min(ymin, p.y()), ymax = std::max(ymax, p.y());
  if (!(ymin <= ymax)) return;
  const int row0 = std::max(0, static_cast<int>(std::floor((ymin - g.origin.y()) / g.cell - 0.5)));
  const int row1 =
      std::min(g.ny - 1, static_cast<int>(std::ceil((ymax - g.origin.y()) / g.cell - 0.5)));
  std::vector<double> crossings;
  for (int row = row0; row <= row1; ++row) {
    const double y = g.origin.y() + (row + 0.5) * g.cell;
    crossings.clear();
    for (const auto& ring : polygon) {
      const size_t n = ring.size();
      for (size_t i = 0; i < n; ++i) {
        const Eigen::Vector2d& a = ring[i];
        const Eigen::Vector2d& b = ring[(i + 1) % n];
        if ((a.y() <= y) == (b.y() <= y)) continue;
        crossings.push_back(a.x() + (y - a.y()) / (b.y() - a.y()) * (b.x() - a.x()));
      }
    }
    std::sort(crossings.begin(), crossings.end());
    for (size_t k = 0; k + 1 < crossings.size(); k += 2) {
      const int c0 =
          std::max(0, static_cast<int>(std::ceil((crossings[k] - g.origin.x()) / g.cell - 0.5)));
      const int c1 = std::min(
          g.nx - 1, static_cast<int>(std::floor((crossings[k + 1] - g.origin.x()) / g.cell - 0.5)));
      uint8_t* p = mask.data() + static_cast<size_t>(row) * g.nx;
      for (int c = c0; c <= c1; ++c) p[c] |= bit;
    }
  }
}

// Sets `bit` on the cells whose centre is within `distance` of one of the polygon's edges.
void MarkEdges(std::vector<uint8_t>& mask, const Grid& g, const MapPolygon& polygon,
               double distance, uint8_t bit) {
  if (distance <= 0) return;
  for (const auto& ring : polygon) {
    const size_t n = ring.size();
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d a = ring[i], b = ring[(i + 1) % n];
      const Eigen::Vector2d lo = a.cwiseMin(b).array() - distance;
      const Eigen::Vector2d hi = a.cwiseMax(b).array() + distance;
      const int c0 = std::max(0, static_cast<int>(std::floor((lo.x() - g.origin.x()) / g.cell)));
      const int c1 =
          std::min(g.nx - 1, static_cast<int>(std::floor((hi.x() - g.origin.x()) / g.cell)));
      const int r0 = std::max(0, static_cast<int>(std::floor((lo.y() - g.origin.y()) / g.cell)));
      const int r1 =
          std::min(g.ny - 1, static_cast<int>(std::floor((hi.y() - g.origin.y()) / g.cell)));
      const Eigen::Vector2d ab = b - a;
      const double len2 = ab.squaredNorm();
      for (int r = r0; r <= r1; ++r) {
        for (int c = c0; c <= c1; ++c) {
          const Eigen::Vector2d p = g.origin + Eigen::Vector2d(c + 0.5, r + 0.5) * g.cell;
          const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
          if ((a + t * ab - p).squaredNorm() <= distance * distance)
            mask[static_cast<size_t>(r) * g.nx + c] |= bit;
        }
      }
    }
  }
}

std::vector<uint8_t> MapMask(const ClassifyInput& input, const GroundFilterOptions& o,
                             const Grid& g) {
  std::vector<uint8_t> mask(g.size(), 0);
  for (const MapPolygon& p : input.buildings) {
    FillPolygon(mask, g, p, kInsideBuilding);
    MarkEdges(mask, g, p, o.building_buffer_m, kNearBuildingEdge);
    MarkEdges(mask, g, p, o.seed_buffer_m, kNearSeedEdge);
    if (o.facade_band_m > o.seed_buffer_m) MarkEdges(mask, g, p, o.facade_band_m, kNearFacadeBand);
  }
  for (const MapPolygon& p : input.water) FillPolygon(mask, g, p, kInsideWater);
  for (const MapPolygon& p : input.vegetation) FillPolygon(mask, g, p, kInsideVegetation);
  return mask;
}

// Bilinear interpolation of a cell-centred surface.
float Sample(const std::vector<float>& s, const Grid& g, double x, double y) {
  const double fx = std::clamp((x - g.origin.x()) / g.cell - 0.5, 0.0, g.nx - 1.0);
  const double fy = std::clamp((y - g.origin.y()) / g.cell - 0.5, 0.0, g.ny - 1.0);
  const int x0 = std::min(static_cast<int>(fx), g.nx - 2 < 0 ? 0 : g.nx - 2);
  const int y0 = std::min(static_cast<int>(fy), g.ny - 2 < 0 ? 0 : g.ny - 2);
  const int x1 = std::min(x0 + 1, g.nx - 1), y1 = std::min(y0 + 1, g.ny - 1);
  const float tx = static_cast<float>(fx - x0), ty = static_cast<float>(fy - y0);
  const float a = s[static_cast<size_t>(y0) * g.nx + x0],
              b = s[static_cast<size_t>(y0) * g.nx + x1];
  const float c = s[static_cast<size_t>(y1) * g.nx + x0],
              d = s[static_cast<size_t>(y1) * g.nx + x1];
  return (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
}

// The surface's slope (rise over run) per cell, by central differences.
std::vector<float> SlopeOf(const std::vector<float>& s, const Grid& g) {
  std::vector<float> out(s.size(), 0.0f);
  for (int y = 0; y < g.ny; ++y) {
    for (int x = 0; x < g.nx; ++x) {
      const size_t i = static_cast<size_t>(y) * g.nx + x;
      const int xl = std::max(0, x - 1), xr = std::min(g.nx - 1, x + 1);
      const int yl = std::max(0, y - 1), yr = std::min(g.ny - 1, y + 1);
      const float dx =
          xr > xl
              ? (s[static_cast<size_t>(y) * g.nx + xr] - s[static_cast<size_t>(y) * g.nx + xl]) /
                    static_cast<float>((xr - xl) * g.cell)
              : 0.0f;
      const float dy =
          yr > yl
              ? (s[static_cast<size_t>(yr) * g.nx + x] - s[static_cast<size_t>(yl) * g.nx + x]) /
                    static_cast<float>((yr - yl) * g.cell)
              : 0.0f;
      out[i] = std::sqrt(dx * dx + dy * dy);
    }
  }
  return out;
}

// The ground under each camera that stands on it (GroundFilterOptions::camera_eye_height_m): the
// points in square buckets of the search radius, each camera reading its 3 x 3 buckets. Each has
// points within the search radius: the grid can grow to hold them by that much at most.
std::vector<Eigen::Vector3d> GroundUnderCameras(const ClassifyInput& input,
                                                const GroundFilterOptions& o) {
  std::vector<Eigen::Vector3d> out;
  if (!(o.camera_eye_height_m > 0) || input.cameras.empty()) return out;
  const double r = o.camera_search_m, r2 = r * r;
  auto key = [r](double x, double y) {
    return (static_cast<int64_t>(std::floor(x / r)) << 32) ^
           (static_cast<int64_t>(std::floor(y / r)) & 0xffffffff);
  };
  std::unordered_map<int64_t, std::vector<int>> buckets;
  for (size_t i = 0; i < input.xyz.size(); ++i)
    buckets[key(input.xyz[i].x(), input.xyz[i].y())].push_back(static_cast<int>(i));
  std::vector<double> near;
  for (const Eigen::Vector3d& c : input.cameras) {
    if (!c.allFinite()) continue;
    near.clear();
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        const auto it = buckets.find(key(c.x() + dx * r, c.y() + dy * r));
        if (it == buckets.end()) continue;
        for (int i : it->second)
          if ((input.xyz[i].head<2>() - c.head<2>()).squaredNorm() <= r2)
            near.push_back(input.xyz[i].z());
      }
    }
    if (near.size() < 5) continue;
    const size_t k = near.size() / 20;
    std::nth_element(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(k), near.end());
    if (c.z() - near[k] <= o.camera_ground_max_m)
      out.emplace_back(c.x(), c.y(), c.z() - o.camera_eye_height_m);
  }
  return out;
}

// The ground under the cameras over the grid: its height (a harmonic fill from the cells of their
// feet) and each cell's distance to the nearest foot (a two-pass chamfer transform), or nullopt
// without cameras.
struct CameraGround {
  std::vector<float> height_m, distance_m;
  bool Admits(size_t cell, double z, const GroundFilterOptions& o) const {
    return std::abs(z - height_m[cell]) <= o.camera_rise_m + o.camera_slope * distance_m[cell];
  }
};

std::optional<CameraGround> CameraGroundOf(const std::vector<Eigen::Vector3d>& feet,
                                           const Grid& g) {
  if (feet.empty()) return std::nullopt;
  CameraGround out;
  out.height_m.assign(g.size(), 0.0f);
  out.distance_m.assign(g.size(), kInf);
  std::vector<uint8_t> known(g.size(), 0);
  std::vector<int> count(g.size(), 0);
  for (const Eigen::Vector3d& f : feet) {
    const size_t i = g.Index(f.x(), f.y());
    out.height_m[i] += static_cast<float>(f.z());
    ++count[i];
    known[i] = 1;
    out.distance_m[i] = 0;
  }
  for (size_t i = 0; i < g.size(); ++i)
    if (count[i] > 1) out.height_m[i] /= static_cast<float>(count[i]);
  HarmonicFill(out.height_m, known, g.nx, g.ny);
  const float straight = static_cast<float>(g.cell), diagonal = straight * std::sqrt(2.0f);
  std::vector<float>& d = out.distance_m;
  auto relax = [&](int x, int y, int dx, int dy, float step) {
    const int u = x + dx, v = y + dy;
    if (u < 0 || v < 0 || u >= g.nx || v >= g.ny) return;
    float& here = d[static_cast<size_t>(y) * g.nx + x];
    here = std::min(here, d[static_cast<size_t>(v) * g.nx + u] + step);
  };
  for (int y = 0; y < g.ny; ++y) {
    for (int x = 0; x < g.nx; ++x) {
      relax(x, y, -1, 0, straight), relax(x, y, 0, -1, straight);
      relax(x, y, -1, -1, diagonal), relax(x, y, 1, -1, diagonal);
    }
  }
  for (int y = g.ny - 1; y >= 0; --y) {
    for (int x = g.nx - 1; x >= 0; --x) {
      relax(x, y, 1, 0, straight), relax(x, y, 0, 1, straight);
      relax(x, y, 1, 1, diagonal), relax(x, y, -1, 1, diagonal);
    }
  }
  return out;
}

// Step 2: the cells of the minimum surface that the progressive opening leaves as terrain.
std::vector<uint8_t> OpenedGround(std::vector<float> surface, const Grid& grid,
                                  const GroundFilterOptions& o) {
  std::vector<uint8_t> ground(grid.size(), 0);
  for (size_t i = 0; i < grid.size(); ++i) ground[i] = surface[i] != kInf;
  const int max_radius = std::max(1, static_cast<int>(std::lround(o.max_window_m / o.cell_m)));
  for (int r = 1; r <= max_radius; ++r) {
    std::vector<float> opened = Open(surface, grid.nx, grid.ny, r);
    const float threshold = static_cast<float>(o.slope * r * o.cell_m);
    for (size_t i = 0; i < grid.size(); ++i) {
      if (surface[i] == kInf) {
        opened[i] = kInf;
        continue;
      }
      if (surface[i] - opened[i] > threshold) ground[i] = 0;
    }
    surface = std::move(opened);
  }
  return ground;
}

// Steps 2 and 3: the provisional ground of a minimum surface, or nullopt when no cell is terrain;
// counts its cells into `result`.
std::optional<std::vector<float>> ProvisionalGround(const std::vector<float>& minimum,
                                                    const Grid& grid, const GroundFilterOptions& o,
                                                    ClassifyResult& result) {
  const std::vector<uint8_t> ground = OpenedGround(minimum, grid, o);
  std::vector<float> dem(grid.size(), 0.0f);
  result.ground_cells = result.object_cells = 0;
  for (size_t i = 0; i < grid.size(); ++i) {
    if (ground[i]) {
      dem[i] = minimum[i];
      ++result.ground_cells;
    } else if (minimum[i] != kInf) {
      ++result.object_cells;
    }
  }
  if (result.ground_cells == 0) return std::nullopt;
  HarmonicFill(dem, ground, grid.nx, grid.ny);
  return dem;
}

}  // namespace

ClassifyResult ClassifyPoints(const ClassifyInput& input, const GroundFilterOptions& o) {
  o.Check();
  ClassifyResult result;
  const size_t n = input.xyz.size();
  result.classification.assign(n, kUnclassified);
  if (n == 0) return result;
  // The extent holds the points and the cameras' feet (a street-level walk is at the edge of
  // what it sees).
  std::vector<Eigen::Vector3d> feet = GroundUnderCameras(input, o);
  Eigen::Vector2d lo, hi;
  std::tie(lo, hi) = Extent(input.xyz, o.cell_m);
  for (const Eigen::Vector3d& f : feet) {
    lo = lo.cwiseMin(f.head<2>());
    hi = hi.cwiseMax(f.head<2>());
  }
  const Grid grid = MakeGrid(lo, hi, o.cell_m, 0);
  // The map's raster at mask_cell_m, coarser where that would exceed the cell limit.
  const double mask_cell =
      std::max(o.mask_cell_m, std::sqrt((hi - lo).prod() / (kMaxCells / 4)) * 1.01);
  const Grid mask_grid = MakeGrid(lo, hi, mask_cell, 0);
  result.cells = static_cast<int64_t>(grid.size());
  const std::vector<uint8_t> mask = MapMask(input, o, mask_grid);

  // 1. The minimum surface of the points that may be terrain (within the cameras' bounds), the
  // facade band left out, and the ground under the cameras.
  feet.erase(std::remove_if(feet.begin(), feet.end(),
                            [&](const Eigen::Vector3d& f) {
                              return mask[mask_grid.Index(f.x(), f.y())] & kInsideBuilding;
                            }),
             feet.end());
  result.ground_cameras = static_cast<int64_t>(feet.size());
  const std::optional<CameraGround> bounds = CameraGroundOf(feet, grid);
  std::vector<float> minimum(grid.size(), kInf);
  auto lower = [&](const Eigen::Vector3d& p) {
    const size_t cell = grid.Index(p.x(), p.y());
    if (bounds && !bounds->Admits(cell, p.z(), o)) return false;
    minimum[cell] = std::min(minimum[cell], static_cast<float>(p.z()));
    return true;
  };
  for (const Eigen::Vector3d& f : feet) lower(f);
  std::vector<uint32_t> mask_index(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& p = input.xyz[i];
    mask_index[i] = static_cast<uint32_t>(mask_grid.Index(p.x(), p.y()));
    if (Within(lo, hi, p) &&
        !(mask[mask_index[i]] & (kInsideBuilding | kNearSeedEdge | kNearFacadeBand)))
      lower(p);
  }

  // 2, 3. The provisional ground; 3a. the facade band's points that stand low enough on it join
  // the seeds, and the ground is found again. Where nothing outside the band seeds (a site all
  // along its buildings), the band's points seed as the others do.
  std::optional<std::vector<float>> dem = ProvisionalGround(minimum, grid, o, result);
  const bool band = o.facade_band_m > o.seed_buffer_m;
  if (band) {
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d& p = input.xyz[i];
      const uint8_t m = mask[mask_index[i]];
      if (!Within(lo, hi, p) || !(m & kNearFacadeBand) || (m & (kInsideBuilding | kNearSeedEdge)))
        continue;
      if (dem && p.z() - Sample(*dem, grid, p.x(), p.y()) > o.facade_band_rise_m) continue;
      result.band_points += lower(p);
    }
    if (result.band_points > 0) dem = ProvisionalGround(minimum, grid, o, result);
  }
  result.has_ground = dem.has_value();
  if (!result.has_ground) return result;
  const std::vector<float> slope = SlopeOf(*dem, grid);

  // 4. Each point by its height above that ground and where the map puts it.
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& p = input.xyz[i];
    if (!Within(lo, hi, p)) continue;  // a stray point outside the site: unclassified
    const double height = p.z() - Sample(*dem, grid, p.x(), p.y());
    const double threshold =
        o.elevation_threshold_m + o.elevation_scaling * slope[grid.Index(p.x(), p.y())];
    const uint8_t m = mask[mask_index[i]];
    uint8_t& c = result.classification[i];
    const bool may_be_ground = o.ground_near_footprints || !(m & (kInsideBuilding | kNearSeedEdge));
    if (std::abs(height) <= threshold && may_be_ground) {
      c = (m & kInsideWater) ? kWater : kGround;
    } else if (height > o.building_min_height_m && (m & (kInsideBuilding | kNearBuildingEdge))) {
      c = kBuilding;
    } else if (height > o.vegetation_min_height_m && (m & kInsideVegetation)) {
      c = kHighVegetation;
    } else {
      c = kUnclassified;
    }
  }
  return result;
}

GroundAgreement CompareGround(const std::vector<uint8_t>& ours,
                              const std::vector<int16_t>& source) {
  if (ours.size() != source.size())
    Fail("internal: {} classes to compare with {} source classes", ours.size(), source.size());
  GroundAgreement a;
  for (size_t i = 0; i < ours.size(); ++i) {
    if (source[i] < 0 || ours[i] == 0) continue;
    ++a.compared;
    a.agreeing += (ours[i] == kGround) == (source[i] == kGround);
  }
  return a;
}

}  // namespace geolift::ingest
