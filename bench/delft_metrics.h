// Quality measures of a lifted city model (CityJSON) against a classified lidar point cloud, so
// that geolift's model of Delft and 3dfier's can be compared on the same numbers. Used by the tool
// geolift-bench-delft-metrics (bench/delft_metrics.cc) and its test. The definitions of every
// measure are written out beside ComputeMetrics below.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace geolift::bench {

struct Vec3 {
  double x = 0;
  double y = 0;
  double z = 0;
};

// One face of a geometry: the outer ring first, then the holes, as indices into
// CityModel::vertices, plus its semantic surface type ("RoofSurface", ...; empty when none).
struct ModelFace {
  std::vector<std::vector<uint32_t>> rings;
  std::string semantic;
};

// The geometry retained for one city object: its highest-LoD surface or solid geometry.
struct ModelObject {
  std::string id;
  std::string type;           // CityJSON object type, "Building", "Road", ...
  std::string geometry_type;  // "Solid", "MultiSurface", ...; empty when the object has none
  double lod = 0;
  std::vector<ModelFace> faces;  // every face of the geometry, flattened
  // For Solid / MultiSolid / CompositeSolid: solids[solid][shell] lists indices into `faces`.
  std::vector<std::vector<std::vector<size_t>>> solids;
};

struct CityModel {
  std::string version;
  bool has_transform = false;
  std::vector<Vec3> vertices;  // metres, transform applied
  std::vector<ModelObject> objects;
  std::map<std::string, size_t> objects_per_type;  // every city object, with geometry or not
};

// Parses a CityJSON 1.0 / 1.1 / 2.0 document, with or without "transform". Keeps, per object, the
// geometry of the highest LoD among its MultiSurface, CompositeSurface, Solid, MultiSolid and
// CompositeSolid geometries (the first one on a tie); other geometry types are ignored. Throws
// geolift::Error on a malformed document.
CityModel ParseCityJson(const nlohmann::json& doc);
CityModel ReadCityJsonFile(const std::filesystem::path& path);

struct LidarPoint {
  double x_m = 0;
  double y_m = 0;
  double z_m = 0;
  uint8_t classification = 0;  // LAS class
};

// Reads LAS files with geolift's reader, keeping only the points whose class is in `classes`
// (all points when `classes` is empty); `total_read` receives the number of points in the files.
std::vector<LidarPoint> ReadLasPoints(const std::vector<std::filesystem::path>& paths,
                                      const std::vector<uint8_t>& classes, size_t* total_read);

struct MetricsOptions {
  // Vertices closer than this (3D, Euclidean; below 0.999 of it, so that the vertices of a grid of
  // this spacing stay apart) are the same vertex (union-find, so transitive).
  double vertex_merge_tolerance_m = 0.001;
  // A face is non-vertical when |n_z| of its unit normal exceeds this; up when n_z > it, down when
  // n_z < -it.
  double vertical_normal_z = 0.1;
  // A roof whose vertices span at most this in z is flat: one roof height for the whole building.
  double flat_roof_tolerance_m = 0.001;
  // Objects with fewer matched points are left out of the per-object aggregates.
  size_t min_points = 10;
  // Two boundary edges are the two sides of a crack when, in 2D, they are collinear within
  // crack_lateral_tolerance_m and overlap by more than crack_min_overlap_m.
  double crack_min_overlap_m = 0.01;
  double crack_lateral_tolerance_m = 0.01;
  // A crack pair whose z differs by at most this at both ends of the overlap closes in 3D (a
  // T-junction, topological only); otherwise it is a height mismatch.
  double crack_closed_dz_m = 0.01;
  std::vector<uint8_t> building_classes = {6};
  std::vector<uint8_t> ground_classes = {2, 9};
};

struct ObjectError {
  std::string id;
  std::string type;
  size_t point_count = 0;
  double median_abs_error_m = 0;     // NaN without points
  double median_signed_error_m = 0;  // model minus point; NaN without points
};

struct SurfaceErrorStats {
  size_t count = 0;                // objects evaluated
  size_t with_points = 0;          // objects with at least min_points matched points
  double median_of_medians_m = 0;  // over the objects with at least min_points points; NaN if none
  double mean_of_medians_m = 0;
  double overall_median_m = 0;         // median |error| over every matched (object, point) pair
  double overall_signed_median_m = 0;  // the same, signed (model minus point)
  size_t matched_points = 0;           // (object, point) pairs
  std::vector<ObjectError> per_object;
};

// Crack pairs (two boundary edges facing each other) between objects of two given types.
struct CrackPairStats {
  size_t pairs = 0;
  double overlap_length_m = 0;  // sum of the pairs' 2D overlaps (each gap counted once)
  double median_dz_m = 0;       // median over pairs of the larger |dz| at the overlap's ends
};

struct Metrics {
  std::string version;
  size_t vertex_count = 0;
  size_t face_count = 0;  // faces of the retained geometries of every object
  std::map<std::string, size_t> objects_per_type;
  size_t points_used = 0;  // points given whose class is a building or ground class

  SurfaceErrorStats buildings;
  size_t buildings_without_roof = 0;  // building objects with geometry but no roof face
  size_t roof_fallback_points = 0;    // non-flat roofs: footprint points under no roof face

  SurfaceErrorStats ground;

  size_t solids = 0;  // solids of Building / BuildingPart objects checked
  size_t open_solids = 0;
  size_t misoriented_solids = 0;
  size_t negative_volume_solids = 0;
  size_t non_solid_buildings = 0;  // buildings whose retained geometry is not a solid

  size_t crack_surface_faces = 0;
  size_t boundary_edges = 0;
  size_t crack_edges = 0;
  double crack_length_m = 0;
  size_t crack_edges_height_mismatch = 0;
  double crack_length_height_mismatch_m = 0;
  // Keyed "TypeA/TypeB" with the names in alphabetical order.
  std::map<std::string, CrackPairStats> crack_pairs_by_types;
};

// Computes every measure of `model` against `points` (definitions in delft_metrics.cc's header
// comment and in the tool's --help).
Metrics ComputeMetrics(const CityModel& model, const std::vector<LidarPoint>& points,
                       const MetricsOptions& options = {});

// The JSON report; NaN values become null. Per-object lists only when `per_object`.
nlohmann::json MetricsToJson(const Metrics& metrics, bool per_object);
// The human-readable table.
std::string FormatMetricsTable(const Metrics& metrics);

}  // namespace geolift::bench
