// Procedural textures of the synthetic campus's photos (issue 15): deterministic functions of a
// point in a surface's own 2D coordinates, so that the same point of a wall, roof or the ground
// looks the same from every camera (what lets SIFT match across views).
//
// Colours are RGB in [0, 1] (written to 8 bits as they are). Every texture takes the footprint of
// the sample on the surface (metres per sample): detail finer than a few footprints fades to its
// mean, so that far surfaces do not alias into view-dependent patterns.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string_view>

namespace geolift::synth {

// A 32-bit hash of two integers and a seed (the lattice of the noise and every per-cell choice).
uint32_t TextureHash(int64_t a, int64_t b, uint32_t seed);
// The hash as a number in [0, 1).
double TextureUnit(int64_t a, int64_t b, uint32_t seed);
// Value noise in [0, 1] on a unit lattice, smoothly interpolated.
double ValueNoise(double x, double y, uint32_t seed);
// Fractal noise of `octaves` octaves, the first of wavelength wavelength_m, each half the last,
// about zero mean and within [-1, 1]; octaves finer than about two footprints fade out.
double FractalNoise(double x, double y, uint32_t seed, double wavelength_m, int octaves,
                    double footprint_m);

// The look of one building's facades: colours and the window grid, from its facade style.
struct FacadeStyle {
  uint32_t seed = 0;
  Eigen::Vector3d wall_rgb = Eigen::Vector3d::Constant(0.6);
  Eigen::Vector3d frame_rgb = Eigen::Vector3d::Constant(0.9);
  double floor_height_m = 3.3;
  double bay_width_m = 3.0;  // one window per bay per floor
  double window_width_m = 1.4;
  double window_height_m = 1.6;
  double sill_m = 0.9;  // the window's bottom above the floor
};
FacadeStyle MakeFacadeStyle(int facade_style);

// A point of a wall: `u_m` along the facade edge from its start vertex, `v_m` above the building's
// foot; the facade (edge) of `edge_length_m` on a building `height_m` tall, told apart from the
// building's other facades by facade_seed.
Eigen::Vector3d FacadeAlbedo(const FacadeStyle& style, uint32_t facade_seed, double u_m, double v_m,
                             double edge_length_m, double height_m, double footprint_m);
// A roof point (map-anchored x, y in metres).
Eigen::Vector3d RoofAlbedo(uint32_t seed, double x_m, double y_m, double footprint_m);

enum class GroundKind { kRoad, kSidewalk, kPlaza, kLawn, kPond, kFootway, kOther };
// The ground kind of a polygon class ("road", "sidewalk", ...).
GroundKind GroundKindOf(std::string_view class_name);
// A ground point (map-anchored x, y in metres).
Eigen::Vector3d GroundAlbedo(GroundKind kind, double x_m, double y_m, double footprint_m);
// The side of a raised ground polygon (the plaza's edge): stone blocks; u along the edge, v up.
Eigen::Vector3d PlinthAlbedo(double u_m, double v_m, double footprint_m);

// The sky in direction `direction_map` (any length; z up), and the colour of the world below the
// horizon beyond the site.
Eigen::Vector3d SkyColour(const Eigen::Vector3d& direction_map);
Eigen::Vector3d VoidColour();

// Mild shading by the surface's unit normal (map frame): ambient light plus a fixed sun.
double ShadeFactor(const Eigen::Vector3d& normal_map);

}  // namespace geolift::synth
