// Synthetic campus scenes with exact ground truth, for tests and examples.
//
// A scene is a 2D GIS map of a campus (labelled polygons in a projected CRS: buildings as vertical
// prisms, roads, sidewalks, lawns, a pond and a raised plaza), cameras standing on the pavement at
// eye height, and 3D points sampled on facades, roofs and the ground with their observations in the
// cameras that see them (in front, inside the image, not occluded by a building). Every quantity is
// given in the map frame (CRS easting/northing/height in metres) and in an "SfM frame" that a
// similarity transform away, as a Structure-from-Motion reconstruction of the same scene would be.
//
// Conventions (COLMAP's): a pose cam_from_x maps x_cam = R * x + t; the camera looks along +z with
// x to the right and y down; the centre of the top-left pixel is (0.5, 0.5). A similarity b_from_a
// maps x_b = scale * R * x_a + translation.
//
// Polygon vertices lie on a 1/64 m grid in absolute map coordinates, so orientation tests on them
// are exact in double precision. Generation is deterministic for a seed: the random numbers come
// from std::mt19937_64 through this file's own uniform/normal transforms, not the standard
// distributions.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace geolift::synth {

// x_to = scale * rotation * x_from + translation.
struct Similarity3 {
  double scale = 1.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d Apply(const Eigen::Vector3d& x_from) const;
  Similarity3 Inverse() const;
};

// A rigid pose as COLMAP stores one: x_to = R(rotation) * x_from + translation.
struct RigidPose {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // unit, w >= 0
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Matrix3d RotationMatrix() const;
  Eigen::Vector3d Apply(const Eigen::Vector3d& x_from) const;
  // The origin of the "to" frame in the "from" frame (the camera centre): -R^T * t.
  Eigen::Vector3d Center() const;
};

enum class CameraModel { kPinhole, kSimpleRadial };
// COLMAP's model name: "PINHOLE" or "SIMPLE_RADIAL".
std::string_view CameraModelName(CameraModel model);

struct Intrinsics {
  CameraModel model = CameraModel::kPinhole;
  int width_px = 1024;
  int height_px = 768;
  // COLMAP order: PINHOLE fx, fy, cx, cy; SIMPLE_RADIAL f, cx, cy, k.
  std::vector<double> params;

  // The pixel of a point given in camera coordinates (COLMAP's projection, distortion included), or
  // nullopt when the point is not in front of the camera (z <= 0).
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& x_cam) const;
  // True for 0 <= x < width and 0 <= y < height.
  bool Contains(const Eigen::Vector2d& pixel) const;
};

// When a camera sees a point.
struct ViewLimits {
  double min_depth_m = 1.0;       // along the optical axis
  double max_distance_m = 150.0;  // from the camera centre
  // The largest angle between the view ray and the surface normal, for facades and roofs, and for
  // the ground (grazing views are not matched).
  double max_facade_incidence_deg = 80.0;
  double max_ground_incidence_deg = 87.0;
};

enum class CameraModelChoice { kPinhole, kSimpleRadial, kAlternating };

struct SynthOptions {
  uint64_t seed = 1;
  int epsg = 28992;
  // Map coordinates (easting, northing) of the site's south-west corner; snapped to the 1/64 m
  // grid.
  Eigen::Vector2d site_origin_m{90000.0, 450000.0};
  Eigen::Vector2d site_size_m{300.0, 300.0};  // east-west, north-south

  // Layout: a grid of roads (about one per 100 m) with sidewalks around every block.
  double road_width_m = 8.0;
  double sidewalk_width_m = 3.0;
  bool raised_plaza = true;  // one plaza block strip raised above the ground
  double plaza_height_m = 1.0;
  bool pond = true;

  // Buildings: the first has a courtyard, the second is L-shaped, the rest are rectangles.
  int buildings = 12;
  double min_building_height_m = 6.0;
  double max_building_height_m = 30.0;
  double levels_probability = 0.75;  // chance that a building carries a `levels` attribute

  // Points sampled before the visibility filter: per building on facades and roof, and on the
  // ground in front of the cameras (within ground_point_radius_m of the place that far ahead of a
  // camera). Points seen by fewer than min_track_length cameras are dropped; with ground-level
  // cameras only, no roof is ever seen.
  int points_per_building = 800;
  double roof_point_fraction = 0.15;
  int ground_points = 1500;
  double ground_point_radius_m = 15.0;
  int min_track_length = 2;

  // Cameras: `cameras` at eye height on sidewalks and the plaza, looking roughly horizontally at a
  // building, in walks of cameras_per_building a few metres (up to camera_step_m) apart;
  // `aerial_cameras` more (0 by default) high above the site, orbiting one building and looking
  // down at it, which see roofs.
  int cameras = 20;
  int cameras_per_building = 3;
  double camera_step_m = 8.0;
  int aerial_cameras = 0;
  int image_width_px = 1024;
  int image_height_px = 768;
  double focal_length_px = 880.0;  // each camera varies it by up to 5%
  CameraModelChoice camera_model = CameraModelChoice::kAlternating;  // even images PINHOLE
  double max_radial_k = 0.03;  // SIMPLE_RADIAL k is uniform in [-max, max]
  double min_eye_height_m = 1.5;
  double max_eye_height_m = 1.7;
  double max_tilt_deg = 8.0;  // optical axis within [-max/2, max] of the horizon
  double max_roll_deg = 2.0;
  double min_aerial_height_m = 40.0;
  double max_aerial_height_m = 60.0;
  int min_facade_points_per_camera = 40;  // a camera must see this many facade points
  ViewLimits view;

  // The SfM frame: sfm_from_map, or (nullopt) a random one: a uniformly random rotation, a
  // log-uniform scale in [min_sfm_scale, max_sfm_scale], and the SfM origin at a random place
  // within sfm_origin_offset_m of the site centre (so the translation is far away: about
  // scale * 460 km at the default origin).
  std::optional<Similarity3> sfm_from_map;
  double min_sfm_scale = 0.1;
  double max_sfm_scale = 10.0;
  double sfm_origin_offset_m = 200.0;

  // Noise, none by default. Point noise (map metres, isotropic) moves the SfM-frame points away
  // from the exact ones; pixel noise moves the stored observations. Map-frame points stay exact.
  double point_noise_sigma_m = 0.0;
  double pixel_noise_sigma_px = 0.0;
  // The errors of a sparse SfM model from a walk at street level (issue 15; none by default; SfM
  // frame only, by a random stream of their own, so the scene is otherwise unchanged): each point
  // moved along the ray from the first camera that sees it by a Gaussian error of
  // sfm_depth_noise_fraction times its distance from that camera (depth is what nearby views
  // measure worst: facade points leave their footprints' edges, ground points rise and sink), and
  // sfm_outlier_fraction of the points, mismatches, moved by up to sfm_outlier_range_m along each
  // axis.
  double sfm_depth_noise_fraction = 0.0;
  double sfm_outlier_fraction = 0.0;
  double sfm_outlier_range_m = 20.0;

  // OpenStreetMap-style map (off by default): every block's lawn covers the block's whole interior,
  // with the plaza, the pond and the buildings on top of it (as OSM landuse runs under footprints),
  // courtyards get no lawn of their own, and footways (class "footway", label pavement, at ground
  // level) cross the lawns from side to side, overlapping the lawns, each other and buildings. The
  // true surface at each place is the polygon of the highest label priority there (LabelPriority);
  // TrueSurfacePolygonAt and friends answer by that rule, and the ground points follow it.
  bool osm_overlaps = false;
  int footways_per_block = 2;  // alternately east-west and north-south
  double footway_width_m = 2.5;

  // The share of buildings whose map record has no height_m and no levels (rounded to a whole
  // number of buildings, chosen by a generator of their own so the scene is otherwise unchanged);
  // their true height stays in MapPolygon::height_m and ground_truth.json.
  double no_height_share = 0.0;

  // Facade points lie at base + height * U(m, 1 - m) for m = facade_margin_fraction: 0.02 keeps
  // them 2% off the foot and the roof edge; 0 reaches the roof edge, so that the roof of a building
  // can be found from the upper envelope of its facade points.
  double facade_margin_fraction = 0.02;
  // The share of the facade points that lie on the roof edge itself (z = base + height), as the
  // roofline against the sky gives SfM strong features; 0 by default.
  double roof_edge_point_fraction = 0.0;

  // Ground cameras that photograph whole buildings (off by default): each is tilted up so that the
  // roof edge of the building it looks at is in the image (rejecting places too close for that),
  // and the walks visit the buildings without a height attribute first.
  bool see_roof_edges = false;
  double max_roof_tilt_deg = 35.0;  // the steepest such tilt

  // A walk round one block (issue 15; off by default), as a person photographing a campus for SfM
  // would take it: the ground cameras stand camera_step_m apart along the sidewalk of the block
  // with the most buildings (counter-clockwise from a random place, on round the block again if
  // the walk is longer), each looking into the block and 30 degrees ahead (jittered by up to 15
  // degrees), so that consecutive photos overlap; cameras_per_building is not used.
  bool block_walk = false;
  // One camera for every database photo (issue 15; off by default): the intrinsics of the first
  // camera for all (as one phone takes them), so that SfM can share them. Test cameras keep
  // their own.
  bool same_camera = false;

  // Repeated facades (issue 15; 0 = none): a row of this many identical buildings (the same
  // rectangular footprint, unturned, the same height and levels, and one facade style, so their
  // photos look alike) along the south side of one block, in addition to `buildings`; a photo of
  // one matches the others, which is what makes a wrong pose with many inliers.
  int repeated_facades = 0;
  // Every second building of the row gets a one-storey annex on its front (3 m deep, 4 m high):
  // the same design in different surroundings, as real places have them, so that a twin's pose
  // meets something the map knows (the annex hides the twin's lower facade).
  bool row_annexes = false;
  // Buildings across the street from the row (issue 15; off by default; needs repeated_facades):
  // the row stands on the south side of a block that has a block south of it, and along the north
  // side of that block's lawn runs a row of ordinary buildings facing it, with a 6 m passage
  // before each twin at a different place along its facade. Every test camera stands 1 m back in
  // such a passage, looking at the twin across the street: the spots one or more facade periods
  // along (where the other twins make the same photo) fall inside the buildings across, and those
  // buildings stay out of the test camera's view, so the photo cannot tell the spots apart but the
  // map can. The database walks visit the row's twins first.
  bool row_across = false;

  // Test cameras (issue 15; none by default): ground cameras like the database ones (eye height on
  // a sidewalk or the plaza), each within max_test_offset_m of a database camera and looking at
  // the building that one looks at, the heading jittered by up to max_test_yaw_deg; away from every
  // database camera (farther than min_test_distance_m or turned by more than min_test_angle_deg)
  // and seeing at least min_facade_points_per_camera tracked facade points. Placed by a random
  // stream of their own after everything else, so the scene is otherwise unchanged. With repeated
  // facades, every other one (the first, third, ...) looks at a building of the row. They add no
  // observations and are not in the SfM model: SynthScene::test_cameras.
  int test_cameras = 0;
  double min_test_distance_m = 3.0;
  double min_test_angle_deg = 20.0;
  double max_test_yaw_deg = 25.0;
  double max_test_offset_m = 12.0;

  // Throws geolift::Error naming the first option that makes no sense.
  void Check() const;
};

enum class Surface { kFacade, kRoof, kGround };
std::string_view SurfaceName(Surface surface);  // "facade", "roof", "ground"

struct MapPolygon {
  int id = 0;
  // The canonical label (building, plants, pavement, water) and the source's `class` attribute
  // (building, road, sidewalk, plaza, lawn, pond).
  std::string label;
  std::string class_name;
  std::vector<Eigen::Vector2d> exterior;            // map frame; counter-clockwise; not closed
  std::vector<std::vector<Eigen::Vector2d>> holes;  // clockwise; not closed
  std::optional<double> height_m;                   // buildings: roof above the base
  double base_height_m = 0.0;  // the ground (or the building's foot) above the map's zero
  std::optional<int> levels;
  // Buildings: whether the map record carries height_m (and levels); when false the height is
  // truth only (SynthOptions::no_height_share).
  bool height_in_map = true;
  // Buildings: the look their facades get in rendered photos (synthetic_photos.h), 1-based; unique
  // per building except in the row of repeated facades, which shares one.
  int facade_style = 0;

  bool IsBuilding() const { return height_m.has_value(); }
};

struct SynthCamera {
  int image_id = 0;  // COLMAP image id, 1-based; the COLMAP camera id is the same
  std::string name;  // image file name, e.g. "img_0001.jpg"
  Intrinsics intrinsics;
  RigidPose cam_from_map;
  RigidPose cam_from_sfm;
  Eigen::Vector3d center_map = Eigen::Vector3d::Zero();
  bool aerial = false;
  int ground_polygon_id = 0;  // the polygon the camera stands on (or hovers over)
};

struct Observation {
  int camera_index = 0;   // into SynthScene::cameras
  int point2d_index = 0;  // index in that image's POINTS2D
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
};

struct SynthPoint {
  int point3d_id = 0;  // COLMAP id, 1-based
  Surface surface = Surface::kGround;
  int polygon_id = 0;             // the building (facade, roof) or the ground polygon
  std::optional<int> ring_index;  // facades: 0 the exterior, 1... the holes
  std::optional<int> edge_index;  // facades: the edge from vertex i to vertex i + 1 of that ring
  Eigen::Vector3d xyz_map = Eigen::Vector3d::Zero();      // exactly on the surface
  Eigen::Vector3d normal_map = Eigen::Vector3d::UnitZ();  // outward unit normal of the surface
  Eigen::Vector3d xyz_sfm = Eigen::Vector3d::Zero();      // sfm_from_map(xyz_map) + point noise
  std::array<uint8_t, 3> rgb{};
  std::vector<Observation> observations;  // by camera index, increasing
};

struct SynthScene {
  SynthOptions options;
  Eigen::Vector2d site_min_map = Eigen::Vector2d::Zero();  // the snapped origin
  Eigen::Vector2d site_max_map = Eigen::Vector2d::Zero();
  std::vector<MapPolygon> polygons;  // ids 1..n in order
  std::vector<SynthCamera> cameras;
  std::vector<SynthPoint> points;  // ids 1..n in order
  // Cameras away from the database ones (SynthOptions::test_cameras), named "test_0001.jpg", ...;
  // their image_id counts them from 1; no observations refer to them.
  std::vector<SynthCamera> test_cameras;
  // The polygon ids of the row of repeated facades (SynthOptions::repeated_facades), west to east.
  std::vector<int> repeated_building_ids;
  // The polygon ids of the buildings across the street from it (SynthOptions::row_across), west to
  // east.
  std::vector<int> across_building_ids;
  Similarity3 sfm_from_map;
  Similarity3 map_from_sfm;

  const MapPolygon& Polygon(int id) const;  // throws geolift::Error for an unknown id
};

// The campus for these options (which are checked first).
SynthScene GenerateSyntheticCampus(const SynthOptions& options);

// The options of the acceptance scene of issue 12 (tests/acceptance_db_test.cc and
// bench/run_truth_campus.sh): an OSM-style map with a third of the buildings without a height
// attribute, street-level cameras (three per building) that see every roof edge, facade points up
// to the roof edge, and no roof points. `small` gives a quick scene for the test.
SynthOptions AcceptanceOptions(bool small);

// A walk round one block that gives a sparse, noisy SfM model like the one COLMAP makes of the
// walk's photos (bench/build_synth_colmap.sh): 30 cameras 4 m apart looking into the block, few
// ground points (most of them where the cameras look, far from the facades), facade points with
// depth errors of 2% of their distance (decimetres to a metre: many land outside their
// footprints), 2% outliers. The ground is at 0 (and the raised plaza's 1 m) exactly.
SynthOptions SparseWalkOptions();

// ---- Truth queries, by the label priority rule of the issue: building > water > pavement >
// plants > unknown (4, 3, 2, 1, 0; other labels 0).
int LabelPriority(std::string_view label);
// The id of the polygon whose surface is at map point p: of the polygons whose interior contains
// p, the one with the highest label priority (on a tie the later one); nullopt outside every
// polygon (points on boundaries may go either way).
std::optional<int> TrueSurfacePolygonAt(const SynthScene& scene, const Eigen::Vector2d& p_map);
// The true ground height at p: the foot of the building there, or the height of the ground
// polygon on top; nullopt outside the map.
std::optional<double> TrueGroundHeightAt(const SynthScene& scene, const Eigen::Vector2d& p_map);
// The label of the true surface at p ("unknown" outside the map).
std::string TrueLabelAt(const SynthScene& scene, const Eigen::Vector2d& p_map);
// Whether p is inside the polygon (its exterior and none of its holes; points on the boundary may
// go either way).
bool PolygonContains(const MapPolygon& polygon, const Eigen::Vector2d& p_map);
// geolift's label id of a canonical label (0 unknown, 1 building, 2 plants, 3 pavement, 4 water).
uint8_t TruthLabelId(std::string_view label);

// The exact picture a camera takes of the true scene (building prisms, the raised plaza and the
// ground as the priority rule resolves it, over the site; nothing beyond it), ray-cast through the
// centre of every pixel (COLMAP's convention, distortion undone exactly as geolift::Camera does):
// the depth along the optical axis in metres (NaN where the ray hits nothing) and the label id
// of the surface hit, in geolift's legend (0 unknown, 1 building, 2 plants, 3 pavement, 4 water,
// 5 sky: a ray that misses is sky when it points up, unknown otherwise), as `geolift context`
// writes them. Row-major, height x width.
struct TruthMaps {
  int width = 0;
  int height = 0;
  std::vector<float> depth_m;
  std::vector<uint8_t> labels;
};
TruthMaps RenderTruth(const SynthScene& scene, const SynthCamera& camera);
// The same for one ray, through any pixel position.
struct TruthHit {
  std::optional<double> depth_m;  // nullopt: nothing is hit
  uint8_t label_id = 0;
};
TruthHit TruthAtPixel(const SynthScene& scene, const SynthCamera& camera,
                      const Eigen::Vector2d& pixel);
// {"0": "unknown", "1": "building", ...}: the legend of RenderTruth's labels.
std::string TruthLegendJson();

// Occlusion: true when the segment from `from_map` to just short of `to_map` passes through the
// interior of a building prism (footprint x [base, base + height]) or of a raised ground polygon
// (footprint x [0, base]).
bool SegmentBlocked(const std::vector<MapPolygon>& polygons, const Eigen::Vector3d& from_map,
                    const Eigen::Vector3d& to_map);

// The pixel at which `camera` sees a surface point with outward normal `normal_map`, or nullopt
// when it does not: behind or too close or too far, outside the image, seen from behind or at too
// grazing an angle, or occluded (SegmentBlocked).
std::optional<Eigen::Vector2d> ObservePoint(const std::vector<MapPolygon>& polygons,
                                            const SynthCamera& camera,
                                            const Eigen::Vector3d& xyz_map,
                                            const Eigen::Vector3d& normal_map, Surface surface,
                                            const ViewLimits& limits);

// The rotation of a camera at `center` looking at `target` with x right and y down (the image's up
// is as near the map's +z as it can be), turned by `roll_rad` about the optical axis.
Eigen::Quaterniond CamFromMapRotationLookingAt(const Eigen::Vector3d& center,
                                               const Eigen::Vector3d& target,
                                               double roll_rad = 0.0);

struct SceneStats {
  int polygons = 0;
  int buildings = 0;
  std::map<std::string, int> polygons_per_label;
  std::map<std::string, int> polygons_per_class;
  int cameras = 0;
  int aerial_cameras = 0;
  int points = 0;
  std::map<std::string, int> points_per_surface;
  int observations = 0;
  double mean_track_length = 0.0;
};
SceneStats ComputeStats(const SynthScene& scene);

// ---- Writers. Doubles are written in their shortest round-trip form.

// GeoJSON FeatureCollection with a named CRS (urn:ogc:def:crs:EPSG::N) and per feature the
// properties id, class, height_m (buildings), levels (where set), base_height_m (where not 0).
std::string MapGeoJson(const SynthScene& scene);

// COLMAP text model in the SfM frame; camera id == image id; only tracked points.
struct ColmapText {
  std::string cameras;
  std::string images;
  std::string points3d;
};
ColmapText ColmapTextModel(const SynthScene& scene);
// The same with every image's 2D points given (points2d[i] for scene.cameras[i], e.g. all the
// keypoints of a photo): the observations index into them (Observation::point2d_index; ERROR is
// the mean distance of the projections to the observations' pixels), and 2D points no observation
// refers to are written with POINT3D_ID -1.
ColmapText ColmapTextModel(const SynthScene& scene,
                           const std::vector<std::vector<Eigen::Vector2d>>& points2d);

// sfm_x,sfm_y,sfm_z,map_x,map_y,map_z: every building's exterior corners at its foot and roof.
// With with_heights = false, map_z is left empty on every row (corners clicked on a 2D map).
std::string GcpCsv(const SynthScene& scene, bool with_heights = true);

// GCPs as a person clicks them: corners of buildings, each map coordinate written (map_x, map_y,
// and map_z when with_heights) moved by its own independent Gaussian error of click_sigma_m,
// deterministic for the seed. The SfM coordinates stay exact.
struct GcpOptions {
  bool with_heights = true;
  bool foot_only = false;  // only the corners at the foot (ground level)
  // Corners per building, spread evenly along its exterior (vertex 0, n/k, 2n/k, ...); nullopt
  // every corner.
  std::optional<int> corners_per_building;
  double click_sigma_m = 0.0;
  uint64_t seed = 1;
  void Check() const;
};
std::string GcpCsv(const SynthScene& scene, const GcpOptions& options);

// map_from_sfm at the top level ({"scale", "rotation", "translation"}: x_map = scale * R * x_sfm +
// t), sfm_from_map, and per camera its map-frame pose.
std::string GroundTruthJson(const SynthScene& scene);

// {"name", "width", "height", "model", "params", "qvec", "tvec", "crs"}: x_cam = R(qvec) * x_map +
// tvec.
std::string CameraJson(const SynthScene& scene, const SynthCamera& camera);
// The per-camera file's name: the image name's stem plus ".json".
std::string CameraJsonFileName(const SynthCamera& camera);
// The angle between the optical axes of two cameras, in degrees.
double OpticalAxisAngleDeg(const SynthCamera& a, const SynthCamera& b);

std::string ReadmeMarkdown(const SynthScene& scene, std::string_view command_line);

// What WriteScene writes beyond the standard files (nothing by default).
struct WriteOptions {
  // gcp_noisy.csv: foot corners (two per building) with map_x, map_y, map_z each clicked with an
  // independent Gaussian error of this sigma.
  std::optional<double> gcp_click_sigma_m;
  uint64_t gcp_seed = 1;
  // truth/<image name>/depth.npy (float32, metres along the optical axis, NaN: no hit) and
  // labels.npy (uint8), and truth/labels.json (the legend), for every camera (RenderTruth).
  bool truth_maps = false;
};
// The GCP options of gcp_noisy.csv for a click sigma and seed.
GcpOptions NoisyGcpOptions(double click_sigma_m, uint64_t seed);

// Writes out_dir/map.geojson, out_dir/sfm/{cameras,images,points3D}.txt, out_dir/gcp.csv (and
// gcp_2d.csv),
// out_dir/ground_truth.json, out_dir/cameras/<stem>.json and out_dir/README.md, creating folders;
// with test cameras, their exact poses in out_dir/test_photos/ground_truth/<stem>.json (the camera
// file format of core/camera_file.h); and what `write` asks for.
void WriteScene(const SynthScene& scene, const std::filesystem::path& out_dir,
                std::string_view command_line, const WriteOptions& write = {});
// truth/<image name>/{depth,labels}.npy and truth/labels.json under out_dir.
void WriteTruthMaps(const SynthScene& scene, const std::filesystem::path& out_dir);

}  // namespace geolift::synth
