// geolift-synth: writes a synthetic campus (map, COLMAP model, ground truth) to a folder.
#include <fmt/format.h>

#include <charconv>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "core/error.h"
#include "tests/synth/synthetic_campus.h"
#include "tests/synth/synthetic_photo_db.h"
#include "tests/synth/synthetic_photos.h"
#include "tests/synth/synthetic_recognition.h"

namespace {

constexpr std::string_view kUsage =
    "usage: geolift-synth --out DIR [--seed N] [--epsg N] [--origin E,N] [--cameras N]\n"
    "                     [--buildings N] [--aerial-cameras N] [--photos] [--test-photos N]\n"
    "                     [--repeated-facades N [--row-annexes] [--row-across]] [--pedestrians K]\n"
    "\n"
    "Writes a synthetic campus with exact ground truth to DIR: map.geojson, sfm/{cameras,images,\n"
    "points3D}.txt (COLMAP text, SfM frame), gcp.csv, ground_truth.json, cameras/NAME.json and\n"
    "README.md.\n"
    "\n"
    "  --out DIR            output folder (created)\n"
    "  --seed N             random seed (default 1); the same seed gives the same files\n"
    "  --epsg N             CRS of the map coordinates (default 28992)\n"
    "  --origin E,N         map coordinates of the site's south-west corner (default "
    "90000,450000)\n"
    "  --cameras N          ground-level cameras (default 20)\n"
    "  --buildings N        buildings, at least 2 (default 12)\n"
    "  --aerial-cameras N   cameras high above the site, which also see roofs (default 0)\n"
    "\n"
    "Realism (issue 12; all off by default, so the default scene stays as it was):\n"
    "  --acceptance small|full  the acceptance scene of tests/acceptance_db_test.cc and\n"
    "                       bench/run_truth_campus.sh: seed 12, --osm, --no-height-share 1/3,\n"
    "                       --see-roof-edges, --facade-margin 0, --roof-edge-points 0.02, no\n"
    "                       roof points, three cameras per building, --gcp-noise 1 and\n"
    "                       --truth-maps; later flags override it\n"
    "  --osm                OpenStreetMap-style overlaps: each lawn covers its whole block, under\n"
    "                       the buildings, the pond and the plaza; footways cross the lawns. The\n"
    "                       true surface is the one of highest priority: building > water >\n"
    "                       pavement > plants > unknown\n"
    "  --no-height-share F  share of buildings written without height_m and levels (0..1); their\n"
    "                       heights are in ground_truth.json (\"buildings\")\n"
    "  --see-roof-edges     cameras tilted so the roof edge of the building they look at is seen\n"
    "  --facade-margin F    facade points between F and 1 - F of the height (default 0.02)\n"
    "  --roof-edge-points F share of facade points on the roof edge itself (default 0)\n"
    "  --points-per-building N, --ground-points N, --roof-point-fraction F\n"
    "  --site-size W,H      site size in metres (default 300,300)\n"
    "  --image-size W,H     image size in pixels (default 1024,768); --focal PX (default 880)\n"
    "  --gcp-noise M        also write gcp_noisy.csv (and gcp_noisy_2d.csv, the same clicks on a "
    "2D map):\n"
    "                       two foot corners per building, map_x, map_y\n"
    "                       and map_z each with its own Gaussian click error of sigma M metres\n"
    "  --gcp-noise-seed N   the seed of those errors (default 1)\n"
    "  --sparse-walk        a sparse, noisy SfM model of a walk like the one COLMAP makes of the\n"
    "                       walk's photos (issue 15): seed 15, a 200 m site, 6 buildings, 30\n"
    "                       cameras 4 m apart round one block, 120 ground points, depth errors of\n"
    "                       2% of the distance, 2% outliers; later flags override it\n"
    "  --sfm-depth-noise F  SfM points moved along their first camera's ray by N(0, F x distance)\n"
    "  --sfm-outliers F     share of the SfM points moved by up to 20 m along each axis\n"
    "  --truth-maps         also write truth/IMAGE/depth.npy (float32 z-depth in metres, NaN: no\n"
    "                       hit) and labels.npy (uint8) per camera, exact ray casts of the true\n"
    "                       scene, and truth/labels.json, in the formats of geolift context\n"
    "\n"
    "Photos (issue 15; off by default):\n"
    "  --photos             also write photos/: a COLMAP project built from the exact geometry, "
    "no\n"
    "                       SfM run: images/NAME.jpg (rendered database photos), database.db\n"
    "                       (COLMAP 3.8 schema: SIFT keypoints, RootSIFT descriptors, verified\n"
    "                       matches) and sparse/{cameras,images,points3D}.txt (SfM frame; 2D point "
    "i\n"
    "                       = keypoint i; tracks of keypoints whose exact 3D points coincide)\n"
    "  --test-photos N      N test cameras away from the database ones (> 3 m or > 20 deg): their\n"
    "                       photos in test_photos/images/ and exact poses (camera files) in\n"
    "                       test_photos/ground_truth/\n"
    "  --repeated-facades N a row of N identical buildings (footprint, height, facades), in\n"
    "                       addition to --buildings; every other test camera looks at one\n"
    "  --row-annexes        every second building of that row gets a one-storey annex on its\n"
    "                       front: the same design in different surroundings\n"
    "  --row-across         buildings across the street from that row, with a passage before\n"
    "                       each twin where every test camera stands: the spots where another\n"
    "                       twin makes the same photo fall inside the buildings across (out of\n"
    "                       the photo's view), so only the map can rule them out\n"
    "  --block-walk         the ground cameras walk along the sidewalk of the block with the\n"
    "                       most buildings, --camera-step apart, looking into it and 30 degrees\n"
    "                       ahead (overlapping views, as photos taken for SfM)\n"
    "  --camera-step M      metres between consecutive cameras of a walk (default 8)\n"
    "  --same-camera        one camera (intrinsics) for every database photo\n"
    "  --supersample N      rays per pixel side of the photos (default 2)\n"
    "\n"
    "Recognition (issue 16; off by default; needs --test-photos):\n"
    "  --pedestrians K      K pedestrian figures (1.5-1.9 m, random clothes; not in the map)\n"
    "                       placed in the view of each test camera on walkable ground (pavement\n"
    "                       or plants) and rendered into the test photos; writes recognition/:\n"
    "                       truth.json (exact boxes from the renderer's rays, occluded/truncated\n"
    "                       flags, ignored small ones), labels/NAME.{png,npy} (exact uint8 labels\n"
    "                       per pixel, pedestrians 0), detections.json (a simulated detector:\n"
    "                       jittered true boxes plus false ones on walls, in the sky, too large,\n"
    "                       too small and plausible on the ground, overlapping scores),\n"
    "                       detections_truth.json (what each box is), pedestrians.json, README.md\n"
    "  --pedestrian-distance MIN,MAX  metres from the camera (default 4,30)\n"
    "  --min-box-height PX  truth boxes lower than this are ignored, and no false box is lower\n"
    "                       (default 20)\n"
    "  --detector-seed N    the simulated detector's seed (default 1)\n"
    "  --detector-recall F  chance that a pedestrian is detected (default 0.9)\n"
    "  --distractors W,S,L,T,G  false boxes per photo: on walls, in the sky, too large, too "
    "small,\n"
    "                       plausible on the ground (default 8,3,3,4,3)\n"
    "  --score-logits T,F,SIGMA  scores are logistic(N(T or F, SIGMA)) for true and false boxes\n"
    "                       (default 0.3,-0.2,1)\n"
    "  --photo-jitter J     per test photo: exposure times exp(U(-J,J)), each channel times\n"
    "                       exp(U(-J/2,J/2)), noise of sigma 10 J grey levels (default 0; labels\n"
    "                       and boxes unchanged)\n";

template <typename T>
T ParseNumber(std::string_view flag, std::string_view text) {
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || text.empty()) {
    geolift::FailUsage("{}: '{}' is not a valid number", flag, text);
  }
  return value;
}

std::string Quoted(std::string_view arg) {
  if (!arg.empty() && arg.find_first_of(" \t'\"\\$") == std::string_view::npos) {
    return std::string(arg);
  }
  std::string out = "'";
  for (char c : arg) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

struct PhotoRequest {
  bool database = false;  // --photos
  geolift::synth::PhotoDatabaseOptions database_options;
  geolift::synth::RecognitionOptions recognition;  // on with --pedestrians K > 0
};

// The comma-separated numbers of a flag's value, exactly `count` of them.
template <typename T>
std::vector<T> ParseList(std::string_view flag, std::string_view text, size_t count) {
  std::vector<T> values;
  size_t start = 0;
  while (true) {
    const size_t comma = text.find(',', start);
    values.push_back(ParseNumber<T>(flag, text.substr(start, comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  if (values.size() != count)
    geolift::FailUsage("{} wants {} comma-separated numbers, got '{}'", flag, count, text);
  return values;
}

// Issue 16's flags (pedestrians, truth boxes, the simulated detector); false for any other flag.
template <typename NextValue>
bool ParseRecognitionFlag(std::string_view flag, NextValue& next_value, PhotoRequest& photos) {
  geolift::synth::RecognitionOptions& r = photos.recognition;
  if (flag == "--pedestrians") {
    r.pedestrians.per_test_camera = ParseNumber<int>(flag, next_value());
  } else if (flag == "--pedestrian-distance") {
    const auto v = ParseList<double>(flag, next_value(), 2);
    r.pedestrians.min_distance_m = v[0];
    r.pedestrians.max_distance_m = v[1];
  } else if (flag == "--min-box-height") {
    r.truth.min_box_height_px = r.detector.min_box_height_px =
        ParseNumber<double>(flag, next_value());
  } else if (flag == "--detector-seed") {
    r.detector.seed = ParseNumber<uint64_t>(flag, next_value());
  } else if (flag == "--detector-recall") {
    r.detector.recall = ParseNumber<double>(flag, next_value());
  } else if (flag == "--distractors") {
    const auto v = ParseList<int>(flag, next_value(), 5);
    r.detector.wall = v[0];
    r.detector.sky = v[1];
    r.detector.too_large = v[2];
    r.detector.too_small = v[3];
    r.detector.ground = v[4];
  } else if (flag == "--photo-jitter") {
    r.photo_jitter = ParseNumber<double>(flag, next_value());
  } else if (flag == "--score-logits") {
    const auto v = ParseList<double>(flag, next_value(), 3);
    r.detector.true_logit_mean = v[0];
    r.detector.false_logit_mean = v[1];
    r.detector.logit_sigma = v[2];
  } else {
    return false;
  }
  return true;
}

// Issue 15's flags (photos, test cameras, repeated facades, walks); false for any other flag.
template <typename NextValue>
bool ParsePhotoFlag(std::string_view flag, NextValue& next_value,
                    geolift::synth::SynthOptions& options, PhotoRequest& photos) {
  if (flag == "--photos") {
    photos.database = true;
  } else if (flag == "--test-photos") {
    options.test_cameras = ParseNumber<int>(flag, next_value());
  } else if (flag == "--camera-step") {
    options.camera_step_m = ParseNumber<double>(flag, next_value());
  } else if (flag == "--same-camera") {
    options.same_camera = true;
  } else if (flag == "--block-walk") {
    options.block_walk = true;
  } else if (flag == "--repeated-facades") {
    options.repeated_facades = ParseNumber<int>(flag, next_value());
  } else if (flag == "--row-annexes") {
    options.row_annexes = true;
  } else if (flag == "--row-across") {
    options.row_across = true;
  } else if (flag == "--supersample") {
    photos.database_options.photo.supersample = ParseNumber<int>(flag, next_value());
  } else {
    return false;
  }
  return true;
}

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// photos/ (the database from the exact geometry) and test_photos/images/, as asked.
void WritePhotos(const geolift::synth::SynthScene& scene, const std::filesystem::path& out_dir,
                 const PhotoRequest& request) {
  if (!request.database && scene.test_cameras.empty()) return;
  const geolift::synth::PhotoScene photo_scene(scene);
  if (request.database) {
    const auto start = std::chrono::steady_clock::now();
    const geolift::synth::PhotoDatabase database =
        geolift::synth::BuildPhotoDatabase(photo_scene, request.database_options);
    geolift::synth::WritePhotoDatabase(database, out_dir / "photos",
                                       request.database_options.tracks.min_pair_matches);
    size_t keypoints = 0, observations = 0;
    for (const auto& image : database.images) keypoints += image.features.Size();
    for (const auto& point : database.model.points) observations += point.observations.size();
    fmt::print("wrote {}: {} photos, {} SIFT keypoints, {} tracks ({} observations) in {:.1f} s\n",
               (out_dir / "photos").string(), database.images.size(), keypoints,
               database.model.points.size(), observations, SecondsSince(start));
  }
  if (request.recognition.pedestrians.per_test_camera > 0) {
    const auto start = std::chrono::steady_clock::now();
    geolift::synth::RecognitionOptions recognition = request.recognition;
    recognition.photo = request.database_options.photo;
    recognition.jpeg_quality = request.database_options.jpeg_quality;
    recognition.pedestrians.seed = scene.options.seed;
    const geolift::synth::RecognitionStats stats =
        geolift::synth::WriteRecognitionData(scene, out_dir, recognition);
    fmt::print(
        "wrote {}: {} test photos with {} pedestrians ({} truth boxes, {} ignored), {} simulated "
        "detections ({} true) in {:.1f} s\n",
        (out_dir / "recognition").string(), scene.test_cameras.size(), stats.pedestrians,
        stats.boxes, stats.ignored, stats.detections, stats.true_detections, SecondsSince(start));
  } else if (!scene.test_cameras.empty()) {
    const auto start = std::chrono::steady_clock::now();
    geolift::synth::WriteTestPhotos(photo_scene, out_dir / "test_photos" / "images",
                                    request.database_options.photo,
                                    request.database_options.jpeg_quality);
    fmt::print("wrote {}: {} test photos in {:.1f} s\n", (out_dir / "test_photos").string(),
               scene.test_cameras.size(), SecondsSince(start));
  }
}

int Run(int argc, char** argv) {
  geolift::synth::SynthOptions options;
  geolift::synth::WriteOptions write;
  PhotoRequest photos;
  std::optional<std::string> out_dir;
  std::string command_line = "geolift-synth";
  for (int i = 1; i < argc; ++i) command_line += " " + Quoted(argv[i]);

  for (int i = 1; i < argc; ++i) {
    std::string_view arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::fputs(kUsage.data(), stdout);
      return 0;
    }
    std::string_view flag = arg, value;
    bool has_value = false;
    if (const size_t eq = arg.find('='); arg.starts_with("--") && eq != std::string_view::npos) {
      flag = arg.substr(0, eq);
      value = arg.substr(eq + 1);
      has_value = true;
    }
    auto next_value = [&]() -> std::string_view {
      if (has_value) return value;
      if (i + 1 >= argc) geolift::FailUsage("{} needs a value", flag);
      return argv[++i];
    };
    if (flag == "--out") {
      out_dir = std::string(next_value());
      if (out_dir->empty()) geolift::FailUsage("--out needs a folder");
    } else if (flag == "--seed") {
      options.seed = ParseNumber<uint64_t>(flag, next_value());
    } else if (flag == "--epsg") {
      options.epsg = ParseNumber<int>(flag, next_value());
    } else if (flag == "--origin") {
      const std::string_view text = next_value();
      const size_t comma = text.find(',');
      if (comma == std::string_view::npos) geolift::FailUsage("--origin wants E,N, got '{}'", text);
      options.site_origin_m.x() = ParseNumber<double>(flag, text.substr(0, comma));
      options.site_origin_m.y() = ParseNumber<double>(flag, text.substr(comma + 1));
    } else if (flag == "--cameras") {
      options.cameras = ParseNumber<int>(flag, next_value());
    } else if (flag == "--buildings") {
      options.buildings = ParseNumber<int>(flag, next_value());
    } else if (flag == "--aerial-cameras") {
      options.aerial_cameras = ParseNumber<int>(flag, next_value());
    } else if (flag == "--acceptance") {
      const std::string_view size = next_value();
      if (size != "small" && size != "full") {
        geolift::FailUsage("--acceptance wants small or full, got '{}'", size);
      }
      options = geolift::synth::AcceptanceOptions(size == "small");
      write.gcp_click_sigma_m = 1.0;
      write.truth_maps = true;
    } else if (flag == "--sparse-walk") {
      options = geolift::synth::SparseWalkOptions();
    } else if (flag == "--sfm-depth-noise") {
      options.sfm_depth_noise_fraction = ParseNumber<double>(flag, next_value());
    } else if (flag == "--sfm-outliers") {
      options.sfm_outlier_fraction = ParseNumber<double>(flag, next_value());
    } else if (flag == "--osm") {
      options.osm_overlaps = true;
    } else if (flag == "--no-height-share") {
      options.no_height_share = ParseNumber<double>(flag, next_value());
    } else if (flag == "--see-roof-edges") {
      options.see_roof_edges = true;
    } else if (flag == "--facade-margin") {
      options.facade_margin_fraction = ParseNumber<double>(flag, next_value());
    } else if (flag == "--roof-edge-points") {
      options.roof_edge_point_fraction = ParseNumber<double>(flag, next_value());
    } else if (flag == "--points-per-building") {
      options.points_per_building = ParseNumber<int>(flag, next_value());
    } else if (flag == "--ground-points") {
      options.ground_points = ParseNumber<int>(flag, next_value());
    } else if (flag == "--roof-point-fraction") {
      options.roof_point_fraction = ParseNumber<double>(flag, next_value());
    } else if (flag == "--site-size" || flag == "--image-size") {
      const std::string_view text = next_value();
      const size_t comma = text.find(',');
      if (comma == std::string_view::npos) geolift::FailUsage("{} wants W,H, got '{}'", flag, text);
      if (flag == "--site-size") {
        options.site_size_m.x() = ParseNumber<double>(flag, text.substr(0, comma));
        options.site_size_m.y() = ParseNumber<double>(flag, text.substr(comma + 1));
      } else {
        options.image_width_px = ParseNumber<int>(flag, text.substr(0, comma));
        options.image_height_px = ParseNumber<int>(flag, text.substr(comma + 1));
      }
    } else if (flag == "--focal") {
      options.focal_length_px = ParseNumber<double>(flag, next_value());
    } else if (flag == "--gcp-noise") {
      write.gcp_click_sigma_m = ParseNumber<double>(flag, next_value());
      if (!(*write.gcp_click_sigma_m >= 0.0)) geolift::FailUsage("--gcp-noise must be >= 0");
    } else if (flag == "--gcp-noise-seed") {
      write.gcp_seed = ParseNumber<uint64_t>(flag, next_value());
    } else if (flag == "--truth-maps") {
      write.truth_maps = true;
    } else if (!ParsePhotoFlag(flag, next_value, options, photos) &&
               !ParseRecognitionFlag(flag, next_value, photos)) {
      geolift::FailUsage("unknown argument '{}'\n\n{}", arg, kUsage);
    }
  }
  if (!out_dir) geolift::FailUsage("--out DIR is required\n\n{}", kUsage);
  try {
    options.Check();
    photos.database_options.Check();
    photos.recognition.Check();
    if (photos.recognition.pedestrians.per_test_camera > 0 && options.test_cameras == 0)
      geolift::FailUsage("--pedestrians needs test photos (--test-photos N)");
  } catch (const geolift::Error& error) {
    throw geolift::UsageError(error.what());
  }

  const geolift::synth::SynthScene scene = geolift::synth::GenerateSyntheticCampus(options);
  geolift::synth::WriteScene(scene, *out_dir, command_line, write);
  const geolift::synth::SceneStats stats = geolift::synth::ComputeStats(scene);
  fmt::print("wrote {}: {} polygons ({} buildings), {} cameras, {} points, {} observations\n",
             *out_dir, stats.polygons, stats.buildings, stats.cameras, stats.points,
             stats.observations);
  WritePhotos(scene, *out_dir, photos);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const geolift::UsageError& error) {
    fmt::print(stderr, "geolift-synth: {}\n", error.what());
    return 2;
  } catch (const geolift::Error& error) {
    fmt::print(stderr, "geolift-synth: {}\n", error.what());
    return 1;
  } catch (const std::exception& error) {
    fmt::print(stderr, "geolift-synth: unexpected error: {}\n", error.what());
    return 1;
  }
}
