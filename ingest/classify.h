// Point classes against the map: a ground filter in the spirit of SMRF (Pingel, Clarke and McBride
// 2013, "An improved simple morphological filter for the terrain classification of airborne LIDAR
// data") made aware of the map's building footprints, then buildings, water and vegetation where
// the map tells them. Pure computation: no database (classify_db.h stores the classes).
//
// The filter, step by step:
//  1. a minimum surface: the lowest point of each grid cell, leaving out the points inside a
//     building footprint or within `seed_buffer_m` of its edges (facades and roofs are never
//     terrain; a footprint's ground comes from the ground around it), and first the points within
//     `facade_band_m` of its edges too (see 3a), and with the ground under each ground-level
//     camera (`camera_eye_height_m` below it), whose interpolation bounds the points that seed
//     (`camera_rise_m`, `camera_slope`);
//  2. progressive opening of that surface by square windows of radius 1, 2, ... cells up to
//     `max_window_m`; a cell whose surface drops by more than `slope` x the window's radius (in
//     metres) at a step holds an object, not ground. Cells without points are no data (not
//     interpolated first), so sparse clouds with a few ground points among facades work too;
//  3. the provisional ground: the minimum surface of the cells left, interpolated across the
//     others (a harmonic fill, coarse to fine);
//  3a. the facade band: the points outside the footprints between `seed_buffer_m` and
//     `facade_band_m` of their edges that stand no more than `facade_band_rise_m` above that
//     ground join the minimum surface, and steps 2 and 3 run again. SfM seen from the street puts
//     lower-facade points metres outside their footprints (depth errors, the alignment) and sees
//     little ground beside the facades: the lowest point of a cell there is often a facade point
//     2-3 m up, which the opening keeps as terrain where the nearest ground points are 20 m away
//     (a rise the slope allows). Lidar's ground beside the facades passes the test;
//  4. every point is ground when within `elevation_threshold_m` + `elevation_scaling` x the local
//     slope of that surface (above or below); ground inside a water polygon is water (9); a point
//     above the ground by more than `building_min_height_m` inside a footprint or within
//     `building_buffer_m` of its edges is building (6); above the ground inside a vegetation
//     polygon (plants) by more than `vegetation_min_height_m`, high vegetation (5); anything else
//     unclassified (1).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace geolift::ingest {

// ASPRS LAS classification codes geolift writes.
enum AsprsClass : uint8_t {
  kUnclassified = 1,
  kGround = 2,
  kHighVegetation = 5,
  kBuilding = 6,
  kWater = 9,
};

struct GroundFilterOptions {
  double cell_m = 1.0;         // grid cell of the minimum surface
  double slope = 0.15;         // rise over run that terrain does not exceed
  double max_window_m = 18.0;  // the largest opening window's radius: objects up to ~2x wide
  double elevation_threshold_m = 0.5;    // a point this close to the ground surface is ground
  double elevation_scaling = 1.25;       // ... plus this times the surface's local slope
  double seed_buffer_m = 1.0;            // points this close to a footprint's edge seed no ground
  double building_buffer_m = 1.0;        // points this close to a footprint's edge can be building
  double building_min_height_m = 0.5;    // ... when this far above the ground
  double vegetation_min_height_m = 0.5;  // inside a plants polygon, above the ground: vegetation
  double mask_cell_m = 0.25;             // raster of the map's polygons for the point tests
  double facade_band_m = 5.0;       // points this close to a footprint's edge seed the ground ...
  double facade_band_rise_m = 0.5;  // ... only this close to the ground found without them
  // Ground-level cameras as ground samples: a camera outside the footprints standing at most
  // camera_ground_max_m above the low points around it (the 5th percentile of those within
  // camera_search_m) stands on the ground, camera_eye_height_m above it. 0 turns it off.
  double camera_eye_height_m = 1.6;
  double camera_ground_max_m = 3.0;
  double camera_search_m = 40.0;
  // ... and the ground's bounds: no point seeds the ground farther above or below the ground under
  // the cameras (interpolated between them) than camera_rise_m plus camera_slope times its distance
  // from the nearest of them. A sparse SfM model's mismatches and far facades' points metres off
  // their walls stand alone where nothing else is seen: the opening has nothing to compare them
  // with, and they would carry the ground up (or down) with them.
  double camera_rise_m = 0.5;
  double camera_slope = 0.03;
  // Whether points inside a footprint or within seed_buffer_m of its edges can be ground (lidar:
  // passages, the pavement along the walls). SfM seen from the street (ClassifyReconstruction sets
  // it false for aligned SfM) sees the walls' feet there, whose lowest half metre would pass for
  // ground and lift the ground beside every building: they stay unclassified.
  bool ground_near_footprints = true;

  void Check() const;
};

// A polygon of the map in the points' frame: its exterior ring first, then its holes, each without
// the closing point.
using MapPolygon = std::vector<std::vector<Eigen::Vector2d>>;

struct ClassifyInput {
  std::vector<Eigen::Vector3d> xyz;      // map frame (project CRS, any origin shift)
  std::vector<MapPolygon> buildings;     // footprints, same frame
  std::vector<MapPolygon> water;         // optional
  std::vector<MapPolygon> vegetation;    // optional (the map's plants)
  std::vector<Eigen::Vector3d> cameras;  // optional: the reconstruction's camera centres
};

struct ClassifyResult {
  std::vector<uint8_t> classification;  // an ASPRS code per input point
  int64_t ground_cells = 0;             // cells of the grid that seeded the ground surface
  int64_t object_cells = 0;             // cells the opening found to hold objects
  int64_t cells = 0;                    // all cells of the grid
  bool has_ground = false;              // false: no cell could seed a ground surface
  int64_t ground_cameras = 0;           // cameras taken as standing on the ground
  int64_t band_points = 0;              // facade band points that stood low enough to seed
};

// Classifies every point. A cloud whose extent would make a grid of more than 50 million cells is
// classified over the central 99.8% of its points in x and y (stray SfM points far off stay
// unclassified). Throws Error for options that do not hold (Check) or a site still too large.
ClassifyResult ClassifyPoints(const ClassifyInput& input, const GroundFilterOptions& options);

// The share of points whose ground / non-ground decision (class 2 or not) agrees, over the points
// both give a class (0 is no class: points without a source class are left out).
struct GroundAgreement {
  int64_t compared = 0;
  int64_t agreeing = 0;
  double share() const { return compared ? static_cast<double>(agreeing) / compared : 0.0; }
};
GroundAgreement CompareGround(const std::vector<uint8_t>& ours, const std::vector<int16_t>& source);

}  // namespace geolift::ingest
