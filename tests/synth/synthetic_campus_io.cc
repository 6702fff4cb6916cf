// Writers of a synthetic scene: GeoJSON map, COLMAP text model, GCPs, ground truth, per-camera
// JSON.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/npy.h"
#include "tests/synth/synthetic_campus.h"

namespace geolift::synth {
namespace {

using Json = nlohmann::ordered_json;

// Shortest round-trip form of a double.
std::string Num(double v) { return fmt::format("{}", v); }

Json ArrayOf(const Eigen::Vector2d& v) { return Json::array({v.x(), v.y()}); }
Json ArrayOf(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }
Json ArrayOf(const Eigen::Quaterniond& q) { return Json::array({q.w(), q.x(), q.y(), q.z()}); }
Json ArrayOf(const Eigen::Matrix3d& m) {
  Json rows = Json::array();
  for (int r = 0; r < 3; ++r) rows.push_back(Json::array({m(r, 0), m(r, 1), m(r, 2)}));
  return rows;
}

Json SimilarityJson(const Similarity3& similarity) {
  Json json;
  json["scale"] = similarity.scale;
  json["rotation"] = ArrayOf(similarity.rotation);
  json["translation"] = ArrayOf(similarity.translation);
  return json;
}

Json RingJson(const std::vector<Eigen::Vector2d>& ring) {
  Json coordinates = Json::array();
  for (const Eigen::Vector2d& p : ring) coordinates.push_back(ArrayOf(p));
  coordinates.push_back(ArrayOf(ring.front()));  // GeoJSON rings are closed
  return coordinates;
}

std::string CrsName(int epsg) { return fmt::format("EPSG:{}", epsg); }

void WriteFile(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) Fail("cannot write {}: {}", path.string(), std::strerror(errno));
  out << text;
  out.close();
  if (!out) Fail("cannot write {}: {}", path.string(), std::strerror(errno));
}

}  // namespace

std::string MapGeoJson(const SynthScene& scene) {
  std::string text = "{\n\"type\": \"FeatureCollection\",\n\"name\": \"synthetic_campus\",\n";
  Json crs;
  crs["type"] = "name";
  crs["properties"]["name"] = fmt::format("urn:ogc:def:crs:EPSG::{}", scene.options.epsg);
  text += "\"crs\": " + crs.dump() + ",\n\"features\": [\n";
  for (size_t i = 0; i < scene.polygons.size(); ++i) {
    const MapPolygon& polygon = scene.polygons[i];
    Json feature;
    feature["type"] = "Feature";
    feature["id"] = polygon.id;
    Json& properties = feature["properties"];
    properties["id"] = polygon.id;
    properties["class"] = polygon.class_name;
    if (polygon.height_m && polygon.height_in_map) properties["height_m"] = *polygon.height_m;
    if (polygon.levels && polygon.height_in_map) properties["levels"] = *polygon.levels;
    if (polygon.base_height_m != 0.0) properties["base_height_m"] = polygon.base_height_m;
    Json& geometry = feature["geometry"];
    geometry["type"] = "Polygon";
    geometry["coordinates"] = Json::array({RingJson(polygon.exterior)});
    for (const auto& hole : polygon.holes) geometry["coordinates"].push_back(RingJson(hole));
    text += feature.dump();
    text += i + 1 < scene.polygons.size() ? ",\n" : "\n";
  }
  text += "]\n}\n";
  return text;
}

namespace {

// With `all_points2d`, every image's 2D points (observations index into them); without, the
// observations' pixels.
ColmapText ColmapTextOf(const SynthScene& scene,
                        const std::vector<std::vector<Eigen::Vector2d>>* all_points2d) {
  ColmapText model;
  const size_t image_count = scene.cameras.size();

  model.cameras = fmt::format(
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      "# Number of cameras: {}\n",
      image_count);
  for (const SynthCamera& camera : scene.cameras) {
    const Intrinsics& in = camera.intrinsics;
    model.cameras += fmt::format("{} {} {} {}", camera.image_id, CameraModelName(in.model),
                                 in.width_px, in.height_px);
    for (double p : in.params) model.cameras += " " + Num(p);
    model.cameras += "\n";
  }

  // Each image's POINTS2D, in point2d_index order.
  struct Point2d {
    Eigen::Vector2d pixel;
    int point3d_id;
  };
  std::vector<std::vector<Point2d>> points2d(image_count);
  if (all_points2d) {
    if (all_points2d->size() != image_count)
      Fail("COLMAP text model: 2D points for {} images, but {} images", all_points2d->size(),
           image_count);
    for (size_t i = 0; i < image_count; ++i) {
      for (const Eigen::Vector2d& pixel : (*all_points2d)[i]) points2d[i].push_back({pixel, -1});
    }
  }
  size_t observations = 0;
  for (const SynthPoint& point : scene.points) {
    for (const Observation& observation : point.observations) {
      auto& list = points2d[observation.camera_index];
      const auto index = static_cast<size_t>(observation.point2d_index);
      if (all_points2d) {
        if (index >= list.size())
          Fail("COLMAP text model: point {} observes 2D point {} of image {}, which has {}",
               point.point3d_id, index, observation.camera_index + 1, list.size());
        list[index].point3d_id = point.point3d_id;
      } else {
        if (list.size() <= index) list.resize(index + 1, Point2d{Eigen::Vector2d::Zero(), -1});
        list[index] = Point2d{observation.pixel, point.point3d_id};
      }
      ++observations;
    }
  }

  model.images = fmt::format(
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
      "# Number of images: {}, mean observations per image: {}\n",
      image_count, Num(image_count > 0 ? static_cast<double>(observations) / image_count : 0.0));
  for (size_t i = 0; i < image_count; ++i) {
    const SynthCamera& camera = scene.cameras[i];
    const Eigen::Quaterniond& q = camera.cam_from_sfm.rotation;
    const Eigen::Vector3d& t = camera.cam_from_sfm.translation;
    model.images += fmt::format("{} {} {} {} {} {} {} {} {} {}\n", camera.image_id, Num(q.w()),
                                Num(q.x()), Num(q.y()), Num(q.z()), Num(t.x()), Num(t.y()),
                                Num(t.z()), camera.image_id, camera.name);
    std::string line;
    for (const Point2d& p : points2d[i]) {
      if (!line.empty()) line += ' ';
      line += fmt::format("{} {} {}", Num(p.pixel.x()), Num(p.pixel.y()), p.point3d_id);
    }
    model.images += line + "\n";
  }

  model.points3d = fmt::format(
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      "# Number of points: {}, mean track length: {}\n",
      scene.points.size(),
      Num(scene.points.empty() ? 0.0 : static_cast<double>(observations) / scene.points.size()));
  const bool noisy = all_points2d || scene.options.point_noise_sigma_m > 0.0 ||
                     scene.options.pixel_noise_sigma_px > 0.0;
  for (const SynthPoint& point : scene.points) {
    // ERROR: the mean reprojection error in the SfM frame; exactly 0 without noise, where the
    // observations are the exact projections (up to double rounding, some 1e-12 px); measured
    // for detected 2D points (all_points2d).
    double error = 0.0;
    if (noisy && !point.observations.empty()) {
      for (const Observation& observation : point.observations) {
        const SynthCamera& camera = scene.cameras[observation.camera_index];
        const auto pixel = camera.intrinsics.Project(camera.cam_from_sfm.Apply(point.xyz_sfm));
        error += pixel ? (*pixel - observation.pixel).norm() : 0.0;
      }
      error /= static_cast<double>(point.observations.size());
    }
    model.points3d += fmt::format(
        "{} {} {} {} {} {} {} {}", point.point3d_id, Num(point.xyz_sfm.x()), Num(point.xyz_sfm.y()),
        Num(point.xyz_sfm.z()), point.rgb[0], point.rgb[1], point.rgb[2], Num(error));
    for (const Observation& observation : point.observations) {
      model.points3d += fmt::format(" {} {}", scene.cameras[observation.camera_index].image_id,
                                    observation.point2d_index);
    }
    model.points3d += "\n";
  }
  return model;
}

}  // namespace

ColmapText ColmapTextModel(const SynthScene& scene) { return ColmapTextOf(scene, nullptr); }

ColmapText ColmapTextModel(const SynthScene& scene,
                           const std::vector<std::vector<Eigen::Vector2d>>& points2d) {
  return ColmapTextOf(scene, &points2d);
}

std::string GcpCsv(const SynthScene& scene, bool with_heights) {
  std::string text = "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n";
  for (const MapPolygon& polygon : scene.polygons) {
    if (!polygon.IsBuilding()) continue;
    for (double z : {polygon.base_height_m, polygon.base_height_m + *polygon.height_m}) {
      for (const Eigen::Vector2d& corner : polygon.exterior) {
        const Eigen::Vector3d map(corner.x(), corner.y(), z);
        const Eigen::Vector3d sfm = scene.sfm_from_map.Apply(map);
        text += fmt::format("{},{},{},{},{},{}\n", Num(sfm.x()), Num(sfm.y()), Num(sfm.z()),
                            Num(map.x()), Num(map.y()), with_heights ? Num(map.z()) : "");
      }
    }
  }
  return text;
}

std::string GroundTruthJson(const SynthScene& scene) {
  Json json;
  json["description"] =
      "Ground truth of a synthetic campus. Top level: map_from_sfm, x_map = scale * rotation * "
      "x_sfm "
      "+ translation. Cameras: x_cam = R(qvec) * x_map + tvec (COLMAP convention), x_map in the "
      "CRS.";
  json["crs"] = CrsName(scene.options.epsg);
  const Json map_from_sfm = SimilarityJson(scene.map_from_sfm);
  json["scale"] = map_from_sfm["scale"];
  json["rotation"] = map_from_sfm["rotation"];
  json["translation"] = map_from_sfm["translation"];
  json["sfm_from_map"] = SimilarityJson(scene.sfm_from_map);
  json["seed"] = scene.options.seed;
  json["site_min"] = ArrayOf(scene.site_min_map);
  json["site_max"] = ArrayOf(scene.site_max_map);
  const bool hidden_heights = std::any_of(scene.polygons.begin(), scene.polygons.end(),
                                          [](const MapPolygon& p) { return !p.height_in_map; });
  if (hidden_heights || scene.options.osm_overlaps) {
    // The truth the map does not say: every building's height (also those without height_m in
    // the map) and the rule that resolves overlaps.
    json["label_priority"] = Json::array({"building", "water", "pavement", "plants", "unknown"});
    Json buildings = Json::array();
    for (const MapPolygon& polygon : scene.polygons) {
      if (!polygon.IsBuilding()) continue;
      Json b;
      b["id"] = polygon.id;
      b["height_m"] = *polygon.height_m;
      b["base_height_m"] = polygon.base_height_m;
      b["height_in_map"] = polygon.height_in_map;
      buildings.push_back(std::move(b));
    }
    json["buildings"] = std::move(buildings);
  }
  auto cameras_json = [](const std::vector<SynthCamera>& list) {
    Json cameras = Json::array();
    for (const SynthCamera& camera : list) {
      Json c;
      c["name"] = camera.name;
      c["image_id"] = camera.image_id;
      c["aerial"] = camera.aerial;
      c["ground_polygon_id"] = camera.ground_polygon_id;
      c["qvec"] = ArrayOf(camera.cam_from_map.rotation);
      c["tvec"] = ArrayOf(camera.cam_from_map.translation);
      c["center"] = ArrayOf(camera.center_map);
      cameras.push_back(std::move(c));
    }
    return cameras;
  };
  json["cameras"] = cameras_json(scene.cameras);
  // Issue 15's additions, only where the scene has them (the default file stays as it was).
  if (!scene.test_cameras.empty()) json["test_cameras"] = cameras_json(scene.test_cameras);
  if (!scene.repeated_building_ids.empty())
    json["repeated_building_ids"] = scene.repeated_building_ids;
  return json.dump(1) + "\n";
}

std::string CameraJson(const SynthScene& scene, const SynthCamera& camera) {
  Json json;
  json["name"] = camera.name;
  json["width"] = camera.intrinsics.width_px;
  json["height"] = camera.intrinsics.height_px;
  json["model"] = std::string(CameraModelName(camera.intrinsics.model));
  json["params"] = camera.intrinsics.params;
  json["qvec"] = ArrayOf(camera.cam_from_map.rotation);
  json["tvec"] = ArrayOf(camera.cam_from_map.translation);
  json["crs"] = CrsName(scene.options.epsg);
  return json.dump(2) + "\n";
}

std::string CameraJsonFileName(const SynthCamera& camera) {
  return std::filesystem::path(camera.name).stem().string() + ".json";
}

std::string ReadmeMarkdown(const SynthScene& scene, std::string_view command_line) {
  const SceneStats stats = ComputeStats(scene);
  auto counts = [](const std::map<std::string, int>& map) {
    std::string text;
    for (const auto& [name, count] : map) {
      text += fmt::format("{}{} {}", text.empty() ? "" : ", ", count, name);
    }
    return text;
  };
  const SynthOptions& o = scene.options;
  std::string surfaces;
  for (const auto& [surface, count] : stats.points_per_surface) {
    if (!surfaces.empty()) surfaces += ", ";
    surfaces += surface == "facade" ? "facades" : surface == "roof" ? "roofs" : "the ground";
  }
  if (stats.points_per_surface.count("roof") == 0) surfaces += " (roofs need aerial cameras)";
  std::string text = fmt::format(
      "# Synthetic campus\n\n"
      "A synthetic test scene made by geolift's generator (tests/synth): a GIS map of a campus, "
      "a Structure-from-Motion reconstruction of it in an arbitrary similarity frame, and the "
      "exact "
      "ground truth that relates the two. Nothing here was measured; every number is exact up to "
      "double rounding.\n\n"
      "Made by:\n\n    {}\n\n"
      "## Scene\n\n"
      "- site: {} m x {} m, south-west corner at ({}, {}) in {}\n"
      "- {} polygons: {} (by class: {})\n"
      "- {} cameras ({} aerial), {} x {} px\n"
      "- {} points ({}), {} observations, mean track length {:.2f}\n"
      "- SfM frame: x_map = {} * R * x_sfm + t (see ground_truth.json)\n\n"
      "## Files\n\n"
      "- `map.geojson`: the map, a GeoJSON FeatureCollection in {} (named CRS). Properties: `id`, "
      "`class` (building, road, sidewalk, plaza, lawn, pond), `height_m` (buildings: roof above "
      "the "
      "foot), `levels` (some buildings), `base_height_m` (the raised plaza). Exteriors are "
      "counter-clockwise, holes clockwise; vertices lie on a 1/64 m grid.\n"
      "- `sfm/cameras.txt`, `sfm/images.txt`, `sfm/points3D.txt`: a COLMAP text model in the SfM "
      "frame (camera id = image id). Points lie on {}; each is observed, unoccluded, by at least "
      "{} "
      "images.\n"
      "- `gcp.csv`: ground control points, building corners at foot and roof level, "
      "`sfm_x,sfm_y,sfm_z,map_x,map_y,map_z`; `gcp_2d.csv` the same without `map_z`, as corners "
      "clicked on a 2D map give them.\n"
      "- `ground_truth.json`: the similarity map_from_sfm at the top level (`scale`, `rotation`, "
      "`translation`: x_map = scale * rotation * x_sfm + translation), `sfm_from_map`, and each "
      "camera's map-frame pose.\n"
      "- `cameras/<image stem>.json`: per camera its intrinsics (COLMAP model and parameter order) "
      "and map-frame pose: x_cam = R(qvec) * x_map + tvec, qvec = [qw, qx, qy, qz].\n\n"
      "Conventions are COLMAP's: camera x right, y down, z forward; the centre of the top-left "
      "pixel is (0.5, 0.5).\n",
      command_line, o.site_size_m.x(), o.site_size_m.y(), Num(scene.site_min_map.x()),
      Num(scene.site_min_map.y()), CrsName(o.epsg), stats.polygons,
      counts(stats.polygons_per_label), counts(stats.polygons_per_class), stats.cameras,
      stats.aerial_cameras, o.image_width_px, o.image_height_px, stats.points,
      counts(stats.points_per_surface), stats.observations, stats.mean_track_length,
      Num(scene.map_from_sfm.scale), CrsName(o.epsg), surfaces, o.min_track_length);
  const int hidden = static_cast<int>(
      std::count_if(scene.polygons.begin(), scene.polygons.end(),
                    [](const MapPolygon& p) { return p.IsBuilding() && !p.height_in_map; }));
  if (o.osm_overlaps || hidden > 0) {
    text += "\n## Realism (issue 12)\n\n";
    if (o.osm_overlaps) {
      text +=
          "- OpenStreetMap-style overlaps: each lawn covers its whole block, under the buildings, "
          "the pond and the plaza, and footways (class `footway`) cross the lawns. The true "
          "surface at a place is the polygon of the highest label priority there: building > "
          "water > pavement > plants > unknown.\n";
    }
    if (hidden > 0) {
      text += fmt::format(
          "- {} buildings have no `height_m` and no `levels` in the map; every building's true "
          "height is in ground_truth.json (`buildings`).\n",
          hidden);
    }
    text +=
        "- With `--gcp-noise M`: `gcp_noisy.csv` (and `gcp_noisy_2d.csv`, the same clicks without "
        "heights), two foot corners per building, each map "
        "coordinate with its own Gaussian click error. With `--truth-maps`: "
        "`truth/<image name>/depth.npy` (float32 z-depth, metres, NaN: no hit) and `labels.npy` "
        "(uint8, legend in `truth/labels.json`), exact ray casts of the true scene.\n";
  }
  if (!scene.test_cameras.empty() || !scene.repeated_building_ids.empty()) {
    text += "\n## Photos (issue 15)\n\n";
    if (!scene.repeated_building_ids.empty()) {
      text += fmt::format(
          "- A row of {} identical buildings (polygons {}): the same footprint, height and "
          "facades, so that a photo of one matches the others (`repeated_building_ids` in "
          "ground_truth.json).\n",
          scene.repeated_building_ids.size(), fmt::join(scene.repeated_building_ids, ", "));
    }
    if (!scene.test_cameras.empty()) {
      text += fmt::format(
          "- {} test cameras away from the database cameras: their exact poses as camera files "
          "in `test_photos/ground_truth/<stem>.json` (and `test_cameras` in ground_truth.json); "
          "with photos rendered, `test_photos/images/`.\n",
          scene.test_cameras.size());
    }
    text +=
        "- With `--photos`: `photos/`, a COLMAP project (images, database.db, sparse/) built "
        "from the exact geometry; see photos/README.md.\n";
  }
  return text;
}

void WriteTruthMaps(const SynthScene& scene, const std::filesystem::path& out_dir) {
  const std::filesystem::path truth = out_dir / "truth";
  for (const SynthCamera& camera : scene.cameras) {
    const std::filesystem::path dir = truth / camera.name;
    std::error_code error;
    std::filesystem::create_directories(dir, error);
    if (error) Fail("cannot create {}: {}", dir.string(), error.message());
    const TruthMaps maps = RenderTruth(scene, camera);
    const std::vector<size_t> shape = {static_cast<size_t>(maps.height),
                                       static_cast<size_t>(maps.width)};
    WriteNpy(dir / "depth.npy", maps.depth_m, shape, /*sync=*/false);
    WriteNpy(dir / "labels.npy", maps.labels, shape, /*sync=*/false);
  }
  WriteFile(truth / "labels.json", TruthLegendJson());
}

void WriteScene(const SynthScene& scene, const std::filesystem::path& out_dir,
                std::string_view command_line, const WriteOptions& write) {
  std::error_code error;
  for (const auto& dir : {out_dir, out_dir / "sfm", out_dir / "cameras"}) {
    std::filesystem::create_directories(dir, error);
    if (error) Fail("cannot create {}: {}", dir.string(), error.message());
  }
  WriteFile(out_dir / "map.geojson", MapGeoJson(scene));
  const ColmapText model = ColmapTextModel(scene);
  WriteFile(out_dir / "sfm" / "cameras.txt", model.cameras);
  WriteFile(out_dir / "sfm" / "images.txt", model.images);
  WriteFile(out_dir / "sfm" / "points3D.txt", model.points3d);
  WriteFile(out_dir / "gcp.csv", GcpCsv(scene));
  WriteFile(out_dir / "gcp_2d.csv", GcpCsv(scene, /*with_heights=*/false));
  WriteFile(out_dir / "ground_truth.json", GroundTruthJson(scene));
  for (const SynthCamera& camera : scene.cameras) {
    WriteFile(out_dir / "cameras" / CameraJsonFileName(camera), CameraJson(scene, camera));
  }
  if (write.gcp_click_sigma_m) {
    GcpOptions noisy = NoisyGcpOptions(*write.gcp_click_sigma_m, write.gcp_seed);
    WriteFile(out_dir / "gcp_noisy.csv", GcpCsv(scene, noisy));
    // The same clicks on a 2D map: the same x and y errors, no heights.
    noisy.with_heights = false;
    WriteFile(out_dir / "gcp_noisy_2d.csv", GcpCsv(scene, noisy));
  }
  if (!scene.test_cameras.empty()) {
    const std::filesystem::path truth = out_dir / "test_photos" / "ground_truth";
    std::filesystem::create_directories(truth, error);
    if (error) Fail("cannot create {}: {}", truth.string(), error.message());
    for (const SynthCamera& camera : scene.test_cameras) {
      WriteFile(truth / CameraJsonFileName(camera), CameraJson(scene, camera));
    }
  }
  if (write.truth_maps) WriteTruthMaps(scene, out_dir);
  WriteFile(out_dir / "README.md", ReadmeMarkdown(scene, command_line));
}

}  // namespace geolift::synth
