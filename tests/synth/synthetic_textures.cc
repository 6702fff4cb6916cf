#include "tests/synth/synthetic_textures.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace geolift::synth {
namespace {

using Eigen::Vector3d;

double Smooth(double t) { return t * t * (3.0 - 2.0 * t); }

// 0 where a feature of size_m is below about 1.5 footprints, 1 above 3: how much of it to keep.
double Keep(double size_m, double footprint_m) {
  if (!(footprint_m > 0.0)) return 1.0;
  return std::clamp((size_m / footprint_m - 1.5) / 1.5, 0.0, 1.0);
}

// Coverage of [lo, hi] at t, softened over a footprint so that edges of rectangles anti-alias.
double Inside1(double t, double lo, double hi, double footprint_m) {
  const double soft = std::max(footprint_m, 1e-4);
  return std::clamp((t - lo) / soft + 0.5, 0.0, 1.0) * std::clamp((hi - t) / soft + 0.5, 0.0, 1.0);
}
double InsideRect(double u, double v, double u0, double u1, double v0, double v1, double fp) {
  return Inside1(u, u0, u1, fp) * Inside1(v, v0, v1, fp);
}

Vector3d Lerp(const Vector3d& a, const Vector3d& b, double t) { return a + (b - a) * t; }

// A tile pattern: the tile's own shade and how far inside the joints the point is.
struct Tile {
  int64_t i = 0, j = 0;
  double joint = 0.0;  // 1 on a joint, 0 inside the tile
};
Tile TileAt(double x, double y, double width_m, double height_m, double joint_m, double fp) {
  Tile tile;
  tile.j = static_cast<int64_t>(std::floor(y / height_m));
  // Running bond: every other row shifted by half a tile.
  const double shift = (tile.j & 1) ? width_m / 2 : 0.0;
  tile.i = static_cast<int64_t>(std::floor((x + shift) / width_m));
  const double fx = x + shift - tile.i * width_m, fy = y - tile.j * height_m;
  const double d = std::min({fx, width_m - fx, fy, height_m - fy});
  tile.joint = (1.0 - Inside1(d, joint_m, 1e9, fp)) * Keep(joint_m * 4, fp);
  return tile;
}

// A round spot of random radius in a share of the cells of a cell_m grid: 1 inside,
// 0 outside, anti-aliased; faded out when too small to see.
double Spot(double x, double y, double cell_m, double share, uint32_t seed, double fp) {
  const int64_t ci = static_cast<int64_t>(std::floor(x / cell_m));
  const int64_t cj = static_cast<int64_t>(std::floor(y / cell_m));
  if (TextureUnit(ci, cj, seed) >= share) return 0.0;
  const double radius = cell_m * (0.04 + 0.1 * TextureUnit(ci, cj, seed ^ 0x1U));
  const double cx = (ci + 0.25 + 0.5 * TextureUnit(ci, cj, seed ^ 0x2U)) * cell_m;
  const double cy = (cj + 0.25 + 0.5 * TextureUnit(ci, cj, seed ^ 0x3U)) * cell_m;
  return Inside1(std::hypot(x - cx, y - cy), -1.0, radius, fp) * Keep(2.0 * radius, fp);
}

// Per-window details: the glass shade, a blind drawn down some way, a mullion.
Vector3d WindowAlbedo(const FacadeStyle& style, uint32_t seed, int64_t bay, int64_t floor,
                      double lu, double lv, double fp) {
  const uint32_t h = TextureHash(bay, floor, seed);
  const double glass = 0.10 + 0.28 * TextureUnit(bay, floor, seed ^ 0x1u);
  Vector3d rgb = Vector3d(glass * 0.85, glass * 0.95, glass * 1.1);
  rgb *= 0.85 + 0.3 * lv / style.window_height_m;  // the sky's reflection, brighter at the top
  if ((h & 0x3u) != 0) {                           // three in four have a blind
    const double drawn = 0.15 + 0.8 * TextureUnit(bay, floor, seed ^ 0x2u);
    const double shade = 0.55 + 0.35 * TextureUnit(bay, floor, seed ^ 0x3u);
    const Vector3d blind(shade, shade * 0.95, shade * 0.85);
    rgb = Lerp(rgb, blind, Inside1(lv, style.window_height_m * (1.0 - drawn), 1e9, fp));
  }
  if ((h & 0x30u) == 0x10u) {  // a quarter have a mullion
    const double mid = style.window_width_m / 2;
    rgb = Lerp(rgb, style.frame_rgb, Inside1(lu, mid - 0.04, mid + 0.04, fp) * Keep(0.08, fp));
  }
  return rgb;
}

}  // namespace

// Odd multipliers spread the inputs over 64 bits; a multiply-xorshift finaliser mixes them (the
// noise samples tens of hashes per ray, so this is the renderer's inner loop, and the noise reuses
// the spread terms of a lattice cell's corners).
constexpr uint64_t kSpreadA = 0x9e3779b97f4a7c15ULL, kSpreadB = 0xc2b2ae3d27d4eb4fULL;
uint64_t SpreadSeed(uint32_t seed) {
  return (static_cast<uint64_t>(seed) + 0x632be59bd9b4e019ULL) * 0x165667b19e3779f9ULL;
}
uint32_t Finalise(uint64_t h) {
  h ^= h >> 31;
  h *= 0xd6e8feb86659fd93ULL;
  h ^= h >> 32;
  return static_cast<uint32_t>(h);
}
double Unit(uint32_t h) { return static_cast<double>(h >> 8) * 0x1.0p-24; }

uint32_t TextureHash(int64_t a, int64_t b, uint32_t seed) {
  return Finalise(static_cast<uint64_t>(a) * kSpreadA ^ static_cast<uint64_t>(b) * kSpreadB ^
                  SpreadSeed(seed));
}

double TextureUnit(int64_t a, int64_t b, uint32_t seed) { return Unit(TextureHash(a, b, seed)); }

double ValueNoise(double x, double y, uint32_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  const double tx = Smooth(x - fx), ty = Smooth(y - fy);
  const uint64_t s = SpreadSeed(seed);
  const uint64_t x0 = static_cast<uint64_t>(ix) * kSpreadA, x1 = x0 + kSpreadA;
  const uint64_t y0 = static_cast<uint64_t>(iy) * kSpreadB ^ s;
  const uint64_t y1 = (static_cast<uint64_t>(iy) * kSpreadB + kSpreadB) ^ s;
  const double a = Unit(Finalise(x0 ^ y0)), b = Unit(Finalise(x1 ^ y0));
  const double c = Unit(Finalise(x0 ^ y1)), d = Unit(Finalise(x1 ^ y1));
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

double FractalNoise(double x, double y, uint32_t seed, double wavelength_m, int octaves,
                    double footprint_m) {
  double sum = 0.0, amplitude = 1.0, norm = 0.0, wavelength = wavelength_m;
  for (int o = 0; o < octaves; ++o) {
    const double keep = Keep(wavelength, footprint_m);
    norm += amplitude;
    if (keep > 0.0) {
      sum += amplitude * keep *
             (2.0 * ValueNoise(x / wavelength, y / wavelength, seed + 7919U * o) - 1.0);
    }
    amplitude *= 0.6;
    wavelength *= 0.5;
    if (keep == 0.0) {  // the finer octaves fade out too; they still count in the norm
      for (int rest = o + 1; rest < octaves; ++rest, amplitude *= 0.6) norm += amplitude;
      break;
    }
  }
  return norm > 0.0 ? sum / norm * 1.6 : 0.0;
}

FacadeStyle MakeFacadeStyle(int facade_style) {
  static const std::array<Vector3d, 6> kPalette = {
      Vector3d(0.62, 0.32, 0.24), Vector3d(0.78, 0.66, 0.44), Vector3d(0.86, 0.82, 0.74),
      Vector3d(0.58, 0.58, 0.56), Vector3d(0.66, 0.50, 0.38), Vector3d(0.74, 0.76, 0.80)};
  const auto s = static_cast<uint32_t>(facade_style);
  FacadeStyle style;
  style.seed = TextureHash(facade_style, 0, 0x66616361U);
  const double tint = 0.9 + 0.2 * TextureUnit(facade_style, 1, s);
  style.wall_rgb = kPalette[TextureHash(facade_style, 2, s) % kPalette.size()] * tint;
  style.frame_rgb = TextureUnit(facade_style, 3, s) < 0.5 ? Vector3d(0.92, 0.91, 0.88)
                                                          : Vector3d(0.22, 0.22, 0.24);
  style.floor_height_m = 3.0 + 0.6 * TextureUnit(facade_style, 4, s);
  style.bay_width_m = 2.6 + 1.2 * TextureUnit(facade_style, 5, s);
  style.window_width_m = style.bay_width_m * (0.42 + 0.22 * TextureUnit(facade_style, 6, s));
  style.window_height_m = style.floor_height_m * (0.42 + 0.16 * TextureUnit(facade_style, 7, s));
  style.sill_m = style.floor_height_m * (0.24 + 0.1 * TextureUnit(facade_style, 8, s));
  return style;
}

Eigen::Vector3d FacadeAlbedo(const FacadeStyle& style, uint32_t facade_seed, double u_m, double v_m,
                             double edge_length_m, double height_m, double footprint_m) {
  const uint32_t seed = style.seed ^ facade_seed;
  const double fp = footprint_m;
  // Plaster with stains, grain and spots.
  Vector3d rgb = style.wall_rgb * (1.0 + 0.25 * FractalNoise(u_m, v_m, seed, 2.5, 7, fp));
  rgb *= 1.0 - 0.35 * Spot(u_m, v_m, 0.5, 0.25, seed ^ 0x73706f74U, fp);
  rgb = Lerp(rgb, rgb * 0.62, Inside1(v_m, -1.0, 0.55, fp));                       // a dark plinth
  rgb = Lerp(rgb, style.frame_rgb * 0.9, Inside1(v_m, height_m - 0.45, 1e9, fp));  // the cornice
  const int64_t floor = static_cast<int64_t>(std::floor(v_m / style.floor_height_m));
  const double lv = v_m - floor * style.floor_height_m;
  if (floor > 0) rgb = Lerp(rgb, rgb * 0.82, Inside1(lv, -1.0, 0.16, fp) * Keep(0.16, fp));
  const int64_t bays = static_cast<int64_t>(std::floor((edge_length_m - 0.6) / style.bay_width_m));
  if (bays < 1) return rgb;
  const double start = (edge_length_m - bays * style.bay_width_m) / 2;
  const int64_t bay = static_cast<int64_t>(std::floor((u_m - start) / style.bay_width_m));
  if (bay < 0 || bay >= bays || (floor + 1) * style.floor_height_m > height_m - 0.3) return rgb;
  const double lu = u_m - start - bay * style.bay_width_m;
  const double x0 = (style.bay_width_m - style.window_width_m) / 2;
  const bool door = floor == 0 && bay == static_cast<int64_t>(TextureHash(0, 0, seed) % bays);
  const double y0 = door ? 0.0 : style.sill_m;
  const double y1 = door ? std::min(2.3, style.floor_height_m - 0.3) : y0 + style.window_height_m;
  const double frame = 0.08;
  rgb = Lerp(rgb, style.frame_rgb,
             InsideRect(lu, lv, x0 - frame, x0 + style.window_width_m + frame, y0 - frame,
                        y1 + frame, fp));
  if (!door) {  // a sill, wider than the window
    rgb = Lerp(
        rgb, style.frame_rgb * 0.8,
        InsideRect(lu, lv, x0 - 0.18, x0 + style.window_width_m + 0.18, y0 - 0.16, y0 - frame, fp));
  }
  const double in = InsideRect(lu, lv, x0, x0 + style.window_width_m, y0, y1, fp);
  if (in <= 0.0) return rgb;
  const Vector3d pane = door ? Vector3d(0.30, 0.20, 0.14) *
                                   (1.0 + 0.2 * FractalNoise(lu, lv, seed ^ 0x5u, 0.5, 3, fp))
                             : WindowAlbedo(style, seed, bay, floor, lu - x0, lv - y0, fp);
  return Lerp(rgb, pane, in);
}

Eigen::Vector3d RoofAlbedo(uint32_t seed, double x_m, double y_m, double footprint_m) {
  const double g = 0.42 + 0.10 * FractalNoise(x_m, y_m, seed, 3.0, 6, footprint_m);
  return Vector3d(g, g, g * 1.04);
}

GroundKind GroundKindOf(std::string_view class_name) {
  if (class_name == "road") return GroundKind::kRoad;
  if (class_name == "sidewalk") return GroundKind::kSidewalk;
  if (class_name == "plaza") return GroundKind::kPlaza;
  if (class_name == "lawn") return GroundKind::kLawn;
  if (class_name == "pond") return GroundKind::kPond;
  if (class_name == "footway") return GroundKind::kFootway;
  return GroundKind::kOther;
}

namespace {

// Asphalt with large repairs and manhole covers, one chance per 5 m cell.
Vector3d RoadAlbedo(double x, double y, double fp) {
  double g = 0.30 + 0.06 * FractalNoise(x, y, 0x726f6164U, 6.0, 5, fp) +
             0.05 * FractalNoise(x, y, 0x67726176U, 0.25, 3, fp);
  g *= 1.0 - 0.3 * Spot(x, y, 0.35, 0.2, 0x73746f6eU, fp);
  const int64_t ci = static_cast<int64_t>(std::floor(x / 5.0));
  const int64_t cj = static_cast<int64_t>(std::floor(y / 5.0));
  const double pick = TextureUnit(ci, cj, 0x6d616e68U);
  const double cx = (ci + 0.2 + 0.6 * TextureUnit(ci, cj, 0x1U)) * 5.0;
  const double cy = (cj + 0.2 + 0.6 * TextureUnit(ci, cj, 0x2U)) * 5.0;
  if (pick < 0.25) {
    const double r = std::hypot(x - cx, y - cy);
    g = g + (0.17 - g) * Inside1(r, -1.0, 0.32, fp) + 0.08 * Inside1(r, 0.22, 0.26, fp);
  } else if (pick < 0.45) {
    g += 0.07 * InsideRect(x, y, cx - 0.7, cx + 0.5, cy - 0.4, cy + 0.3, fp);
  }
  return Vector3d(g, g, g * 1.05);
}

Vector3d TiledAlbedo(double x, double y, double fp, double w, double h, const Vector3d& base,
                     double variation, uint32_t seed) {
  const Tile tile = TileAt(x, y, w, h, 0.012, fp);
  const double shade = 1.0 + variation * (2.0 * TextureUnit(tile.i, tile.j, seed) - 1.0) +
                       0.08 * FractalNoise(x, y, seed ^ 0x9U, 0.4, 4, fp);
  return Lerp(base * shade, base * 0.55, tile.joint);
}

Vector3d LawnAlbedo(double x, double y, double fp) {
  const Vector3d grass(0.27, 0.46, 0.19), dirt(0.45, 0.38, 0.26);
  Vector3d rgb = grass * (1.0 + 0.3 * FractalNoise(x, y, 0x6c61776eU, 4.0, 5, fp) +
                          0.25 * FractalNoise(x, y, 0x67726173U, 0.3, 3, fp));
  rgb *= 1.0 - 0.3 * Spot(x, y, 0.4, 0.3, 0x636c6f76U, fp);
  const double bare =
      std::clamp((FractalNoise(x, y, 0x64697274U, 10.0, 3, fp) - 0.45) * 4, 0.0, 1.0);
  rgb = Lerp(rgb, dirt, bare);
  // Flowers: one chance in twelve per 0.7 m cell.
  const int64_t ci = static_cast<int64_t>(std::floor(x / 0.7));
  const int64_t cj = static_cast<int64_t>(std::floor(y / 0.7));
  if (TextureUnit(ci, cj, 0x666c6f77U) < 1.0 / 12) {
    const double fx = (ci + 0.3 + 0.4 * TextureUnit(ci, cj, 0x3U)) * 0.7;
    const double fy = (cj + 0.3 + 0.4 * TextureUnit(ci, cj, 0x4U)) * 0.7;
    const Vector3d petal =
        TextureUnit(ci, cj, 0x5U) < 0.5 ? Vector3d(0.95, 0.9, 0.3) : Vector3d(0.92, 0.92, 0.92);
    rgb = Lerp(rgb, petal, Inside1(std::hypot(x - fx, y - fy), -1.0, 0.09, fp) * Keep(0.18, fp));
  }
  return rgb;
}

}  // namespace

Eigen::Vector3d GroundAlbedo(GroundKind kind, double x_m, double y_m, double footprint_m) {
  const double fp = footprint_m;
  switch (kind) {
    case GroundKind::kRoad:
      return RoadAlbedo(x_m, y_m, fp);
    case GroundKind::kSidewalk:
      return TiledAlbedo(x_m, y_m, fp, 0.6, 0.6, Vector3d(0.62, 0.61, 0.59), 0.14, 0x73696465U);
    case GroundKind::kPlaza:
      return TiledAlbedo(x_m, y_m, fp, 1.2, 0.8, Vector3d(0.78, 0.72, 0.60), 0.12, 0x706c617aU);
    case GroundKind::kFootway:
      return TiledAlbedo(x_m, y_m, fp, 0.22, 0.11, Vector3d(0.58, 0.33, 0.26), 0.18, 0x666f6f74U);
    case GroundKind::kLawn:
      return LawnAlbedo(x_m, y_m, fp);
    case GroundKind::kPond:
      return Vector3d(0.22, 0.32, 0.40) *
             (1.0 + 0.12 * FractalNoise(x_m, y_m, 0x706f6e64U, 3.0, 4, fp));
    case GroundKind::kOther:
      break;
  }
  return Vector3d(0.5, 0.5, 0.5) * (1.0 + 0.2 * FractalNoise(x_m, y_m, 0x6f746865U, 3.0, 6, fp));
}

Eigen::Vector3d PlinthAlbedo(double u_m, double v_m, double footprint_m) {
  return TiledAlbedo(u_m, v_m, footprint_m, 0.6, 0.3, Vector3d(0.66, 0.64, 0.6), 0.12, 0x706c696eU);
}

Eigen::Vector3d SkyColour(const Eigen::Vector3d& direction_map) {
  const double n = direction_map.norm();
  const double up = n > 0.0 ? std::clamp(direction_map.z() / n, 0.0, 1.0) : 0.0;
  return Lerp(Vector3d(0.80, 0.85, 0.92), Vector3d(0.42, 0.60, 0.86), std::sqrt(up));
}

Eigen::Vector3d VoidColour() { return Vector3d(0.56, 0.58, 0.60); }

double ShadeFactor(const Eigen::Vector3d& normal_map) {
  const Vector3d sun = Vector3d(0.45, -0.55, 0.70).normalized();
  return 0.62 + 0.45 * std::max(0.0, normal_map.dot(sun));
}

}  // namespace geolift::synth
