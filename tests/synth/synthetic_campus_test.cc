#include "tests/synth/synthetic_campus.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.h"

namespace geolift::synth {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;
using Ring = std::vector<Vector2d>;

constexpr double kPi = 3.14159265358979323846;

// ---- Scratch folders and files.

class ScratchDir {
 public:
  ScratchDir() {
    static std::atomic<int> counter{0};
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            fmt::format("synth_test_{}_{}_{}", ::getpid(), info ? info->name() : "x", counter++);
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  EXPECT_TRUE(in) << path;
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// The files of a folder, by path relative to it, with their bytes.
std::map<std::string, std::string> ReadTree(const std::filesystem::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(root)) {
    if (entry.is_regular_file()) {
      files[std::filesystem::relative(entry.path(), root).string()] = ReadFile(entry.path());
    }
  }
  return files;
}

// ---- An independent camera model: COLMAP's quaternion convention and projection.

Matrix3d MatrixFromQuaternion(double w, double x, double y, double z) {
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  w /= n, x /= n, y /= n, z /= n;
  Matrix3d r;
  r << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),   //
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return r;
}

Vector2d ProjectIndependently(const std::string& model, const std::vector<double>& params,
                              const Vector3d& x_cam) {
  const double u = x_cam.x() / x_cam.z(), v = x_cam.y() / x_cam.z();
  if (model == "PINHOLE") return {params[0] * u + params[2], params[1] * v + params[3]};
  EXPECT_EQ(model, "SIMPLE_RADIAL");
  const double factor = 1.0 + params[3] * (u * u + v * v);
  return {params[0] * u * factor + params[1], params[0] * v * factor + params[2]};
}

// ---- A tiny COLMAP text parser.

struct ParsedCamera {
  std::string model;
  int width = 0, height = 0;
  std::vector<double> params;
};
struct ParsedPoint2d {
  double x = 0, y = 0;
  long point3d_id = -1;
};
struct ParsedImage {
  double qvec[4] = {};
  double tvec[3] = {};
  int camera_id = 0;
  std::string name;
  std::vector<ParsedPoint2d> points2d;
};
struct ParsedPoint3d {
  Vector3d xyz = Vector3d::Zero();
  int rgb[3] = {};
  double error = 0;
  std::vector<std::pair<int, int>> track;  // image id, point2d index
};
struct ParsedModel {
  std::map<int, ParsedCamera> cameras;
  std::map<int, ParsedImage> images;
  std::map<long, ParsedPoint3d> points;
  std::vector<std::string> comments;  // of all three files, in order
};

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

ParsedModel ParseColmap(const std::filesystem::path& dir) {
  ParsedModel model;
  for (const std::string& line : Lines(ReadFile(dir / "cameras.txt"))) {
    if (line.starts_with("#")) {
      model.comments.push_back(line);
      continue;
    }
    std::istringstream in(line);
    int id = 0;
    ParsedCamera camera;
    in >> id >> camera.model >> camera.width >> camera.height;
    for (double p; in >> p;) camera.params.push_back(p);
    EXPECT_TRUE(model.cameras.emplace(id, camera).second) << "duplicate camera " << id;
  }
  const std::vector<std::string> image_lines = Lines(ReadFile(dir / "images.txt"));
  for (size_t i = 0; i < image_lines.size(); ++i) {
    if (image_lines[i].starts_with("#")) {
      model.comments.push_back(image_lines[i]);
      continue;
    }
    std::istringstream in(image_lines[i]);
    int id = 0;
    ParsedImage image;
    in >> id;
    for (double& q : image.qvec) in >> q;
    for (double& t : image.tvec) in >> t;
    in >> image.camera_id >> image.name;
    EXPECT_FALSE(in.fail()) << image_lines[i];
    EXPECT_LT(i + 1, image_lines.size()) << "image " << id << " has no POINTS2D line";
    std::istringstream points(image_lines.at(++i));
    for (ParsedPoint2d p; points >> p.x >> p.y >> p.point3d_id;) image.points2d.push_back(p);
    EXPECT_TRUE(model.images.emplace(id, image).second) << "duplicate image " << id;
  }
  for (const std::string& line : Lines(ReadFile(dir / "points3D.txt"))) {
    if (line.starts_with("#")) {
      model.comments.push_back(line);
      continue;
    }
    std::istringstream in(line);
    long id = 0;
    ParsedPoint3d point;
    in >> id >> point.xyz.x() >> point.xyz.y() >> point.xyz.z() >> point.rgb[0] >> point.rgb[1] >>
        point.rgb[2] >> point.error;
    EXPECT_FALSE(in.fail()) << line;
    for (std::pair<int, int> t; in >> t.first >> t.second;) point.track.push_back(t);
    EXPECT_TRUE(model.points.emplace(id, point).second) << "duplicate point " << id;
  }
  return model;
}

// ---- Exact plane geometry on the 1/64 m grid: differences and their products are exact doubles.

bool OnGrid(double v) { return v * 64.0 == std::round(v * 64.0) && std::abs(v) < 0x1p40; }

int Orient(const Vector2d& a, const Vector2d& b, const Vector2d& c) {
  const double o = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
  return (o > 0) - (o < 0);
}

bool InBox(const Vector2d& p, const Vector2d& a, const Vector2d& b) {
  return std::min(a.x(), b.x()) <= p.x() && p.x() <= std::max(a.x(), b.x()) &&
         std::min(a.y(), b.y()) <= p.y() && p.y() <= std::max(a.y(), b.y());
}

bool OnSegment(const Vector2d& p, const Vector2d& a, const Vector2d& b) {
  return Orient(a, b, p) == 0 && InBox(p, a, b);
}

bool SegmentsTouch(const Vector2d& a, const Vector2d& b, const Vector2d& c, const Vector2d& d) {
  const int o1 = Orient(a, b, c), o2 = Orient(a, b, d), o3 = Orient(c, d, a), o4 = Orient(c, d, b);
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  return OnSegment(c, a, b) || OnSegment(d, a, b) || OnSegment(a, c, d) || OnSegment(b, c, d);
}

bool ProperlyCross(const Vector2d& a, const Vector2d& b, const Vector2d& c, const Vector2d& d) {
  return Orient(a, b, c) * Orient(a, b, d) < 0 && Orient(c, d, a) * Orient(c, d, b) < 0;
}

enum class Where { kOutside, kBoundary, kInside };

Where LocateInRing(const Vector2d& p, const Ring& ring) {
  int winding = 0;
  for (size_t i = 0; i < ring.size(); ++i) {
    const Vector2d& a = ring[i];
    const Vector2d& b = ring[(i + 1) % ring.size()];
    if (OnSegment(p, a, b)) return Where::kBoundary;
    if (a.y() <= p.y()) {
      if (b.y() > p.y() && Orient(a, b, p) > 0) ++winding;
    } else if (b.y() <= p.y() && Orient(a, b, p) < 0) {
      --winding;
    }
  }
  return winding != 0 ? Where::kInside : Where::kOutside;
}

Where Locate(const Vector2d& p, const MapPolygon& polygon) {
  const Where outer = LocateInRing(p, polygon.exterior);
  if (outer != Where::kInside) return outer;
  for (const Ring& hole : polygon.holes) {
    const Where w = LocateInRing(p, hole);
    if (w == Where::kBoundary) return Where::kBoundary;
    if (w == Where::kInside) return Where::kOutside;
  }
  return Where::kInside;
}

// Twice the signed area, relative to the first vertex (exact on the grid).
double TwiceArea(const Ring& ring) {
  double sum = 0;
  for (size_t i = 1; i + 1 < ring.size(); ++i) {
    sum += (ring[i].x() - ring[0].x()) * (ring[i + 1].y() - ring[0].y()) -
           (ring[i].y() - ring[0].y()) * (ring[i + 1].x() - ring[0].x());
  }
  return sum;
}

std::vector<std::pair<Vector2d, Vector2d>> Edges(const MapPolygon& polygon) {
  std::vector<std::pair<Vector2d, Vector2d>> edges;
  auto add = [&](const Ring& ring) {
    for (size_t i = 0; i < ring.size(); ++i)
      edges.emplace_back(ring[i], ring[(i + 1) % ring.size()]);
  };
  add(polygon.exterior);
  for (const Ring& hole : polygon.holes) add(hole);
  return edges;
}

std::vector<Vector2d> Vertices(const MapPolygon& polygon) {
  std::vector<Vector2d> vertices = polygon.exterior;
  for (const Ring& hole : polygon.holes) vertices.insert(vertices.end(), hole.begin(), hole.end());
  return vertices;
}

// Why the ring is not simple, or "".
std::string RingProblem(const Ring& ring) {
  const size_t n = ring.size();
  if (n < 3) return "fewer than 3 vertices";
  for (const Vector2d& p : ring) {
    if (!OnGrid(p.x()) || !OnGrid(p.y())) return "a vertex is off the 1/64 m grid";
  }
  for (size_t i = 0; i < n; ++i) {
    if (Orient(ring[i], ring[(i + 1) % n], ring[(i + 2) % n]) == 0) {
      return fmt::format("vertices {}..{} are collinear or repeated", i, i + 2);
    }
  }
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      const bool adjacent = j == i + 1 || (i == 0 && j == n - 1);
      if (adjacent) continue;
      if (SegmentsTouch(ring[i], ring[(i + 1) % n], ring[j], ring[(j + 1) % n])) {
        return fmt::format("edges {} and {} meet", i, j);
      }
    }
  }
  return "";
}

// Points just inside a polygon: each edge's midpoint moved 1 mm to its left (the interior side of a
// counter-clockwise exterior and of clockwise holes), snapped to a 1/4096 m grid and kept only if
// exactly inside.
std::vector<Vector2d> InteriorWitnesses(const MapPolygon& polygon) {
  std::vector<Vector2d> witnesses;
  for (const auto& [p, q] : Edges(polygon)) {
    const Vector2d along = (q - p).normalized();
    const Vector2d w = 0.5 * (p + q) + 1e-3 * Vector2d(-along.y(), along.x());
    const Vector2d snapped(std::round(w.x() * 4096) / 4096, std::round(w.y() * 4096) / 4096);
    if (Locate(snapped, polygon) == Where::kInside) witnesses.push_back(snapped);
  }
  return witnesses;
}

// Whether the interiors of a and b overlap, exactly: edges properly cross, or a piece of either
// boundary (cut at the other's vertices) lies inside the other, or a point just inside one lies
// inside the other (for coinciding polygons).
bool InteriorsOverlap(const MapPolygon& a, const MapPolygon& b) {
  const auto edges_a = Edges(a), edges_b = Edges(b);
  for (const auto& [p, q] : edges_a) {
    for (const auto& [r, s] : edges_b) {
      if (ProperlyCross(p, q, r, s)) return true;
    }
  }
  auto boundary_inside = [](const std::vector<std::pair<Vector2d, Vector2d>>& edges,
                            const std::vector<Vector2d>& cut_points, const MapPolygon& other) {
    for (const auto& [p, q] : edges) {
      std::vector<double> cuts = {0.0, 1.0};
      const Vector2d d = q - p;
      for (const Vector2d& v : cut_points) {
        if (OnSegment(v, p, q)) cuts.push_back((v - p).dot(d) / d.squaredNorm());
      }
      std::sort(cuts.begin(), cuts.end());
      for (size_t i = 0; i + 1 < cuts.size(); ++i) {
        if (cuts[i + 1] <= cuts[i]) continue;
        // Cut points are grid vertices, so the midpoint of each piece is on the 1/128 m grid.
        const Vector2d from = cuts[i] == 0.0 ? p : p + cuts[i] * d;
        const Vector2d to = cuts[i + 1] == 1.0 ? q : p + cuts[i + 1] * d;
        if (Locate(0.5 * (from + to), other) == Where::kInside) return true;
      }
    }
    return false;
  };
  if (boundary_inside(edges_a, Vertices(b), b) || boundary_inside(edges_b, Vertices(a), a)) {
    return true;
  }
  for (const Vector2d& w : InteriorWitnesses(a)) {
    if (Locate(w, b) == Where::kInside) return true;
  }
  for (const Vector2d& w : InteriorWitnesses(b)) {
    if (Locate(w, a) == Where::kInside) return true;
  }
  return false;
}

// Map coordinates are large: a double holds x ~ 5e5 m only to ~6e-11 m, x ~ 5e6 m to ~1e-9 m. A
// check of "exactly" on them allows 1e-9 m plus a few units in the last place of the coordinates.
double CoordinateToleranceM(double magnitude) {
  return 1e-9 + 4.0 * std::numeric_limits<double>::epsilon() * magnitude;
}

// ---- Shared scenes.

const SynthScene& DefaultScene() {
  static const SynthScene scene = GenerateSyntheticCampus(SynthOptions{});
  return scene;
}

// Scenes that exercise the other branches: one camera model each, aerial cameras (roofs), a given
// SfM frame, another site.
std::vector<SynthOptions> VariantOptions() {
  std::vector<SynthOptions> variants;
  variants.push_back(SynthOptions{});
  SynthOptions radial;
  radial.seed = 11;
  radial.camera_model = CameraModelChoice::kSimpleRadial;
  radial.max_radial_k = 0.08;
  radial.aerial_cameras = 3;
  radial.cameras = 12;
  variants.push_back(radial);
  SynthOptions given;
  given.seed = 23;
  given.camera_model = CameraModelChoice::kPinhole;
  given.epsg = 32631;
  given.site_origin_m = {431234.5, 5411987.25};
  given.site_size_m = {240.0, 360.0};
  given.buildings = 8;
  Similarity3 sfm_from_map;
  sfm_from_map.scale = 0.1;
  sfm_from_map.rotation =
      Eigen::AngleAxisd(2.5, Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  // Far from the map's origin, near the SfM frame's: SfM coordinates stay small.
  const Vector3d centre(given.site_origin_m.x() + 120.0, given.site_origin_m.y() + 180.0, 0.0);
  sfm_from_map.translation = -0.1 * (sfm_from_map.rotation * centre) + Vector3d(12.5, -40.0, 3.0);
  given.sfm_from_map = sfm_from_map;
  variants.push_back(given);
  return variants;
}

// The tolerance for reprojection in the map frame. Its coordinates are about 5e5 m, so a double
// holds them, and a pose's translation, only to ~6e-11 m; R * x_map + t cancels two such numbers.
// That is ~1e-8 px at 5 m with f = 900 px, whichever way it is computed: the bound is some ulps of
// the coordinates seen at the point's depth. The SfM frame has small coordinates and meets 1e-9 px.
double MapFrameTolerancePx(const SynthCamera& camera, const Vector3d& x_map, double depth_m) {
  const double magnitude =
      x_map.cwiseAbs().maxCoeff() + camera.cam_from_map.translation.cwiseAbs().maxCoeff();
  const double focal = camera.intrinsics.params[0];
  return 1e-9 + 64.0 * std::numeric_limits<double>::epsilon() * magnitude * focal / depth_m;
}

// ---- Options.

TEST(SynthOptionsTest, DefaultsPassTheCheck) { EXPECT_NO_THROW(SynthOptions{}.Check()); }

TEST(SynthOptionsTest, CheckRejectsNonsense) {
  auto expect_rejected = [](auto change, const char* what) {
    SynthOptions options;
    change(options);
    EXPECT_THROW(options.Check(), Error) << what;
    EXPECT_THROW(GenerateSyntheticCampus(options), Error) << what;
  };
  expect_rejected([](SynthOptions& o) { o.cameras = 0; }, "no cameras");
  expect_rejected([](SynthOptions& o) { o.buildings = 1; }, "no room for courtyard and L");
  expect_rejected([](SynthOptions& o) { o.min_building_height_m = 40; }, "min height > max");
  expect_rejected([](SynthOptions& o) { o.site_origin_m.x() = std::nan(""); }, "NaN origin");
  expect_rejected([](SynthOptions& o) { o.site_size_m = {50, 300}; }, "site too small");
  expect_rejected([](SynthOptions& o) { o.focal_length_px = -5; }, "negative focal length");
  expect_rejected([](SynthOptions& o) { o.epsg = 0; }, "EPSG 0");
  expect_rejected([](SynthOptions& o) { o.min_eye_height_m = 2.0; }, "eye heights swapped");
  expect_rejected([](SynthOptions& o) { o.max_tilt_deg = 60; }, "tilt too large");
  expect_rejected([](SynthOptions& o) { o.pixel_noise_sigma_px = -1; }, "negative noise");
  expect_rejected(
      [](SynthOptions& o) {
        o.aerial_cameras = 2;
        o.min_aerial_height_m = 20;  // below the tallest roofs
      },
      "aerial cameras among the buildings");
  expect_rejected(
      [](SynthOptions& o) {
        Similarity3 s;
        s.rotation(0, 1) = 0.5;
        o.sfm_from_map = s;
      },
      "not a rotation");
  expect_rejected(
      [](SynthOptions& o) {
        Similarity3 s;
        s.scale = 0;
        o.sfm_from_map = s;
      },
      "zero scale");
}

TEST(SynthOptionsTest, TooManyBuildingsFailWithAMessage) {
  SynthOptions options;
  options.buildings = 400;
  try {
    GenerateSyntheticCampus(options);
    FAIL() << "expected an error";
  } catch (const Error& error) {
    EXPECT_THAT(error.what(), testing::HasSubstr("no room for building"));
  }
}

// ---- Determinism.

TEST(SynthCampusTest, SameSeedGivesIdenticalFiles) {
  ScratchDir a, b, c;
  SynthOptions options;
  options.seed = 7;
  WriteScene(GenerateSyntheticCampus(options), a.path(), "cmd");
  WriteScene(GenerateSyntheticCampus(options), b.path(), "cmd");
  const auto files_a = ReadTree(a.path()), files_b = ReadTree(b.path());
  // map.geojson, 3 COLMAP files, gcp.csv, gcp_2d.csv, ground_truth.json, README.md, one per camera.
  ASSERT_EQ(files_a.size(), 8u + static_cast<size_t>(options.cameras));
  for (const auto& [name, bytes] : files_a) {
    ASSERT_TRUE(files_b.count(name)) << name;
    EXPECT_TRUE(bytes == files_b.at(name)) << name << " differs between two runs";
  }
  options.seed = 8;
  WriteScene(GenerateSyntheticCampus(options), c.path(), "cmd");
  EXPECT_NE(files_a.at("map.geojson"), ReadFile(c.path() / "map.geojson"));
}

// ---- The default scene's contents.

TEST(SynthCampusTest, DefaultSceneIsACampus) {
  const SynthScene& scene = DefaultScene();
  const SceneStats stats = ComputeStats(scene);
  EXPECT_EQ(stats.buildings, 12);
  EXPECT_EQ(stats.cameras, 20);
  EXPECT_EQ(stats.aerial_cameras, 0);
  EXPECT_GE(stats.points, 2000);
  EXPECT_GE(stats.points_per_surface.at("facade"), 1000);
  EXPECT_GE(stats.points_per_surface.at("ground"), 300);
  EXPECT_EQ(stats.points_per_surface.count("roof"), 0u) << "roofs are invisible from the ground";
  EXPECT_GE(stats.mean_track_length, 2.0);
  for (const char* label : {"building", "plants", "pavement", "water"}) {
    EXPECT_GE(stats.polygons_per_label.count(label), 1u) << label;
  }
  for (const char* class_name : {"building", "lawn", "road", "sidewalk", "plaza", "pond"}) {
    EXPECT_GE(stats.polygons_per_class.count(class_name), 1u) << class_name;
  }
  EXPECT_EQ(stats.polygons_per_class.at("plaza"), 1);
  EXPECT_EQ(stats.polygons_per_class.at("pond"), 1);

  int courtyards = 0, l_shapes = 0, with_levels = 0, raised = 0;
  for (const MapPolygon& polygon : scene.polygons) {
    if (polygon.base_height_m != 0.0) {
      ++raised;
      EXPECT_EQ(polygon.class_name, "plaza");
      EXPECT_EQ(polygon.base_height_m, 1.0);
    }
    if (!polygon.IsBuilding()) {
      EXPECT_FALSE(polygon.levels.has_value());
      continue;
    }
    EXPECT_EQ(polygon.label, "building");
    EXPECT_GE(*polygon.height_m, 6.0);
    EXPECT_LE(*polygon.height_m, 30.0);
    if (polygon.levels) {
      ++with_levels;
      EXPECT_GE(*polygon.levels, 1);
    }
    if (!polygon.holes.empty()) ++courtyards;
    int reflex = 0;
    const Ring& ring = polygon.exterior;
    for (size_t i = 0; i < ring.size(); ++i) {
      reflex += Orient(ring[i], ring[(i + 1) % ring.size()], ring[(i + 2) % ring.size()]) < 0;
    }
    if (ring.size() == 6 && reflex == 1) ++l_shapes;
  }
  EXPECT_EQ(raised, 1);
  EXPECT_EQ(courtyards, 1);
  EXPECT_EQ(l_shapes, 1);
  EXPECT_GT(with_levels, 0);
  EXPECT_LT(with_levels, 12);
  // About 300 m x 300 m at the default origin.
  EXPECT_EQ(scene.site_min_map, Vector2d(90000.0, 450000.0));
  EXPECT_EQ(scene.site_max_map, Vector2d(90300.0, 450300.0));
  // A random SfM frame, scale in [0.1, 10] both ways, far from the map's origin.
  EXPECT_GE(scene.sfm_from_map.scale, 0.1);
  EXPECT_LE(scene.sfm_from_map.scale, 10.0);
  EXPECT_GT(scene.sfm_from_map.translation.norm(), 1e4);
}

TEST(SynthCampusTest, EveryCameraSeesFacadesAndPointsAreTracked) {
  for (const SynthOptions& options : VariantOptions()) {
    const SynthScene scene = GenerateSyntheticCampus(options);
    std::vector<int> facade_points(scene.cameras.size(), 0);
    for (const SynthPoint& point : scene.points) {
      EXPECT_GE(static_cast<int>(point.observations.size()), options.min_track_length);
      int previous = -1;
      for (const Observation& observation : point.observations) {
        EXPECT_GT(observation.camera_index, previous) << "observations by increasing camera";
        previous = observation.camera_index;
        if (point.surface == Surface::kFacade) ++facade_points[observation.camera_index];
      }
    }
    std::vector<int> all_points(scene.cameras.size(), 0);
    for (const SynthPoint& point : scene.points) {
      for (const Observation& observation : point.observations)
        ++all_points[observation.camera_index];
    }
    for (size_t c = 0; c < scene.cameras.size(); ++c) {
      // Aerial cameras may see facades no other camera sees; their tracked points are roofs.
      if (!scene.cameras[c].aerial) {
        EXPECT_GE(facade_points[c], 10) << scene.cameras[c].name;
      }
      EXPECT_GE(all_points[c], 20) << scene.cameras[c].name;
    }
    if (options.aerial_cameras > 0) {
      EXPECT_GT(ComputeStats(scene).points_per_surface["roof"], 0) << "aerial cameras see roofs";
    }
  }
}

// ---- Reprojection.

TEST(SynthCampusTest, ObservationsReprojectInTheMapFrameFromTheCameraFiles) {
  for (const SynthOptions& options : VariantOptions()) {
    const SynthScene scene = GenerateSyntheticCampus(options);
    ScratchDir dir;
    WriteScene(scene, dir.path(), "cmd");
    struct FileCamera {
      std::string model;
      std::vector<double> params;
      Matrix3d rotation;
      Vector3d translation;
    };
    std::vector<FileCamera> cameras;
    for (const SynthCamera& camera : scene.cameras) {
      const auto json =
          nlohmann::json::parse(ReadFile(dir.path() / "cameras" / CameraJsonFileName(camera)));
      FileCamera file;
      file.model = json.at("model");
      file.params = json.at("params").get<std::vector<double>>();
      const auto q = json.at("qvec").get<std::vector<double>>();
      const auto t = json.at("tvec").get<std::vector<double>>();
      file.rotation = MatrixFromQuaternion(q[0], q[1], q[2], q[3]);
      file.translation = Vector3d(t[0], t[1], t[2]);
      EXPECT_EQ(json.at("crs"), fmt::format("EPSG:{}", options.epsg));
      cameras.push_back(file);
    }
    double worst_px = 0.0;
    size_t count = 0;
    for (const SynthPoint& point : scene.points) {
      for (const Observation& observation : point.observations) {
        const FileCamera& camera = cameras[observation.camera_index];
        const Vector3d x_cam = camera.rotation * point.xyz_map + camera.translation;
        ASSERT_GT(x_cam.z(), 0.0);
        const Vector2d pixel = ProjectIndependently(camera.model, camera.params, x_cam);
        const double error = (pixel - observation.pixel).norm();
        const double tolerance =
            MapFrameTolerancePx(scene.cameras[observation.camera_index], point.xyz_map, x_cam.z());
        ASSERT_LE(error, tolerance) << "point " << point.point3d_id;
        worst_px = std::max(worst_px, error);
        ++count;
      }
    }
    EXPECT_GT(count, 1000u);
    std::printf("map frame (EPSG:%d): %zu observations, worst reprojection error %.3g px\n",
                options.epsg, count, worst_px);
  }
}

TEST(SynthCampusTest, ObservationsReprojectInTheSfmFrameFromTheColmapFiles) {
  for (const SynthOptions& options : VariantOptions()) {
    const SynthScene scene = GenerateSyntheticCampus(options);
    ScratchDir dir;
    WriteScene(scene, dir.path(), "cmd");
    const ParsedModel model = ParseColmap(dir.path() / "sfm");
    double worst_px = 0.0;
    size_t count = 0;
    for (const auto& [id, point] : model.points) {
      for (const auto& [image_id, index] : point.track) {
        const ParsedImage& image = model.images.at(image_id);
        const ParsedCamera& camera = model.cameras.at(image.camera_id);
        const Matrix3d r =
            MatrixFromQuaternion(image.qvec[0], image.qvec[1], image.qvec[2], image.qvec[3]);
        const Vector3d x_cam =
            r * point.xyz + Vector3d(image.tvec[0], image.tvec[1], image.tvec[2]);
        ASSERT_GT(x_cam.z(), 0.0);
        const Vector2d pixel = ProjectIndependently(camera.model, camera.params, x_cam);
        const ParsedPoint2d& stored = image.points2d.at(index);
        const double error = (pixel - Vector2d(stored.x, stored.y)).norm();
        ASSERT_LE(error, 1e-9) << "point " << id << " in image " << image_id;
        worst_px = std::max(worst_px, error);
        ++count;
      }
    }
    EXPECT_GT(count, 1000u);
    std::printf("SfM frame (scale %g): %zu observations, worst reprojection error %.3g px\n",
                scene.sfm_from_map.scale, count, worst_px);
  }
}

TEST(SynthCampusTest, ObservationsAreInsideTheImages) {
  const SynthScene& scene = DefaultScene();
  for (const SynthPoint& point : scene.points) {
    for (const Observation& observation : point.observations) {
      const Intrinsics& in = scene.cameras[observation.camera_index].intrinsics;
      EXPECT_GE(observation.pixel.x(), 0.0);
      EXPECT_LT(observation.pixel.x(), in.width_px);
      EXPECT_GE(observation.pixel.y(), 0.0);
      EXPECT_LT(observation.pixel.y(), in.height_px);
    }
  }
}

// ---- The similarity.

TEST(SynthCampusTest, SimilarityMapsSfmPointsOntoMapPoints) {
  for (const SynthOptions& options : VariantOptions()) {
    const SynthScene scene = GenerateSyntheticCampus(options);
    ScratchDir dir;
    WriteScene(scene, dir.path(), "cmd");
    const auto truth = nlohmann::json::parse(ReadFile(dir.path() / "ground_truth.json"));
    const double scale = truth.at("scale");
    Matrix3d rotation;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) rotation(r, c) = truth.at("rotation").at(r).at(c);
    }
    const auto t = truth.at("translation").get<std::vector<double>>();
    const Vector3d translation(t[0], t[1], t[2]);
    EXPECT_NEAR((rotation.transpose() * rotation - Matrix3d::Identity()).norm(), 0.0, 1e-14);
    EXPECT_NEAR(rotation.determinant(), 1.0, 1e-14);
    if (options.sfm_from_map) {
      EXPECT_NEAR(scale, 1.0 / options.sfm_from_map->scale, 1e-15 / options.sfm_from_map->scale);
    }

    const ParsedModel model = ParseColmap(dir.path() / "sfm");
    ASSERT_EQ(model.points.size(), scene.points.size());
    double worst_m = 0.0;
    for (const SynthPoint& point : scene.points) {
      const Vector3d x_map =
          scale * (rotation * model.points.at(point.point3d_id).xyz) + translation;
      const double error_m = (x_map - point.xyz_map).cwiseAbs().maxCoeff();
      ASSERT_LE(error_m, CoordinateToleranceM(point.xyz_map.cwiseAbs().maxCoeff()));
      worst_m = std::max(worst_m, error_m);
    }
    std::printf("similarity (EPSG:%d): worst |scale R x_sfm + t - x_map| = %.3g m\n", options.epsg,
                worst_m);
    // And both directions agree.
    const Vector3d probe(scene.site_min_map.x() + 17.0, scene.site_min_map.y() + 33.0, 4.0);
    EXPECT_LE(
        (scene.map_from_sfm.Apply(scene.sfm_from_map.Apply(probe)) - probe).cwiseAbs().maxCoeff(),
        2.0 * CoordinateToleranceM(probe.cwiseAbs().maxCoeff()));

    // GCPs: building corners at foot and roof, related by the same similarity.
    const std::vector<std::string> lines = Lines(ReadFile(dir.path() / "gcp.csv"));
    ASSERT_FALSE(lines.empty());
    EXPECT_EQ(lines[0], "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z");
    std::set<std::pair<double, double>> corners;
    for (const MapPolygon& polygon : scene.polygons) {
      if (polygon.IsBuilding()) {
        for (const Vector2d& p : polygon.exterior) corners.emplace(p.x(), p.y());
      }
    }
    int rows = 0;
    for (size_t i = 1; i < lines.size(); ++i) {
      double v[6];
      ASSERT_EQ(std::sscanf(lines[i].c_str(), "%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3],
                            &v[4], &v[5]),
                6)
          << lines[i];
      EXPECT_TRUE(corners.count({v[3], v[4]})) << lines[i];
      const Vector3d x_map = scale * (rotation * Vector3d(v[0], v[1], v[2])) + translation;
      EXPECT_LE((x_map - Vector3d(v[3], v[4], v[5])).cwiseAbs().maxCoeff(),
                CoordinateToleranceM(std::abs(v[4]) + std::abs(v[3])))
          << lines[i];
      ++rows;
    }
    EXPECT_EQ(rows, 2 * static_cast<int>(corners.size()));
  }
}

// ---- Points on their surfaces.

void ExpectPointsOnTheirSurfaces(const SynthScene& scene) {
  for (const SynthPoint& point : scene.points) {
    const MapPolygon& polygon = scene.Polygon(point.polygon_id);
    const Vector2d xy = point.xyz_map.head<2>();
    SCOPED_TRACE(fmt::format("point {} ({}) on polygon {}", point.point3d_id,
                             SurfaceName(point.surface), polygon.id));
    switch (point.surface) {
      case Surface::kFacade: {
        ASSERT_TRUE(polygon.IsBuilding());
        ASSERT_TRUE(point.ring_index && point.edge_index);
        const Ring& ring =
            *point.ring_index == 0 ? polygon.exterior : polygon.holes.at(*point.ring_index - 1);
        const Vector2d a = ring.at(*point.edge_index);
        const Vector2d b = ring[(*point.edge_index + 1) % ring.size()];
        const Vector2d along = (b - a).normalized();
        const Vector2d outward(along.y(), -along.x());
        const double offset_m = (xy - a).dot(outward);
        const double s = (xy - a).dot(along) / (b - a).norm();
        EXPECT_LE(std::abs(offset_m), CoordinateToleranceM(xy.cwiseAbs().maxCoeff()));
        EXPECT_GT(s, 0.0);
        EXPECT_LT(s, 1.0);
        EXPECT_GE(point.xyz_map.z(), polygon.base_height_m);
        EXPECT_LE(point.xyz_map.z(), polygon.base_height_m + *polygon.height_m);
        EXPECT_LE((point.normal_map - Vector3d(outward.x(), outward.y(), 0.0)).norm(), 1e-12);
        // Outward: a step along the normal leaves the building, a step against it enters.
        const Vector2d out = xy + 0.01 * outward, in = xy - 0.01 * outward;
        EXPECT_EQ(
            Locate(Vector2d(std::round(out.x() * 1024) / 1024, std::round(out.y() * 1024) / 1024),
                   polygon),
            Where::kOutside);
        EXPECT_EQ(
            Locate(Vector2d(std::round(in.x() * 1024) / 1024, std::round(in.y() * 1024) / 1024),
                   polygon),
            Where::kInside);
        break;
      }
      case Surface::kRoof:
        ASSERT_TRUE(polygon.IsBuilding());
        EXPECT_LE(std::abs(point.xyz_map.z() - (polygon.base_height_m + *polygon.height_m)), 1e-9);
        EXPECT_EQ(Locate(xy, polygon), Where::kInside);
        EXPECT_EQ(point.normal_map, Vector3d::UnitZ());
        break;
      case Surface::kGround:
        ASSERT_FALSE(polygon.IsBuilding());
        EXPECT_NE(polygon.label, "water");
        EXPECT_LE(std::abs(point.xyz_map.z() - polygon.base_height_m), 1e-9);
        EXPECT_EQ(Locate(xy, polygon), Where::kInside);
        for (const MapPolygon& other : scene.polygons) {
          if (other.id != polygon.id) {
            EXPECT_EQ(Locate(xy, other), Where::kOutside) << other.id;
          }
        }
        EXPECT_EQ(point.normal_map, Vector3d::UnitZ());
        break;
    }
  }
}

TEST(SynthCampusTest, PointsLieOnTheirSurfaces) {
  for (const SynthOptions& options : VariantOptions()) {
    ExpectPointsOnTheirSurfaces(GenerateSyntheticCampus(options));
  }
}

// ---- Occlusion, on a hand-built scene.

MapPolygon Box(int id, const Vector2d& origin, double x0, double y0, double x1, double y1) {
  MapPolygon polygon;
  polygon.id = id;
  polygon.exterior = {origin + Vector2d(x0, y0), origin + Vector2d(x1, y0),
                      origin + Vector2d(x1, y1), origin + Vector2d(x0, y1)};
  return polygon;
}

TEST(SynthOcclusionTest, TwoBuildingsAndAPlaza) {
  const Vector2d origin(90000.0, 450000.0);
  const Vector3d origin3(origin.x(), origin.y(), 0.0);
  // A low building in front, a tall one behind it, and a raised plaza beside the low one.
  MapPolygon low = Box(1, origin, 10, -3, 20, 3);
  low.label = low.class_name = "building";
  low.height_m = 5.0;
  MapPolygon tall = Box(2, origin, 40, -20, 50, 20);
  tall.label = tall.class_name = "building";
  tall.height_m = 30.0;
  MapPolygon plaza = Box(3, origin, 4, 5, 20, 12);
  plaza.label = "pavement";
  plaza.class_name = "plaza";
  plaza.base_height_m = 1.0;
  const std::vector<MapPolygon> buildings = {low, tall};
  const std::vector<MapPolygon> all = {low, tall, plaza};

  SynthCamera camera;
  camera.name = "hand.jpg";
  camera.intrinsics.params = {500.0, 500.0, 512.0, 384.0};
  camera.center_map = origin3 + Vector3d(0, 0, 1.6);
  camera.cam_from_map.rotation =
      CamFromMapRotationLookingAt(camera.center_map, camera.center_map + Vector3d(1, 0, 0));
  camera.cam_from_map.translation = -(camera.cam_from_map.RotationMatrix() * camera.center_map);
  const ViewLimits limits;

  const Vector3d west(-1, 0, 0), east(1, 0, 0), up(0, 0, 1);
  auto sees = [&](const std::vector<MapPolygon>& polygons, const Vector3d& local,
                  const Vector3d& normal, Surface surface) {
    return ObservePoint(polygons, camera, origin3 + local, normal, surface, limits).has_value();
  };
  auto blocked = [&](const std::vector<MapPolygon>& polygons, const Vector3d& local) {
    return SegmentBlocked(polygons, camera.center_map, origin3 + local);
  };

  // The camera looks east: +x is its optical axis, a point straight ahead is at the image centre.
  const auto centre = ObservePoint(buildings, camera, origin3 + Vector3d(10, 0, 1.6), west,
                                   Surface::kFacade, limits);
  ASSERT_TRUE(centre.has_value());
  EXPECT_NEAR(centre->x(), 512.0, 1e-9);
  EXPECT_NEAR(centre->y(), 384.0, 1e-9);
  EXPECT_LT(
      ObservePoint(buildings, camera, origin3 + Vector3d(10, 0, 3), west, Surface::kFacade, limits)
          ->y(),
      384.0)
      << "up in the world is up in the image";
  EXPECT_LT(ObservePoint(buildings, camera, origin3 + Vector3d(10, 2, 1.6), west, Surface::kFacade,
                         limits)
                ->x(),
            512.0)
      << "north (left when looking east) is left";

  // The low building's front facade is seen; the tall one's is hidden right behind it...
  EXPECT_TRUE(sees(buildings, {10, 0, 3}, west, Surface::kFacade));
  EXPECT_FALSE(sees(buildings, {40, 0, 3}, west, Surface::kFacade));
  EXPECT_TRUE(blocked(buildings, {40, 0, 3}));
  EXPECT_FALSE(blocked(buildings, {10, 0, 3}));
  // ... but not beside it, nor above its roof; just above the roof line it still is.
  EXPECT_TRUE(sees(buildings, {40, 15, 3}, west, Surface::kFacade));
  EXPECT_TRUE(sees(buildings, {40, 0, 25}, west, Surface::kFacade));
  EXPECT_FALSE(sees(buildings, {40, 0, 9}, west, Surface::kFacade));
  // The far side of the tall building faces away, and the building itself is in the way.
  EXPECT_FALSE(sees(buildings, {50, 15, 3}, east, Surface::kFacade));
  EXPECT_TRUE(blocked(buildings, {50, 15, 3}));
  // A roof above the eye is never seen from the ground.
  EXPECT_FALSE(sees(buildings, {15, 0, 5}, up, Surface::kRoof));
  EXPECT_TRUE(blocked(buildings, {15, 0, 5}));
  // Ground behind the low building is hidden, ground beside it is not...
  EXPECT_FALSE(sees(buildings, {25, 0, 0}, up, Surface::kGround));
  EXPECT_TRUE(sees(buildings, {25, 8, 0}, up, Surface::kGround));
  // ... unless the raised plaza's edge is in the way; the plaza's own top is seen.
  EXPECT_FALSE(sees(all, {25, 8, 0}, up, Surface::kGround));
  EXPECT_TRUE(blocked(all, {25, 8, 0}));
  EXPECT_TRUE(sees(all, {7, 5.5, 1.0}, up, Surface::kGround));
  // Behind the camera, outside the image, too far: not observed.
  EXPECT_FALSE(sees(buildings, {-10, 0, 3}, east, Surface::kFacade));
  EXPECT_FALSE(sees(buildings, {10, 30, 3}, west, Surface::kFacade));
  EXPECT_FALSE(sees(buildings, {200, 0, 3}, west, Surface::kFacade));
}

TEST(SynthOcclusionTest, CourtyardWallsHideTheCourtyard) {
  const Vector2d origin(1000.0, 2000.0);
  MapPolygon courtyard = Box(1, origin, 10, -10, 30, 10);
  courtyard.height_m = 10.0;
  courtyard.holes.push_back({origin + Vector2d(15, -5), origin + Vector2d(15, 5),
                             origin + Vector2d(25, 5), origin + Vector2d(25, -5)});
  const Vector3d o(origin.x(), origin.y(), 0.0);
  const Vector3d eye = o + Vector3d(0, 0, 1.6);
  EXPECT_TRUE(SegmentBlocked({courtyard}, eye, o + Vector3d(20, 0, 0)));
  EXPECT_TRUE(SegmentBlocked({courtyard}, eye, o + Vector3d(25, 0, 3)));  // far inner wall
  // From high above the courtyard's ground is open; through the wall tops it is not.
  EXPECT_FALSE(SegmentBlocked({courtyard}, o + Vector3d(20, 0, 50), o + Vector3d(20, 0, 0)));
  EXPECT_TRUE(SegmentBlocked({courtyard}, o + Vector3d(0, 0, 12), o + Vector3d(20, 0, 0)));
}

TEST(SynthOcclusionTest, StoredObservationsMatchTheMapFrameVisibility) {
  // The generator works in a local frame; the public map-frame functions must agree with it.
  const SynthScene& scene = DefaultScene();
  std::vector<std::map<int, Vector2d>> seen(scene.cameras.size());
  for (const SynthPoint& point : scene.points) {
    for (const Observation& o : point.observations)
      seen[o.camera_index][point.point3d_id] = o.pixel;
  }
  int agree = 0, disagree = 0;
  for (size_t c = 0; c < scene.cameras.size(); ++c) {
    for (size_t p = 0; p < scene.points.size(); p += 3) {
      const SynthPoint& point = scene.points[p];
      const auto pixel = ObservePoint(scene.polygons, scene.cameras[c], point.xyz_map,
                                      point.normal_map, point.surface, scene.options.view);
      const auto it = seen[c].find(point.point3d_id);
      const bool stored = it != seen[c].end();
      if (pixel.has_value() != stored) {
        ++disagree;
      } else {
        ++agree;
        if (stored) {
          EXPECT_LE((*pixel - it->second).norm(), 1e-6);
        }
      }
    }
  }
  EXPECT_EQ(disagree, 0) << agree << " agree";
}

// ---- The map's polygons.

void ExpectValidTiling(const SynthScene& scene) {
  const Vector2d site_min = scene.site_min_map, site_max = scene.site_max_map;
  double twice_area_sum = 0.0;
  for (size_t i = 0; i < scene.polygons.size(); ++i) {
    const MapPolygon& polygon = scene.polygons[i];
    SCOPED_TRACE(fmt::format("polygon {} ({})", polygon.id, polygon.class_name));
    EXPECT_EQ(polygon.id, static_cast<int>(i) + 1);
    EXPECT_EQ(RingProblem(polygon.exterior), "");
    EXPECT_GT(TwiceArea(polygon.exterior), 0.0) << "exterior not counter-clockwise";
    double twice_area = TwiceArea(polygon.exterior);
    for (const Vector2d& p : polygon.exterior) {
      EXPECT_TRUE(p.x() >= site_min.x() && p.x() <= site_max.x() && p.y() >= site_min.y() &&
                  p.y() <= site_max.y());
    }
    for (size_t h = 0; h < polygon.holes.size(); ++h) {
      const Ring& hole = polygon.holes[h];
      EXPECT_EQ(RingProblem(hole), "");
      EXPECT_LT(TwiceArea(hole), 0.0) << "hole not clockwise";
      twice_area += TwiceArea(hole);
      for (const Vector2d& p : hole) {
        EXPECT_EQ(LocateInRing(p, polygon.exterior), Where::kInside) << "hole leaves the exterior";
      }
      for (size_t k = 0; k < hole.size(); ++k) {
        for (size_t e = 0; e < polygon.exterior.size(); ++e) {
          EXPECT_FALSE(SegmentsTouch(hole[k], hole[(k + 1) % hole.size()], polygon.exterior[e],
                                     polygon.exterior[(e + 1) % polygon.exterior.size()]));
        }
      }
      for (size_t g = h + 1; g < polygon.holes.size(); ++g) {
        for (const Vector2d& p : polygon.holes[g]) {
          EXPECT_EQ(LocateInRing(p, hole), Where::kOutside) << "holes overlap";
        }
      }
    }
    twice_area_sum += twice_area;
    const std::set<std::string> classes = {"building", "road", "sidewalk", "plaza", "lawn", "pond"};
    EXPECT_TRUE(classes.count(polygon.class_name));
  }
  // Pairwise: no interiors overlap.
  for (size_t i = 0; i < scene.polygons.size(); ++i) {
    for (size_t j = i + 1; j < scene.polygons.size(); ++j) {
      EXPECT_FALSE(InteriorsOverlap(scene.polygons[i], scene.polygons[j]))
          << "polygons " << scene.polygons[i].id << " (" << scene.polygons[i].class_name << ") and "
          << scene.polygons[j].id << " (" << scene.polygons[j].class_name << ")";
    }
  }
  // The areas add up to the site's, exactly: the polygons tile it.
  const Vector2d size = site_max - site_min;
  EXPECT_EQ(twice_area_sum, 2.0 * size.x() * size.y());
  // And a grid of probes finds exactly one polygon under every point not on a boundary.
  for (double y = site_min.y() + 0.3 + 1.0 / 256; y < site_max.y(); y += 2.5) {
    for (double x = site_min.x() + 0.7 + 1.0 / 256; x < site_max.x(); x += 2.5) {
      int inside = 0, boundary = 0;
      for (const MapPolygon& polygon : scene.polygons) {
        const Where w = Locate({x, y}, polygon);
        inside += w == Where::kInside;
        boundary += w == Where::kBoundary;
      }
      if (boundary == 0) {
        ASSERT_EQ(inside, 1) << "at " << x << ", " << y;
      }
    }
  }
}

TEST(SynthMapTest, PolygonsAreValidAndTileTheSiteWithoutOverlaps) {
  for (const SynthOptions& options : VariantOptions()) {
    ExpectValidTiling(GenerateSyntheticCampus(options));
  }
}

TEST(SynthMapTest, ValidityCheckerCatchesOverlapsAndBadRings) {
  // The checks above must be able to fail.
  const Vector2d o(90000.0, 450000.0);
  const MapPolygon a = Box(1, o, 0, 0, 10, 10), b = Box(2, o, 5, 5, 15, 15),
                   c = Box(3, o, 10, 0, 20, 10);
  EXPECT_TRUE(InteriorsOverlap(a, b));
  EXPECT_FALSE(InteriorsOverlap(a, c));  // shares an edge only
  EXPECT_TRUE(InteriorsOverlap(a, a));   // identical: caught by the interior witnesses
  MapPolygon inner = Box(4, o, 2, 2, 4, 4);
  EXPECT_TRUE(InteriorsOverlap(a, inner));
  MapPolygon holed = a;
  holed.holes.push_back(
      {o + Vector2d(2, 2), o + Vector2d(2, 4), o + Vector2d(4, 4), o + Vector2d(4, 2)});
  EXPECT_FALSE(InteriorsOverlap(holed, inner));  // inner fills the hole exactly
  const Ring bowtie = {o + Vector2d(0, 0), o + Vector2d(10, 10), o + Vector2d(10, 0),
                       o + Vector2d(0, 10)};
  EXPECT_NE(RingProblem(bowtie), "");
  EXPECT_NE(RingProblem({o, o + Vector2d(1.0 / 3, 0), o + Vector2d(0, 1)}), "");
}

// ---- Cameras.

void ExpectCamerasAtEyeHeightOnPavement(const SynthScene& scene) {
  const SynthOptions& options = scene.options;
  std::set<std::string> names;
  for (const SynthCamera& camera : scene.cameras) {
    SCOPED_TRACE(camera.name);
    EXPECT_TRUE(names.insert(camera.name).second);
    const Vector2d xy = camera.center_map.head<2>();
    const MapPolygon& ground = scene.Polygon(camera.ground_polygon_id);
    EXPECT_FALSE(ground.IsBuilding());
    EXPECT_EQ(Locate(xy, ground), Where::kInside);
    for (const MapPolygon& polygon : scene.polygons) {
      if (polygon.IsBuilding()) {
        EXPECT_EQ(Locate(xy, polygon), Where::kOutside) << polygon.id;
      }
    }
    const double above_ground_m = camera.center_map.z() - ground.base_height_m;
    const Vector3d axis = camera.cam_from_map.RotationMatrix().row(2).transpose();
    const Vector3d image_right = camera.cam_from_map.RotationMatrix().row(0).transpose();
    const double tilt_deg = std::asin(axis.z()) * 180.0 / kPi;
    if (camera.aerial) {
      EXPECT_GE(above_ground_m, options.min_aerial_height_m);
      EXPECT_LT(tilt_deg, -20.0) << "aerial cameras look down";
    } else {
      EXPECT_EQ(ground.label, "pavement");
      EXPECT_TRUE(ground.class_name == "sidewalk" || ground.class_name == "plaza");
      EXPECT_GE(above_ground_m, 1.5);
      EXPECT_LE(above_ground_m, 1.7);
      EXPECT_LT(std::abs(tilt_deg), 10.0);
      EXPECT_LT(std::abs(std::asin(image_right.z())) * 180.0 / kPi, 3.0) << "roll";
    }
    // The stored pose and centre agree, and the rotations are proper.
    EXPECT_LE((camera.cam_from_map.Center() - camera.center_map).norm(), 1e-6);
    EXPECT_NEAR(camera.cam_from_map.rotation.norm(), 1.0, 1e-15);
    EXPECT_GE(camera.cam_from_map.rotation.w(), 0.0);
    const Vector3d center_sfm = camera.cam_from_sfm.Center();
    EXPECT_LE((scene.map_from_sfm.Apply(center_sfm) - camera.center_map).norm(), 1e-6);
  }
}

TEST(SynthCameraTest, CamerasStandAtEyeHeightOnPavementLookingLevel) {
  for (const SynthOptions& options : VariantOptions()) {
    ExpectCamerasAtEyeHeightOnPavement(GenerateSyntheticCampus(options));
  }
}

TEST(SynthCameraTest, IntrinsicsFollowTheOptions) {
  const SynthScene& scene = DefaultScene();
  for (size_t i = 0; i < scene.cameras.size(); ++i) {
    const Intrinsics& in = scene.cameras[i].intrinsics;
    EXPECT_EQ(in.width_px, 1024);
    EXPECT_EQ(in.height_px, 768);
    ASSERT_EQ(in.params.size(), 4u);
    EXPECT_EQ(in.model, i % 2 == 0 ? CameraModel::kPinhole : CameraModel::kSimpleRadial);
    EXPECT_NEAR(in.params[0], 880.0, 45.0);
    if (in.model == CameraModel::kSimpleRadial) {
      EXPECT_LE(std::abs(in.params[3]), 0.03);
    }
  }
}

// ---- Many seeds and sizes.

// In-memory reprojection in the SfM frame (the files' own check is above).
void ExpectSfmReprojection(const SynthScene& scene) {
  for (const SynthPoint& point : scene.points) {
    for (const Observation& observation : point.observations) {
      const SynthCamera& camera = scene.cameras[observation.camera_index];
      const Eigen::Quaterniond& q = camera.cam_from_sfm.rotation;
      const Vector3d x_cam = MatrixFromQuaternion(q.w(), q.x(), q.y(), q.z()) * point.xyz_sfm +
                             camera.cam_from_sfm.translation;
      const Vector2d pixel = ProjectIndependently(
          std::string(CameraModelName(camera.intrinsics.model)), camera.intrinsics.params, x_cam);
      ASSERT_LE((pixel - observation.pixel).norm(), 1e-9) << "point " << point.point3d_id;
    }
  }
}

TEST(SynthSweepTest, ManySeedsAndSizesGiveValidScenes) {
  int generated = 0;
  for (uint64_t seed = 100; seed < 116; ++seed) {
    SynthOptions options;
    options.seed = seed;
    options.buildings = 2 + static_cast<int>(seed % 7) * 4;
    options.cameras = 6 + static_cast<int>(seed % 5) * 6;
    options.site_size_m = {150.0 + 40.0 * static_cast<double>(seed % 4), 330.0 - 50.0 * (seed % 3)};
    options.aerial_cameras = seed % 4 == 0 ? 2 : 0;
    options.raised_plaza = seed % 5 != 1;
    options.pond = seed % 6 != 2;
    options.cameras_per_building = 1 + static_cast<int>(seed % 3);
    SCOPED_TRACE(fmt::format("seed {}", seed));
    SynthScene scene;
    try {
      scene = GenerateSyntheticCampus(options);
    } catch (const Error& error) {
      // Too many buildings for a small site is a clean error, not a broken scene.
      EXPECT_THAT(error.what(), testing::HasSubstr("no room for building")) << error.what();
      continue;
    }
    EXPECT_EQ(static_cast<int>(scene.cameras.size()), options.cameras + options.aerial_cameras);
    ExpectValidTiling(scene);
    ExpectCamerasAtEyeHeightOnPavement(scene);
    ExpectPointsOnTheirSurfaces(scene);
    ExpectSfmReprojection(scene);
    ++generated;
  }
  EXPECT_GE(generated, 12);
}

// ---- Files.

TEST(SynthFilesTest, ColmapTextParsesBackToTheScene) {
  const SynthScene& scene = DefaultScene();
  ScratchDir dir;
  WriteScene(scene, dir.path(), "cmd");
  const ParsedModel model = ParseColmap(dir.path() / "sfm");

  ASSERT_EQ(model.comments.size(), 3u + 4u + 3u);
  EXPECT_EQ(model.comments[0], "# Camera list with one line of data per camera:");
  EXPECT_EQ(model.comments[1], "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]");
  EXPECT_EQ(model.comments[2], fmt::format("# Number of cameras: {}", scene.cameras.size()));
  EXPECT_EQ(model.comments[3], "# Image list with two lines of data per image:");
  EXPECT_EQ(model.comments[4], "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME");
  EXPECT_EQ(model.comments[5], "#   POINTS2D[] as (X, Y, POINT3D_ID)");
  EXPECT_THAT(model.comments[6],
              testing::StartsWith(fmt::format(
                  "# Number of images: {}, mean observations per image: ", scene.cameras.size())));
  EXPECT_EQ(model.comments[7], "# 3D point list with one line of data per point:");
  EXPECT_EQ(model.comments[8],
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)");
  EXPECT_THAT(model.comments[9],
              testing::StartsWith(
                  fmt::format("# Number of points: {}, mean track length: ", scene.points.size())));

  ASSERT_EQ(model.cameras.size(), scene.cameras.size());
  ASSERT_EQ(model.images.size(), scene.cameras.size());
  for (const SynthCamera& camera : scene.cameras) {
    const ParsedCamera& parsed = model.cameras.at(camera.image_id);
    EXPECT_EQ(parsed.model, CameraModelName(camera.intrinsics.model));
    EXPECT_EQ(parsed.width, camera.intrinsics.width_px);
    EXPECT_EQ(parsed.height, camera.intrinsics.height_px);
    EXPECT_EQ(parsed.params, camera.intrinsics.params);  // exact: shortest round-trip digits
    const ParsedImage& image = model.images.at(camera.image_id);
    EXPECT_EQ(image.camera_id, camera.image_id);
    EXPECT_EQ(image.name, camera.name);
    const Eigen::Quaterniond& q = camera.cam_from_sfm.rotation;
    EXPECT_EQ(image.qvec[0], q.w());
    EXPECT_EQ(image.qvec[1], q.x());
    EXPECT_EQ(image.qvec[2], q.y());
    EXPECT_EQ(image.qvec[3], q.z());
    for (int k = 0; k < 3; ++k) EXPECT_EQ(image.tvec[k], camera.cam_from_sfm.translation[k]);
  }

  ASSERT_EQ(model.points.size(), scene.points.size());
  size_t tracked_points2d = 0;
  for (const SynthPoint& point : scene.points) {
    const ParsedPoint3d& parsed = model.points.at(point.point3d_id);
    EXPECT_EQ(parsed.xyz, point.xyz_sfm);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(parsed.rgb[k], point.rgb[k]);
    EXPECT_EQ(parsed.error, 0.0);
    ASSERT_EQ(parsed.track.size(), point.observations.size());
    for (size_t k = 0; k < parsed.track.size(); ++k) {
      const Observation& observation = point.observations[k];
      const SynthCamera& camera = scene.cameras[observation.camera_index];
      EXPECT_EQ(parsed.track[k].first, camera.image_id);
      EXPECT_EQ(parsed.track[k].second, observation.point2d_index);
      // The track and the image's POINTS2D point at each other.
      const ParsedPoint2d& p2d =
          model.images.at(camera.image_id).points2d.at(observation.point2d_index);
      EXPECT_EQ(p2d.point3d_id, point.point3d_id);
      EXPECT_EQ(p2d.x, observation.pixel.x());
      EXPECT_EQ(p2d.y, observation.pixel.y());
    }
  }
  for (const auto& [id, image] : model.images) {
    for (size_t k = 0; k < image.points2d.size(); ++k) {
      const long point3d_id = image.points2d[k].point3d_id;
      ASSERT_TRUE(model.points.count(point3d_id)) << "image " << id << " keypoint " << k;
      const auto& track = model.points.at(point3d_id).track;
      EXPECT_NE(std::find(track.begin(), track.end(), std::make_pair(id, static_cast<int>(k))),
                track.end());
      ++tracked_points2d;
    }
  }
  EXPECT_EQ(tracked_points2d, static_cast<size_t>(ComputeStats(scene).observations));
}

TEST(SynthFilesTest, GeoJsonCarriesTheCrsAndEveryPolygon) {
  const SynthScene& scene = DefaultScene();
  const auto json = nlohmann::json::parse(MapGeoJson(scene));
  EXPECT_EQ(json.at("type"), "FeatureCollection");
  EXPECT_EQ(json.at("crs").at("type"), "name");
  EXPECT_EQ(json.at("crs").at("properties").at("name"), "urn:ogc:def:crs:EPSG::28992");
  const auto& features = json.at("features");
  ASSERT_EQ(features.size(), scene.polygons.size());
  for (size_t i = 0; i < features.size(); ++i) {
    const auto& feature = features[i];
    const MapPolygon& polygon = scene.polygons[i];
    const auto& properties = feature.at("properties");
    EXPECT_EQ(properties.at("id"), polygon.id);
    EXPECT_EQ(properties.at("class"), polygon.class_name);
    EXPECT_EQ(properties.contains("height_m"), polygon.IsBuilding());
    if (polygon.height_m) {
      EXPECT_EQ(properties.at("height_m").get<double>(), *polygon.height_m);
    }
    EXPECT_EQ(properties.contains("levels"), polygon.levels.has_value());
    EXPECT_EQ(properties.contains("base_height_m"), polygon.base_height_m != 0.0);
    EXPECT_EQ(feature.at("geometry").at("type"), "Polygon");
    const auto& rings = feature.at("geometry").at("coordinates");
    ASSERT_EQ(rings.size(), 1 + polygon.holes.size());
    for (size_t r = 0; r < rings.size(); ++r) {
      const Ring& ring = r == 0 ? polygon.exterior : polygon.holes[r - 1];
      ASSERT_EQ(rings[r].size(), ring.size() + 1);
      EXPECT_EQ(rings[r].front(), rings[r].back()) << "closed";
      for (size_t k = 0; k < ring.size(); ++k) {
        EXPECT_EQ(rings[r][k][0].get<double>(), ring[k].x());
        EXPECT_EQ(rings[r][k][1].get<double>(), ring[k].y());
      }
    }
  }
}

TEST(SynthFilesTest, CameraJsonAndGroundTruthHaveTheAgreedFormat) {
  const SynthScene& scene = DefaultScene();
  for (const SynthCamera& camera : scene.cameras) {
    const auto json = nlohmann::ordered_json::parse(CameraJson(scene, camera));
    std::vector<std::string> keys;
    for (const auto& [key, value] : json.items()) keys.push_back(key);
    EXPECT_THAT(keys, testing::ElementsAre("name", "width", "height", "model", "params", "qvec",
                                           "tvec", "crs"));
    EXPECT_EQ(json.at("name"), camera.name);
    EXPECT_EQ(json.at("model"), CameraModelName(camera.intrinsics.model));
    EXPECT_EQ(json.at("params").get<std::vector<double>>(), camera.intrinsics.params);
    EXPECT_EQ(json.at("qvec")[0].get<double>(), camera.cam_from_map.rotation.w());
    EXPECT_EQ(json.at("tvec")[2].get<double>(), camera.cam_from_map.translation.z());
    EXPECT_EQ(json.at("crs"), "EPSG:28992");
    EXPECT_EQ(CameraJsonFileName(camera), camera.name.substr(0, camera.name.size() - 4) + ".json");
  }
  const auto truth = nlohmann::json::parse(GroundTruthJson(scene));
  EXPECT_EQ(truth.at("crs"), "EPSG:28992");
  EXPECT_EQ(truth.at("scale").get<double>(), scene.map_from_sfm.scale);
  EXPECT_EQ(truth.at("sfm_from_map").at("scale").get<double>(), scene.sfm_from_map.scale);
  ASSERT_EQ(truth.at("cameras").size(), scene.cameras.size());
  for (size_t i = 0; i < scene.cameras.size(); ++i) {
    const auto& camera = truth.at("cameras")[i];
    EXPECT_EQ(camera.at("name"), scene.cameras[i].name);
    EXPECT_EQ(camera.at("tvec")[0].get<double>(), scene.cameras[i].cam_from_map.translation.x());
  }
}

TEST(SynthFilesTest, NoiseMovesSfmPointsAndPixelsButNotTheTruth) {
  SynthOptions options;
  options.seed = 5;
  options.point_noise_sigma_m = 0.05;
  options.pixel_noise_sigma_px = 0.5;
  const SynthScene noisy = GenerateSyntheticCampus(options);
  options.point_noise_sigma_m = 0;
  options.pixel_noise_sigma_px = 0;
  const SynthScene exact = GenerateSyntheticCampus(options);
  ASSERT_EQ(noisy.points.size(), exact.points.size());
  double point_sq = 0, pixel_sq = 0;
  size_t pixels = 0;
  for (size_t i = 0; i < exact.points.size(); ++i) {
    ASSERT_EQ(noisy.points[i].xyz_map, exact.points[i].xyz_map);
    point_sq +=
        (noisy.map_from_sfm.Apply(noisy.points[i].xyz_sfm) - exact.points[i].xyz_map).squaredNorm();
    for (size_t k = 0; k < exact.points[i].observations.size(); ++k) {
      pixel_sq += (noisy.points[i].observations[k].pixel - exact.points[i].observations[k].pixel)
                      .squaredNorm();
      ++pixels;
    }
  }
  const double point_rms = std::sqrt(point_sq / (3.0 * exact.points.size()));
  const double pixel_rms = std::sqrt(pixel_sq / (2.0 * pixels));
  EXPECT_NEAR(point_rms, 0.05, 0.005);
  EXPECT_NEAR(pixel_rms, 0.5, 0.05);
  // ERROR, the 8th column of points3D.txt, is the mean reprojection error: not 0 with noise.
  int lines = 0;
  for (const std::string& line : Lines(ColmapTextModel(noisy).points3d)) {
    if (line.starts_with("#")) continue;
    std::istringstream in(line);
    std::string column;
    for (int k = 0; k < 8; ++k) in >> column;
    EXPECT_GT(std::stod(column), 0.0) << line;
    ++lines;
  }
  EXPECT_EQ(lines, static_cast<int>(noisy.points.size()));
}

TEST(SynthFilesTest, WriteSceneWritesEveryFileAndTheReadme) {
  SynthOptions options;
  options.cameras = 6;
  options.buildings = 4;
  const SynthScene scene = GenerateSyntheticCampus(options);
  ScratchDir dir;
  WriteScene(scene, dir.path(), "geolift-synth --out x --cameras 6 --buildings 4");
  for (const char* name : {"map.geojson", "sfm/cameras.txt", "sfm/images.txt", "sfm/points3D.txt",
                           "gcp.csv", "gcp_2d.csv", "ground_truth.json", "README.md"}) {
    EXPECT_TRUE(std::filesystem::is_regular_file(dir.path() / name)) << name;
  }
  for (const SynthCamera& camera : scene.cameras) {
    EXPECT_TRUE(
        std::filesystem::is_regular_file(dir.path() / "cameras" / CameraJsonFileName(camera)));
  }
  EXPECT_THAT(ReadFile(dir.path() / "README.md"),
              testing::HasSubstr("geolift-synth --out x --cameras 6 --buildings 4"));
  EXPECT_THROW(WriteScene(scene, "/proc/no/such/dir", "x"), Error);
}

TEST(SynthCommandTest, WritesAFolderAndRejectsBadArguments) {
  const std::string binary = std::string(GEOLIFT_BINARY_DIR) + "/bin/geolift-synth";
  if (!std::filesystem::exists(binary)) GTEST_SKIP() << binary << " is not built";
  ScratchDir dir;
  const std::string out = (dir.path() / "campus").string();
  auto run = [](const std::string& command) {
    const int status = std::system((command + " >/dev/null 2>&1").c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  EXPECT_EQ(run(binary + " --out " + out +
                " --seed 3 --cameras 4 --buildings 3 --origin 120000.5,480000"),
            0);
  EXPECT_TRUE(std::filesystem::is_regular_file(out + "/map.geojson"));
  EXPECT_TRUE(std::filesystem::is_regular_file(out + "/cameras/img_0004.json"));
  EXPECT_THAT(ReadFile(out + "/README.md"), testing::HasSubstr("--seed 3 --cameras 4"));
  const auto truth = nlohmann::json::parse(ReadFile(out + "/ground_truth.json"));
  EXPECT_EQ(truth.at("site_min")[0].get<double>(), 120000.5);
  EXPECT_EQ(run(binary), 2);
  EXPECT_EQ(run(binary + " --out " + out + " --cameras x"), 2);
  EXPECT_EQ(run(binary + " --out " + out + " --buildings 1"), 2);
  EXPECT_EQ(run(binary + " --out " + out + " --frobnicate"), 2);
  EXPECT_EQ(run(binary + " --help"), 0);
  // Issue 12's options.
  const std::string osm = (dir.path() / "osm").string();
  EXPECT_EQ(run(binary + " --out " + osm +
                " --cameras 4 --buildings 3 --osm --no-height-share 0.34 --gcp-noise 1"),
            0);
  EXPECT_TRUE(std::filesystem::is_regular_file(osm + "/gcp_noisy.csv"));
  EXPECT_FALSE(std::filesystem::exists(osm + "/truth"));
  EXPECT_THAT(ReadFile(osm + "/map.geojson"), testing::HasSubstr("\"footway\""));
  EXPECT_EQ(nlohmann::json::parse(ReadFile(osm + "/ground_truth.json"))["buildings"].size(), 3u);
  EXPECT_EQ(run(binary + " --out " + osm + " --acceptance huge"), 2);
  EXPECT_EQ(run(binary + " --out " + osm + " --no-height-share 2"), 2);
  EXPECT_EQ(run(binary + " --out " + osm + " --gcp-noise -1"), 2);
}

// ---- Issue 12: OSM-style overlaps, buildings without heights, noisy GCPs, exact truth maps.

SynthOptions SmallAcceptance() { return AcceptanceOptions(/*small=*/true); }

bool InPolygonForTest(const Vector2d& p, const MapPolygon& polygon) {
  auto in_ring = [](const Vector2d& q, const std::vector<Vector2d>& ring) {
    bool inside = false;
    for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
      if ((ring[j].y() > q.y()) != (ring[i].y() > q.y()) &&
          q.x() < ring[j].x() + (q.y() - ring[j].y()) * (ring[i].x() - ring[j].x()) /
                                    (ring[i].y() - ring[j].y())) {
        inside = !inside;
      }
    }
    return inside;
  };
  if (!in_ring(p, polygon.exterior)) return false;
  for (const auto& hole : polygon.holes) {
    if (in_ring(p, hole)) return false;
  }
  return true;
}

TEST(SynthOsmTest, LawnsRunUnderBuildingsAndFootwaysCrossLawns) {
  const SynthScene scene = GenerateSyntheticCampus(SmallAcceptance());
  int footways = 0, buildings_on_lawns = 0, footways_on_lawns = 0;
  for (const MapPolygon& polygon : scene.polygons) {
    if (polygon.class_name == "lawn") {
      EXPECT_TRUE(polygon.holes.empty());
    }
    const Vector2d inside = 0.5 * (polygon.exterior[0] + polygon.exterior[2]);
    const bool on_lawn =
        std::any_of(scene.polygons.begin(), scene.polygons.end(), [&](const MapPolygon& other) {
          return other.class_name == "lawn" &&
                 InPolygonForTest(polygon.exterior[0] + 0.01 * (inside - polygon.exterior[0]),
                                  other);
        });
    if (polygon.IsBuilding() && on_lawn) ++buildings_on_lawns;
    if (polygon.class_name == "footway") {
      ++footways;
      if (on_lawn) ++footways_on_lawns;
      EXPECT_EQ(polygon.label, "pavement");
    }
  }
  EXPECT_EQ(buildings_on_lawns, 6);
  EXPECT_GE(footways, 6);
  EXPECT_EQ(footways_on_lawns, footways);
}

TEST(SynthOsmTest, TruthFollowsTheLabelPriority) {
  const SynthScene scene = GenerateSyntheticCampus(SmallAcceptance());
  EXPECT_GT(LabelPriority("building"), LabelPriority("water"));
  EXPECT_GT(LabelPriority("water"), LabelPriority("pavement"));
  EXPECT_GT(LabelPriority("pavement"), LabelPriority("plants"));
  EXPECT_GT(LabelPriority("plants"), LabelPriority("unknown"));
  // On a fine grid over the site: the truth is the highest-priority polygon containing the point,
  // and its height is that polygon's.
  int plaza = 0, building = 0, footway_on_lawn = 0, water = 0;
  for (double x = 0.3; x < 200.0; x += 1.7) {
    for (double y = 0.3; y < 200.0; y += 1.7) {
      const Vector2d p = scene.site_min_map + Vector2d(x, y);
      int best = -1;
      const MapPolygon* top = nullptr;
      bool lawn = false;
      for (const MapPolygon& polygon : scene.polygons) {
        if (!InPolygonForTest(p, polygon)) continue;
        lawn = lawn || polygon.class_name == "lawn";
        if (LabelPriority(polygon.label) >= best) {
          best = LabelPriority(polygon.label);
          top = &polygon;
        }
      }
      ASSERT_NE(top, nullptr) << "the map covers the site";
      EXPECT_EQ(TrueSurfacePolygonAt(scene, p), top->id);
      EXPECT_EQ(TrueLabelAt(scene, p), top->label);
      EXPECT_EQ(TrueGroundHeightAt(scene, p), top->base_height_m);
      plaza += top->class_name == "plaza";
      building += top->IsBuilding();
      water += top->label == "water";
      footway_on_lawn += top->class_name == "footway" && lawn;
    }
  }
  EXPECT_GT(plaza, 10);
  EXPECT_GT(building, 100);
  EXPECT_GT(water, 5);
  EXPECT_GT(footway_on_lawn, 50);
  EXPECT_EQ(TrueLabelAt(scene, scene.site_min_map - Vector2d(1.0, 1.0)), "unknown");
  EXPECT_FALSE(TrueGroundHeightAt(scene, scene.site_min_map - Vector2d(1.0, 1.0)));
}

TEST(SynthOsmTest, GroundPointsLieOnTheTrueSurface) {
  const SynthScene scene = GenerateSyntheticCampus(SmallAcceptance());
  int ground = 0;
  for (const SynthPoint& point : scene.points) {
    EXPECT_NE(point.surface, Surface::kRoof);
    if (point.surface != Surface::kGround) continue;
    ++ground;
    EXPECT_EQ(TrueSurfacePolygonAt(scene, point.xyz_map.head<2>()), point.polygon_id);
    EXPECT_EQ(point.xyz_map.z(), *TrueGroundHeightAt(scene, point.xyz_map.head<2>()));
  }
  EXPECT_GT(ground, 200);
}

TEST(SynthOsmTest, BuildingsWithoutHeightsKeepTheirTruthAndTheRestIsUnchanged) {
  SynthOptions with = SmallAcceptance(), without = SmallAcceptance();
  without.no_height_share = 0.0;
  const SynthScene a = GenerateSyntheticCampus(with), b = GenerateSyntheticCampus(without);
  ASSERT_EQ(a.polygons.size(), b.polygons.size());
  int hidden = 0;
  for (size_t i = 0; i < a.polygons.size(); ++i) {
    EXPECT_EQ(a.polygons[i].exterior, b.polygons[i].exterior);
    EXPECT_EQ(a.polygons[i].height_m, b.polygons[i].height_m);
    if (a.polygons[i].IsBuilding() && !a.polygons[i].height_in_map) ++hidden;
  }
  EXPECT_EQ(hidden, 2);  // a third of 6
  const auto map = nlohmann::json::parse(MapGeoJson(a));
  const auto truth = nlohmann::json::parse(GroundTruthJson(a));
  int without_height = 0;
  for (const auto& feature : map["features"]) {
    if (feature["properties"]["class"] != "building") continue;
    const int id = feature["properties"]["id"];
    const MapPolygon& polygon = a.Polygon(id);
    EXPECT_EQ(feature["properties"].contains("height_m"), polygon.height_in_map);
    if (!polygon.height_in_map) {
      ++without_height;
      EXPECT_FALSE(feature["properties"].contains("levels"));
    }
  }
  EXPECT_EQ(without_height, 2);
  ASSERT_EQ(truth["buildings"].size(), 6u);
  for (const auto& building : truth["buildings"]) {
    EXPECT_EQ(building["height_m"].get<double>(), *a.Polygon(building["id"]).height_m);
  }
}

TEST(SynthOsmTest, CamerasSeeTheRoofEdgesOfBuildingsWithoutHeights) {
  const SynthScene scene = GenerateSyntheticCampus(SmallAcceptance());
  // The upper envelope of each building's tracked facade points reaches its roof within 1%.
  for (const MapPolygon& polygon : scene.polygons) {
    if (!polygon.IsBuilding()) continue;
    double top = -1.0;
    int seen = 0;
    for (const SynthPoint& point : scene.points) {
      if (point.polygon_id != polygon.id || point.surface != Surface::kFacade) continue;
      top = std::max(top, point.xyz_map.z());
      ++seen;
    }
    EXPECT_GT(seen, 30) << polygon.id;
    if (!polygon.height_in_map) {
      EXPECT_GT(top, polygon.base_height_m + 0.99 * *polygon.height_m) << polygon.id;
    }
  }
}

TEST(SynthSparseWalkTest, SfmErrorsMoveOnlyTheSfmPointsAlongTheirFirstRay) {
  SynthOptions exact = SparseWalkOptions();
  exact.sfm_depth_noise_fraction = 0;
  exact.sfm_outlier_fraction = 0;
  const SynthScene a = GenerateSyntheticCampus(SparseWalkOptions());
  const SynthScene b = GenerateSyntheticCampus(exact);
  ASSERT_EQ(a.points.size(), b.points.size());
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i)
    EXPECT_EQ(a.cameras[i].center_map, b.cameras[i].center_map);
  int outliers = 0;
  std::vector<double> relative;  // depth error over distance, the others
  for (size_t i = 0; i < a.points.size(); ++i) {
    const SynthPoint& p = a.points[i];
    ASSERT_EQ(p.xyz_map, b.points[i].xyz_map) << "the map-frame truth stays exact";
    const Vector3d error = a.map_from_sfm.Apply(p.xyz_sfm) - p.xyz_map;
    const Vector3d ray = p.xyz_map - a.cameras[p.observations.front().camera_index].center_map;
    if (error.cross(ray.normalized()).norm() > 1e-6) {
      ++outliers;
      continue;
    }
    relative.push_back(error.norm() / ray.norm());
  }
  const double n = static_cast<double>(a.points.size());
  EXPECT_GT(outliers, 0.01 * n);
  EXPECT_LT(outliers, 0.03 * n);
  std::nth_element(relative.begin(), relative.begin() + relative.size() / 2, relative.end());
  // The median of |N(0, 0.02)| is 0.02 x 0.674.
  EXPECT_NEAR(relative[relative.size() / 2], 0.02 * 0.674, 0.002);
}

TEST(SynthGcpTest, ClickErrorsAreIndependentGaussianAndDeterministic) {
  SynthOptions options;
  options.cameras = 6;
  const SynthScene scene = GenerateSyntheticCampus(options);
  GcpOptions exact;
  EXPECT_EQ(GcpCsv(scene, exact), GcpCsv(scene));
  GcpOptions noisy;
  noisy.click_sigma_m = 1.0;
  noisy.seed = 5;
  const std::string a = GcpCsv(scene, noisy);
  EXPECT_EQ(a, GcpCsv(scene, noisy));
  noisy.seed = 6;
  EXPECT_NE(a, GcpCsv(scene, noisy));
  // Against the exact file: the SfM columns are equal, the map columns moved by N(0, 1) each.
  std::istringstream exact_in(GcpCsv(scene)), noisy_in(a);
  std::string e_line, n_line;
  std::getline(exact_in, e_line);
  std::getline(noisy_in, n_line);
  std::vector<double> errors;
  double xy_product = 0.0;
  while (std::getline(exact_in, e_line) && std::getline(noisy_in, n_line)) {
    std::vector<double> e, n;
    for (auto [line, out] : {std::pair{&e_line, &e}, std::pair{&n_line, &n}}) {
      std::istringstream fields(*line);
      std::string field;
      while (std::getline(fields, field, ',')) out->push_back(std::stod(field));
    }
    ASSERT_EQ(e.size(), 6u);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(e[k], n[k]);
    for (int k = 3; k < 6; ++k) errors.push_back(n[k] - e[k]);
    xy_product += (n[3] - e[3]) * (n[4] - e[4]);
  }
  ASSERT_GT(errors.size(), 150u);
  double mean = 0.0, var = 0.0;
  for (double v : errors) mean += v / errors.size();
  for (double v : errors) var += (v - mean) * (v - mean) / (errors.size() - 1);
  EXPECT_LT(std::abs(mean), 4.0 / std::sqrt(errors.size()));
  EXPECT_NEAR(std::sqrt(var), 1.0, 0.15);
  EXPECT_LT(std::abs(xy_product / (errors.size() / 3)), 0.3);  // x and y errors uncorrelated
  // gcp_noisy.csv: two foot corners per building, with heights.
  const std::string foot = GcpCsv(scene, NoisyGcpOptions(1.0, 1));
  EXPECT_EQ(std::count(foot.begin(), foot.end(), '\n'), 1 + 2 * options.buildings);
}

TEST(SynthTruthMapsTest, EveryObservedPointIsWhereTheTruthRayHitsAndLabelled) {
  const SynthScene scene = GenerateSyntheticCampus(SmallAcceptance());
  int checked = 0, worst_label = 0;
  double worst_rel = 0.0;
  for (const SynthPoint& point : scene.points) {
    for (const Observation& ob : point.observations) {
      const SynthCamera& camera = scene.cameras[ob.camera_index];
      const TruthHit hit = TruthAtPixel(scene, camera, ob.pixel);
      const double z = camera.cam_from_map.Apply(point.xyz_map).z();
      ASSERT_TRUE(hit.depth_m) << point.point3d_id;
      worst_rel = std::max(worst_rel, std::abs(*hit.depth_m - z) / z);
      const uint8_t expected = point.surface == Surface::kFacade                     ? 1
                               : scene.Polygon(point.polygon_id).label == "pavement" ? 3
                                                                                     : 2;
      worst_label += hit.label_id != expected;
      ++checked;
    }
  }
  EXPECT_GT(checked, 2000);
  EXPECT_LT(worst_rel, 1e-6);
  EXPECT_EQ(worst_label, 0);
}

TEST(SynthTruthMapsTest, MapsHaveTheContextFormatAndSkyAboveTheHorizon) {
  const SynthScene scene = GenerateSyntheticCampus(SmallAcceptance());
  const SynthCamera& camera = scene.cameras[0];
  const TruthMaps maps = RenderTruth(scene, camera);
  ASSERT_EQ(maps.width, 320);
  ASSERT_EQ(maps.height, 240);
  ASSERT_EQ(maps.depth_m.size(), 320u * 240u);
  std::map<int, int> counts;
  for (size_t i = 0; i < maps.labels.size(); ++i) {
    ++counts[maps.labels[i]];
    // Depth exactly where something is hit; sky (5) and unknown (0) only where nothing is.
    EXPECT_EQ(std::isfinite(maps.depth_m[i]), maps.labels[i] != 5 && maps.labels[i] != 0) << i;
  }
  EXPECT_GT(counts[1], 1000);  // a building
  EXPECT_GT(counts[5], 1000);  // sky
  EXPECT_GT(counts[2] + counts[3], 1000);
  // The pixel at the centre of the image agrees with TruthAtPixel.
  const TruthHit centre = TruthAtPixel(scene, camera, Vector2d(160.5, 120.5));
  EXPECT_EQ(maps.labels[120 * 320 + 160], centre.label_id);
  ScratchDir dir;
  WriteTruthMaps(scene, dir.path());
  const auto legend = nlohmann::json::parse(ReadFile(dir.path() / "truth" / "labels.json"));
  EXPECT_EQ(legend["1"], "building");
  EXPECT_EQ(legend["5"], "sky");
  EXPECT_TRUE(std::filesystem::is_regular_file(dir.path() / "truth" / camera.name / "depth.npy"));
  EXPECT_TRUE(std::filesystem::is_regular_file(dir.path() / "truth" / camera.name / "labels.npy"));
}

}  // namespace
}  // namespace geolift::synth
