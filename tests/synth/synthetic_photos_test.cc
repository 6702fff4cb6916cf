// Issue 15's acceptance data: rendered photos of the synthetic campus, SIFT on them, the database
// from the exact geometry, test cameras and the scene of repeated facades. Images are small (320 x
// 240) so that every test runs in a few seconds.
#include "tests/synth/synthetic_photos.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/camera_file.h"
#include "core/error.h"
#include "core/input_file.h"
#include "core/process.h"
#include "ingest/sfm/reconstruction.h"
#include "tests/support/pg_test.h"
#include "tests/synth/colmap_database.h"
#include "tests/synth/synthetic_campus.h"
#include "tests/synth/synthetic_photo_db.h"
#include "tests/synth/synthetic_textures.h"

namespace geolift::synth {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

using ScratchDir = geolift::testing::TempDir;

// A small campus: four buildings (plus a row of repeated ones when asked), twelve cameras of 320 x
// 240 pixels, four test cameras.
SynthOptions SmallOptions(int repeated_facades = 0) {
  SynthOptions o;
  o.seed = 15;
  o.site_size_m = {200.0, 200.0};
  o.buildings = 4;
  o.repeated_facades = repeated_facades;
  o.cameras = 3 * (o.buildings + repeated_facades);
  o.points_per_building = 400;
  o.ground_points = 400;
  o.image_width_px = 320;
  o.image_height_px = 240;
  o.focal_length_px = 275.0;
  o.test_cameras = 4;
  return o;
}

// The photo as SIFT sees it in the database: JPEG-encoded and decoded, grey.
SiftFeatures FeaturesOf(const Photo& photo) {
  const cv::Mat decoded = cv::imdecode(EncodeJpeg(photo.image, 95), cv::IMREAD_GRAYSCALE);
  return DetectSift(decoded);
}

// The patch seen at a pixel's centre when the rays within `radius_px` pixels all see it; -1 else.
int InteriorPatch(const Photo& photo, const Vector2d& pixel, int radius_px) {
  const int ss = photo.supersample;
  const int su = static_cast<int>(std::floor(pixel.x() * ss));
  const int sv = static_cast<int>(std::floor(pixel.y() * ss));
  const int r = radius_px * ss;
  if (su - r < 0 || sv - r < 0 || su + r >= photo.SampleWidth() || sv + r >= photo.SampleHeight())
    return -1;
  const int patch = photo.patch_ids[static_cast<size_t>(sv) * photo.SampleWidth() + su];
  for (int v = sv - r; v <= sv + r; ++v) {
    for (int u = su - r; u <= su + r; ++u) {
      if (photo.patch_ids[static_cast<size_t>(v) * photo.SampleWidth() + u] != patch) return -1;
    }
  }
  return patch;
}

double DepthIn(const SynthCamera& camera, const Vector3d& x_map) {
  return camera.cam_from_map.Apply(x_map).z();
}

// Two database cameras of one walk (a few metres apart, looking at the same building).
std::pair<int, int> WalkPair(const SynthScene& scene) {
  EXPECT_GE(scene.cameras.size(), 2u);
  return {0, 1};
}

TEST(SynthPhotoOptionsTest, ChecksRejectNonsense) {
  EXPECT_NO_THROW(PhotoDatabaseOptions{}.Check());
  PhotoDatabaseOptions o;
  o.photo.supersample = 0;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.sift.contrast_threshold = 0.0;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.tracks.min_track_length = 1;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.jpeg_quality = 101;
  EXPECT_THROW(o.Check(), Error);
  SynthOptions s = SmallOptions();
  s.repeated_facades = 1;
  EXPECT_THAT([&] { s.Check(); },
              ::testing::ThrowsMessage<Error>(::testing::HasSubstr("repeated")));
  s = SmallOptions();
  s.min_test_angle_deg = -1.0;
  EXPECT_THROW(s.Check(), Error);
}

TEST(SynthPhotoTest, RendersTheCameraSizeWithSkyAboveAndSurfacesBelow) {
  const SynthScene scene = GenerateSyntheticCampus(SmallOptions());
  const PhotoScene photos(scene);
  const SynthCamera& camera = scene.cameras[0];
  const Photo photo = photos.Render(camera);
  ASSERT_EQ(photo.image.cols, 320);
  ASSERT_EQ(photo.image.rows, 240);
  ASSERT_EQ(photo.image.type(), CV_8UC3);
  ASSERT_EQ(photo.patch_ids.size(), 640u * 480u);
  // Every ray's patch is what the exact (analytic) caster sees there: the same depth.
  int compared = 0, agree = 0;
  for (int v = 1; v < photo.SampleHeight(); v += 7) {
    for (int u = 1; u < photo.SampleWidth(); u += 7) {
      const Vector2d pixel((u + 0.5) / 2, (v + 0.5) / 2);
      const int patch = photo.patch_ids[static_cast<size_t>(v) * photo.SampleWidth() + u];
      const TruthHit truth = TruthAtPixel(scene, camera, pixel);
      if (patch < 0) {
        EXPECT_FALSE(truth.depth_m.has_value()) << pixel.transpose();
        continue;
      }
      ASSERT_TRUE(truth.depth_m.has_value()) << pixel.transpose();
      const auto x = photos.IntersectPatch(camera, pixel, patch);
      ASSERT_TRUE(x.has_value());
      ++compared;
      agree += std::abs(DepthIn(camera, *x + photos.origin_map()) - *truth.depth_m) < 1e-6;
    }
  }
  EXPECT_GT(compared, 2000);
  EXPECT_GE(agree, compared - 5);  // rays exactly along an edge may go either way
  // The top row looks at the sky (blue above the horizon), the bottom row at the ground.
  const cv::Vec3b top = photo.image.at<cv::Vec3b>(0, 160);
  EXPECT_GT(top[0], top[2]) << "sky is blue";
  EXPECT_GE(photo.patch_ids[static_cast<size_t>(479) * 640 + 320], 0);
}

TEST(SynthPhotoTest, TexturesAreWorldAnchored) {
  const SynthScene scene = GenerateSyntheticCampus(SmallOptions());
  const PhotoScene photos(scene);
  const auto [ia, ib] = WalkPair(scene);
  const SynthCamera &a = scene.cameras[ia], &b = scene.cameras[ib];
  PhotoOptions grey;
  grey.colour = false;
  const Photo pa = photos.Render(a, grey), pb = photos.Render(b, grey);
  // Band-passed (a difference of Gaussians, the scales SIFT looks at), so that the comparison is
  // about texture detail rather than the large shading that half a metre does not change.
  auto band = [](const cv::Mat& image) {
    cv::Mat f, fine, coarse;
    image.convertTo(f, CV_32F);
    cv::GaussianBlur(f, fine, cv::Size(0, 0), 1.0);
    cv::GaussianBlur(f, coarse, cv::Size(0, 0), 3.0);
    return cv::Mat(fine - coarse);
  };
  const cv::Mat blur_a = band(pa.image), blur_b = band(pb.image);
  // Pixels of a whose surface point b sees on the same patch, at a similar distance: the shade of
  // the point in both, and (the control) the shade b has half a metre away on the surface.
  struct Shades {
    std::vector<double> a, b;
  };
  auto compare = [&](double shift_m) {
    Shades shades;
    for (int v = 4; v < 236; v += 2) {
      for (int u = 4; u < 316; u += 2) {
        const Vector2d pixel(u + 0.5, v + 0.5);
        const int patch = InteriorPatch(pa, pixel, 2);
        if (patch < 0) continue;
        const auto x = photos.IntersectPatch(a, pixel, patch);
        const SurfacePatch& surface = photos.patches()[patch];
        // The control moves the point diagonally on its surface (lines of windows or tiles stay
        // correlated when moved along themselves).
        const bool wall = surface.kind == PatchKind::kWall || surface.kind == PatchKind::kPlinth;
        const Vector3d along =
            wall ? Vector3d(surface.edge_direction.x(), surface.edge_direction.y(), 0)
                 : Vector3d::UnitX();
        const Vector3d across = wall ? Vector3d::UnitZ() : Vector3d::UnitY();
        const Vector3d x_map = *x + photos.origin_map() + shift_m * (0.8 * along + 0.6 * across);
        const auto q = b.intrinsics.Project(b.cam_from_map.Apply(x_map));
        if (!q || InteriorPatch(pb, *q, 2) != patch) continue;
        const double ratio = DepthIn(a, x_map) / DepthIn(b, x_map);
        if (ratio < 0.8 || ratio > 1.25) continue;
        cv::Mat sample;
        cv::getRectSubPix(
            blur_b, cv::Size(1, 1),
            cv::Point2f(static_cast<float>(q->x() - 0.5), static_cast<float>(q->y() - 0.5)),
            sample);
        shades.a.push_back(blur_a.at<float>(v, u));
        shades.b.push_back(sample.at<float>(0, 0));
      }
    }
    return shades;
  };
  auto correlation = [](const Shades& s) {
    const double n = static_cast<double>(s.a.size());
    double ma = 0, mb = 0, sab = 0, saa = 0, sbb = 0;
    for (size_t i = 0; i < s.a.size(); ++i) ma += s.a[i] / n, mb += s.b[i] / n;
    for (size_t i = 0; i < s.a.size(); ++i) {
      sab += (s.a[i] - ma) * (s.b[i] - mb);
      saa += (s.a[i] - ma) * (s.a[i] - ma);
      sbb += (s.b[i] - mb) * (s.b[i] - mb);
    }
    return sab / std::sqrt(saa * sbb);
  };
  auto percentile = [](const Shades& s, double q) {
    std::vector<double> d;
    for (size_t i = 0; i < s.a.size(); ++i) d.push_back(std::abs(s.a[i] - s.b[i]));
    std::sort(d.begin(), d.end());
    return d[static_cast<size_t>(q * (d.size() - 1))];
  };
  const Shades same = compare(0.0), shifted = compare(0.5);
  ASSERT_GT(same.a.size(), 500u);
  ASSERT_GT(shifted.a.size(), 500u);
  std::printf(
      "world-anchored: %zu pixels, |difference| median %.1f, 90%% %.1f, correlation %.3f; "
      "half a metre off: median %.1f, correlation %.3f\n",
      same.a.size(), percentile(same, 0.5), percentile(same, 0.9), correlation(same),
      percentile(shifted, 0.5), correlation(shifted));
  EXPECT_LE(percentile(same, 0.5), 1.0);
  EXPECT_LE(percentile(same, 0.9), 3.0);
  EXPECT_GE(correlation(same), 0.9);
  EXPECT_LE(correlation(shifted), 0.3);
}

TEST(SynthPhotoTest, TextureHashesAndNoiseAreDeterministicAndSpread) {
  EXPECT_EQ(TextureHash(12, -7, 3), TextureHash(12, -7, 3));
  EXPECT_NE(TextureHash(12, -7, 3), TextureHash(-7, 12, 3));
  EXPECT_NE(TextureHash(12, -7, 3), TextureHash(12, -7, 4));
  double lo = 1, hi = 0, sum = 0;
  for (int i = 0; i < 1000; ++i) {
    const double n = ValueNoise(i * 0.37, i * 0.11, 9);
    lo = std::min(lo, n), hi = std::max(hi, n), sum += n;
  }
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(hi, 1.0);
  EXPECT_NEAR(sum / 1000, 0.5, 0.1);
  // Detail far below the footprint fades to nothing.
  EXPECT_EQ(FractalNoise(3.3, 4.4, 1, 0.1, 3, 10.0), 0.0);
  EXPECT_NE(FractalNoise(3.3, 4.4, 1, 0.1, 3, 0.001), 0.0);
}

TEST(SynthPhotoTest, SiftMatchesBetweenTwoViewsAgreeInTheExactGeometry) {
  const SynthScene scene = GenerateSyntheticCampus(SmallOptions());
  const PhotoScene photos(scene);
  const auto [ia, ib] = WalkPair(scene);
  const Photo pa = photos.Render(scene.cameras[ia]), pb = photos.Render(scene.cameras[ib]);
  const SiftFeatures fa = FeaturesOf(pa), fb = FeaturesOf(pb);
  const auto ta = KeypointTruths(photos, scene.cameras[ia], pa, fa);
  const auto tb = KeypointTruths(photos, scene.cameras[ib], pb, fb);
  const auto matches = MatchSift(fa, fb);
  int both_valid = 0, inliers = 0;
  for (const auto& [i, j] : matches) {
    if (!ta[i].valid || !tb[j].valid) continue;
    ++both_valid;
    inliers += (ta[i].xyz_map - tb[j].xyz_map).norm() < 0.1;
  }
  std::printf("SIFT: %zu and %zu keypoints, %zu matches, %d on surfaces in both, %d agree in 3D\n",
              fa.Size(), fb.Size(), matches.size(), both_valid, inliers);
  EXPECT_GE(inliers, 40);
  EXPECT_GE(inliers, 0.7 * both_valid);
}

// ---- database.db, read with SQLite's own API.

struct SqliteCloser {
  void operator()(sqlite3* db) const { sqlite3_close(db); }
};
struct StatementCloser {
  void operator()(sqlite3_stmt* s) const { sqlite3_finalize(s); }
};
using Statement = std::unique_ptr<sqlite3_stmt, StatementCloser>;

Statement Prepare(sqlite3* db, const std::string& sql) {
  sqlite3_stmt* raw = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &raw, nullptr), SQLITE_OK) << sql;
  return Statement(raw);
}

std::vector<std::string> Columns(sqlite3* db, const std::string& table) {
  std::vector<std::string> names;
  Statement s = Prepare(db, "PRAGMA table_info(" + table + ")");
  while (sqlite3_step(s.get()) == SQLITE_ROW)
    names.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(s.get(), 1)));
  return names;
}

// The database of the small scene, written to a scratch folder.
class SynthPhotoDatabaseTest : public ::testing::Test {
 protected:
  SynthPhotoDatabaseTest()
      : scene(GenerateSyntheticCampus(SmallOptions())),
        photos(scene),
        database(BuildPhotoDatabase(photos)) {
    WritePhotoDatabase(database, dir.path());
  }
  std::unique_ptr<sqlite3, SqliteCloser> OpenDb() const {
    sqlite3* raw = nullptr;
    const int rc =
        sqlite3_open_v2((dir.path() / "database.db").c_str(), &raw, SQLITE_OPEN_READONLY, nullptr);
    std::unique_ptr<sqlite3, SqliteCloser> db(raw);
    EXPECT_EQ(rc, SQLITE_OK);
    return db;
  }
  const SynthScene scene;
  const PhotoScene photos;
  const PhotoDatabase database;
  ScratchDir dir;
};

TEST_F(SynthPhotoDatabaseTest, TracksReprojectWithinAPixelAndLieOnTheTrueSurface) {
  // Read back as `geolift ingest sfm` reads it.
  const ingest::Reconstruction model =
      ingest::ReadReconstruction(dir.path() / "sparse", ingest::SfmFormat::kColmap);
  ASSERT_EQ(model.images.size(), scene.cameras.size());
  std::map<int64_t, Vector3d> points;
  std::vector<ingest::SfmPoint> rows;
  while (model.points->Read(rows, 100000) > 0) {
  }
  for (const auto& p : rows) points[p.point_id] = p.xyz;
  ASSERT_GT(points.size(), 300u);
  std::map<int64_t, const ingest::SfmImage*> images;
  for (const auto& image : model.images) images[image.image_id] = &image;
  std::map<int64_t, Camera> cameras;
  for (const auto& c : model.cameras) {
    Camera camera;
    camera.model = *CameraModelFromName(c.model);
    camera.width = *c.width;
    camera.height = *c.height;
    camera.params = c.params;
    cameras[c.camera_id] = camera;
  }
  double worst_px = 0.0, worst_depth_m = 0.0;
  for (const ingest::SfmObservation& o : model.observations) {
    const ingest::SfmImage& image = *images.at(o.image_id);
    const Vector3d x_cam =
        image.cam_from_world_rotation * points.at(o.point_id) + image.cam_from_world_translation;
    const Vector2d pixel = cameras.at(image.camera_id).ImgFromCam(x_cam);
    worst_px = std::max(worst_px, (pixel - Vector2d(o.x_px, o.y_px)).norm());
    // The track's point, in the map frame, is where the analytic caster's ray through the keypoint
    // meets the true scene.
    const SynthCamera& camera = scene.cameras[o.image_id - 1];
    const Vector3d x_map = scene.map_from_sfm.Apply(points.at(o.point_id));
    const TruthHit truth = TruthAtPixel(scene, camera, Vector2d(o.x_px, o.y_px));
    ASSERT_TRUE(truth.depth_m.has_value());
    worst_depth_m = std::max(worst_depth_m, std::abs(DepthIn(camera, x_map) - *truth.depth_m));
  }
  std::printf("%zu tracks, %zu observations; worst reprojection %.3f px, worst depth %.4f m\n",
              points.size(), model.observations.size(), worst_px, worst_depth_m);
  EXPECT_LE(worst_px, 1.0);
  EXPECT_LE(worst_depth_m, 0.1);
  // Every track's keypoints are from different images and at least two.
  for (const SynthPoint& point : database.model.points) {
    std::set<int> seen;
    for (const Observation& o : point.observations) EXPECT_TRUE(seen.insert(o.camera_index).second);
    EXPECT_GE(point.observations.size(), 2u);
  }
}

// Per image name, the POINT3D_IDs of its POINTS2D in images.txt, and their pixels.
struct TextImage {
  int64_t image_id = 0;
  std::vector<Vector2d> pixels;
  std::vector<int64_t> point3d_ids;
};
std::map<int64_t, TextImage> ReadImagesTxt(const std::filesystem::path& path) {
  std::map<int64_t, TextImage> images;
  std::istringstream in(ReadTextFile(path));
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream header(line);
    TextImage image;
    header >> image.image_id;
    std::string points;
    std::getline(in, points);
    std::istringstream p(points);
    double x, y;
    int64_t id;
    while (p >> x >> y >> id) {
      image.pixels.emplace_back(x, y);
      image.point3d_ids.push_back(id);
    }
    images[image.image_id] = image;
  }
  return images;
}

using Descriptors = std::map<int64_t, std::vector<std::array<uint8_t, 128>>>;

// Every image's keypoints and descriptors rows, checked against images.txt (keypoint i is 2D
// point i; descriptors have as many rows of 128 bytes); the descriptors by image id.
Descriptors CheckedRows(sqlite3* db, const std::map<int64_t, TextImage>& text) {
  Statement k = Prepare(db,
                        "SELECT i.image_id, k.rows, k.cols, k.data, d.rows, d.cols, d.data "
                        "FROM images i JOIN keypoints k USING (image_id) JOIN descriptors d "
                        "USING (image_id) ORDER BY i.image_id");
  Descriptors descriptors;
  while (sqlite3_step(k.get()) == SQLITE_ROW) {
    const int64_t id = sqlite3_column_int64(k.get(), 0);
    const TextImage& t = text.at(id);
    const int64_t rows = sqlite3_column_int64(k.get(), 1);
    EXPECT_EQ(rows, static_cast<int64_t>(t.pixels.size()));
    EXPECT_EQ(sqlite3_column_int64(k.get(), 2), 6);
    EXPECT_EQ(sqlite3_column_int64(k.get(), 4), rows);
    EXPECT_EQ(sqlite3_column_int64(k.get(), 5), 128);
    if (sqlite3_column_bytes(k.get(), 3) != rows * 6 * 4 ||
        sqlite3_column_bytes(k.get(), 6) != rows * 128 ||
        rows != static_cast<int64_t>(t.pixels.size())) {
      ADD_FAILURE() << "image " << id << ": blobs of the wrong size";
      continue;
    }
    const auto* xy = static_cast<const float*>(sqlite3_column_blob(k.get(), 3));
    const auto* bytes = static_cast<const uint8_t*>(sqlite3_column_blob(k.get(), 6));
    for (int64_t r = 0; r < rows; ++r) {
      EXPECT_EQ(xy[6 * r], t.pixels[r].x());
      EXPECT_EQ(xy[6 * r + 1], t.pixels[r].y());
      std::array<uint8_t, 128> d{};
      std::copy(bytes + 128 * r, bytes + 128 * (r + 1), d.begin());
      descriptors[id].push_back(d);
    }
  }
  return descriptors;
}

double Distance(const std::array<uint8_t, 128>& a, const std::array<uint8_t, 128>& b) {
  double sum = 0;
  for (int i = 0; i < 128; ++i) sum += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(sum);
}

TEST_F(SynthPhotoDatabaseTest, DatabaseDbHasColmapsSchemaAndOneRowPerTwoDPoint) {
  const auto text = ReadImagesTxt(dir.path() / "sparse" / "images.txt");
  ASSERT_EQ(text.size(), scene.cameras.size());
  const auto db = OpenDb();
  // COLMAP 3.8's tables and columns, in its order.
  using ::testing::ElementsAre;
  EXPECT_THAT(Columns(db.get(), "cameras"),
              ElementsAre("camera_id", "model", "width", "height", "params", "prior_focal_length"));
  EXPECT_THAT(Columns(db.get(), "images"),
              ElementsAre("image_id", "name", "camera_id", "prior_qw", "prior_qx", "prior_qy",
                          "prior_qz", "prior_tx", "prior_ty", "prior_tz"));
  for (const char* table : {"keypoints", "descriptors"})
    EXPECT_THAT(Columns(db.get(), table), ElementsAre("image_id", "rows", "cols", "data"));
  EXPECT_THAT(Columns(db.get(), "matches"), ElementsAre("pair_id", "rows", "cols", "data"));
  EXPECT_THAT(
      Columns(db.get(), "two_view_geometries"),
      ElementsAre("pair_id", "rows", "cols", "data", "config", "F", "E", "H", "qvec", "tvec"));
  EXPECT_EQ(CheckedRows(db.get(), text).size(), scene.cameras.size());
}

TEST_F(SynthPhotoDatabaseTest, DatabaseDbMatchesJoinOneTrackAndHoldTheEssentialMatrix) {
  const auto text = ReadImagesTxt(dir.path() / "sparse" / "images.txt");
  const auto db = OpenDb();
  const Descriptors descriptors = CheckedRows(db.get(), text);
  Statement m = Prepare(db.get(),
                        "SELECT m.pair_id, m.rows, m.data, g.rows, g.config, g.E FROM matches m "
                        "JOIN two_view_geometries g USING (pair_id)");
  int pairs = 0;
  double worst_epipolar = 0.0, track_distance = 0.0, other_distance = 0.0;
  int64_t counted = 0;
  while (sqlite3_step(m.get()) == SQLITE_ROW) {
    ++pairs;
    const int64_t pair_id = sqlite3_column_int64(m.get(), 0);
    const int64_t id1 = pair_id / 2147483647, id2 = pair_id % 2147483647;
    ASSERT_LT(id1, id2);
    EXPECT_EQ(ColmapPairId(id2, id1), pair_id);
    const int64_t rows = sqlite3_column_int64(m.get(), 1);
    EXPECT_EQ(sqlite3_column_int64(m.get(), 3), rows);
    EXPECT_EQ(sqlite3_column_int(m.get(), 4), kColmapCalibrated);
    const auto* data = static_cast<const uint32_t*>(sqlite3_column_blob(m.get(), 2));
    const Eigen::Matrix3d essential =
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(
            static_cast<const double*>(sqlite3_column_blob(m.get(), 5)));
    const Camera c1 = ToCamera(scene.cameras[id1 - 1].intrinsics);
    const Camera c2 = ToCamera(scene.cameras[id2 - 1].intrinsics);
    const TextImage &t1 = text.at(id1), &t2 = text.at(id2);
    for (int64_t r = 0; r < rows; ++r) {
      const uint32_t i = data[2 * r], j = data[2 * r + 1];
      ASSERT_LT(i, t1.point3d_ids.size());
      ASSERT_LT(j, t2.point3d_ids.size());
      EXPECT_NE(t1.point3d_ids[i], -1);
      EXPECT_EQ(t1.point3d_ids[i], t2.point3d_ids[j]);
      const Vector2d x1 = c1.CamFromImg(t1.pixels[i]), x2 = c2.CamFromImg(t2.pixels[j]);
      const double residual =
          Vector3d(x2.x(), x2.y(), 1).dot(essential * Vector3d(x1.x(), x1.y(), 1));
      worst_epipolar = std::max(worst_epipolar, std::abs(residual) * c2.FocalX());
      // Descriptors of one track are alike; of a keypoint and another one of the pair's second
      // image, less so.
      const auto& second = descriptors.at(id2);
      track_distance += Distance(descriptors.at(id1)[i], second[j]);
      other_distance += Distance(descriptors.at(id1)[i], second[(j + 1) % second.size()]);
      ++counted;
    }
  }
  EXPECT_GT(pairs, 3);
  ASSERT_GT(counted, 0);
  std::printf(
      "%d pairs, %lld matches: epipolar residual <= %.3f px; descriptor distance %.0f "
      "within tracks, %.0f to others\n",
      pairs, static_cast<long long>(counted), worst_epipolar, track_distance / counted,
      other_distance / counted);
  EXPECT_LE(worst_epipolar, 2.0);
  EXPECT_LT(track_distance, 0.6 * other_distance);
  EXPECT_EQ(database.Matches(15).size(), static_cast<size_t>(pairs));
}

TEST(SynthTestCamerasTest, AreAwayFromTheDatabaseOnPavementWithTheirPosesInCameraFiles) {
  const SynthScene scene = GenerateSyntheticCampus(SmallOptions());
  ASSERT_EQ(scene.test_cameras.size(), 4u);
  for (const SynthCamera& test : scene.test_cameras) {
    EXPECT_EQ(TrueLabelAt(scene, test.center_map.head<2>()), "pavement") << test.name;
    const double eye_m =
        test.center_map.z() - *TrueGroundHeightAt(scene, test.center_map.head<2>());
    EXPECT_GE(eye_m, 1.5);
    EXPECT_LE(eye_m, 1.7);
    double nearest_m = 1e9;
    for (const SynthCamera& db : scene.cameras) {
      const double distance_m = (test.center_map - db.center_map).norm();
      nearest_m = std::min(nearest_m, distance_m);
      EXPECT_TRUE(distance_m > 2.0 || OpticalAxisAngleDeg(test, db) > 20.0)
          << test.name << " vs " << db.name;
    }
    std::printf("%s: %.1f m from the nearest database camera\n", test.name.c_str(), nearest_m);
  }
  // The poses are in test_photos/ground_truth/, as camera files; the scene is otherwise as without
  // test cameras.
  ScratchDir dir;
  WriteScene(scene, dir.path(), "test");
  for (const SynthCamera& test : scene.test_cameras) {
    const PosedCamera file =
        ReadCameraFile(dir.path() / "test_photos" / "ground_truth" / CameraJsonFileName(test));
    EXPECT_EQ(file.name, test.name);
    EXPECT_EQ(file.camera.width, 320);
    EXPECT_LT((file.cam_from_map.translation - test.cam_from_map.translation).norm(), 1e-9);
    EXPECT_LT(file.cam_from_map.rotation.angularDistance(test.cam_from_map.rotation), 1e-12);
    EXPECT_EQ(file.crs, "EPSG:28992");
  }
  SynthOptions without = SmallOptions();
  without.test_cameras = 0;
  const SynthScene plain = GenerateSyntheticCampus(without);
  EXPECT_EQ(ColmapTextModel(plain).images, ColmapTextModel(scene).images);
  EXPECT_EQ(MapGeoJson(plain), MapGeoJson(scene));
}

TEST(SynthTestCamerasTest, TestPhotosMatchTheDatabaseWhereTheirTruePoseSays) {
  const SynthScene scene = GenerateSyntheticCampus(SmallOptions());
  const PhotoScene photos(scene);
  std::vector<SiftFeatures> features;
  std::vector<std::vector<KeypointTruth>> truths;
  for (const SynthCamera& camera : scene.cameras) {
    const Photo photo = photos.Render(camera);
    features.push_back(FeaturesOf(photo));
    truths.push_back(KeypointTruths(photos, camera, photo, features.back()));
  }
  for (const SynthCamera& test : scene.test_cameras) {
    const Photo photo = photos.Render(test);
    const SiftFeatures f = FeaturesOf(photo);
    const auto t = KeypointTruths(photos, test, photo, f);
    int matches = 0, agree = 0;
    for (size_t i = 0; i < features.size(); ++i) {
      for (const auto& [a, b] : MatchSift(f, features[i])) {
        if (!t[a].valid || !truths[i][b].valid) continue;
        ++matches;
        agree += (t[a].xyz_map - truths[i][b].xyz_map).norm() < 0.1;
      }
    }
    std::printf("%s: %d matches to database photos on surfaces, %d agree in 3D\n",
                test.name.c_str(), matches, agree);
    EXPECT_GE(agree, 12) << test.name << " is not resectionable";
  }
}

TEST(SynthBlockWalkTest, CamerasWalkOneSidewalkLookingInAndConsecutivePhotosMatch) {
  SynthOptions o = SmallOptions();
  o.block_walk = true;
  o.cameras = 10;
  o.camera_step_m = 4.0;
  o.test_cameras = 0;
  const SynthScene scene = GenerateSyntheticCampus(o);
  const PhotoScene photos(scene);
  const int sidewalk = scene.cameras[0].ground_polygon_id;
  EXPECT_EQ(scene.Polygon(sidewalk).class_name, "sidewalk");
  Eigen::AlignedBox2d block;
  for (const Vector2d& p : scene.Polygon(sidewalk).exterior) block.extend(p);
  std::vector<SiftFeatures> features;
  std::vector<std::vector<KeypointTruth>> truths;
  int regular_steps = 0;
  for (size_t i = 0; i < scene.cameras.size(); ++i) {
    const SynthCamera& camera = scene.cameras[i];
    EXPECT_EQ(camera.ground_polygon_id, sidewalk) << camera.name;
    const Vector3d forward = camera.cam_from_map.RotationMatrix().row(2).transpose();
    const Vector2d to_centre = block.center() - camera.center_map.head<2>();
    EXPECT_GT(forward.head<2>().dot(to_centre), 0.0) << camera.name << " looks out of the block";
    if (i > 0) {
      // A step along the sidewalk (shorter round a corner; longer past a place that sees too
      // little of the buildings).
      const double step_m = (camera.center_map - scene.cameras[i - 1].center_map).head<2>().norm();
      regular_steps += step_m >= 2.0 && step_m <= 4.0 + 1e-9;
    }
    const Photo photo = photos.Render(camera);
    features.push_back(FeaturesOf(photo));
    truths.push_back(KeypointTruths(photos, camera, photo, features.back()));
  }
  EXPECT_GE(regular_steps, 7) << "of 9";
  int overlapping = 0;
  for (size_t i = 0; i + 1 < features.size(); ++i) {
    int agree = 0;
    for (const auto& [a, b] : MatchSift(features[i], features[i + 1])) {
      agree += truths[i][a].valid && truths[i + 1][b].valid &&
               (truths[i][a].xyz_map - truths[i + 1][b].xyz_map).norm() < 0.1;
    }
    overlapping += agree >= 20;
  }
  EXPECT_GE(overlapping, 7) << "of 9 consecutive pairs";
}

// ---- Repeated facades.

TEST(SynthRepeatedFacadesTest, ARowOfIdenticalBuildingsWithHeightsInTheMap) {
  const SynthScene scene = GenerateSyntheticCampus(SmallOptions(3));
  ASSERT_EQ(scene.repeated_building_ids.size(), 3u);
  int buildings = 0;
  std::set<int> styles;
  for (const MapPolygon& p : scene.polygons) {
    if (!p.IsBuilding()) continue;
    ++buildings;
    styles.insert(p.facade_style);
  }
  EXPECT_EQ(buildings, 4 + 3);
  EXPECT_EQ(styles.size(), 4u + 1u);  // the row shares one style
  const MapPolygon& first = scene.Polygon(scene.repeated_building_ids[0]);
  for (int id : scene.repeated_building_ids) {
    const MapPolygon& p = scene.Polygon(id);
    ASSERT_EQ(p.exterior.size(), first.exterior.size());
    const Vector2d shift = p.exterior[0] - first.exterior[0];
    EXPECT_EQ(shift.y(), 0.0);
    for (size_t i = 0; i < p.exterior.size(); ++i)
      EXPECT_EQ(p.exterior[i] - first.exterior[i], shift);
    EXPECT_EQ(p.height_m, first.height_m);
    EXPECT_EQ(p.levels, first.levels);
    EXPECT_EQ(p.facade_style, first.facade_style);
    EXPECT_TRUE(p.holes.empty());
  }
  // The map carries them as buildings with their heights.
  const std::string geojson = MapGeoJson(scene);
  EXPECT_THAT(geojson, ::testing::HasSubstr(fmt::format("\"height_m\":{}", *first.height_m)));
}

// --row-annexes: the second and fourth twin get a 4 m high annex on their front (south) side, 3 m
// deep, inset 1 m at both ends, touching the twin; the first and third none; the row stays
// identical.
TEST(SynthRepeatedFacadesTest, RowAnnexesStandBeforeEverySecondTwin) {
  SynthOptions options = SmallOptions(4);
  options.row_annexes = true;
  const SynthScene scene = GenerateSyntheticCampus(options);
  ASSERT_EQ(scene.repeated_building_ids.size(), 4u);
  const std::set<int> row(scene.repeated_building_ids.begin(), scene.repeated_building_ids.end());
  for (size_t k = 0; k < 4; ++k) {
    const MapPolygon& twin = scene.Polygon(scene.repeated_building_ids[k]);
    Eigen::AlignedBox2d box;
    for (const Vector2d& v : twin.exterior) box.extend(v);
    int annexes = 0;
    for (const MapPolygon& p : scene.polygons) {
      if (!p.IsBuilding() || row.count(p.id)) continue;
      Eigen::AlignedBox2d a;
      for (const Vector2d& v : p.exterior) a.extend(v);
      if (std::abs(a.max().y() - box.min().y()) > 1e-9 || a.min().x() < box.min().x() ||
          a.max().x() > box.max().x())
        continue;
      ++annexes;
      EXPECT_NEAR(a.min().x() - box.min().x(), 1.0, 1e-9);
      EXPECT_NEAR(box.max().x() - a.max().x(), 1.0, 1e-9);
      EXPECT_NEAR(a.sizes().y(), 3.0, 1e-9);
      EXPECT_EQ(p.height_m, 4.0);
      EXPECT_NE(p.facade_style, twin.facade_style);
    }
    EXPECT_EQ(annexes, k % 2 == 1 ? 1 : 0) << "twin " << k;
  }
}

// --row-across: every test camera stands in a passage between the buildings across the street from
// the row; where another twin would make the same photo (the camera moved by whole facade periods
// to before that twin) is inside a building across, while no building across is in the camera's
// view (every point of their walls and roofs, on a 0.25 m grid, projects outside the image), and
// the database cameras still see every twin.
TEST(SynthRepeatedFacadesTest, RowAcrossPutsEveryTwinSpotInsideABuildingOutOfView) {
  SynthOptions options = SmallOptions(4);
  options.row_across = true;
  options.test_cameras = 8;
  const SynthScene scene = GenerateSyntheticCampus(options);
  ASSERT_EQ(scene.repeated_building_ids.size(), 4u);
  ASSERT_GE(scene.across_building_ids.size(), 3u);
  ASSERT_EQ(scene.test_cameras.size(), 8u);
  const std::set<int> across(scene.across_building_ids.begin(), scene.across_building_ids.end());
  std::vector<double> twin_x;  // the middle of each twin's street facade
  for (int id : scene.repeated_building_ids) {
    Eigen::AlignedBox2d box;
    for (const Vector2d& v : scene.Polygon(id).exterior) box.extend(v);
    twin_x.push_back(box.center().x());
  }
  const double period_m = twin_x[1] - twin_x[0];
  for (const SynthCamera& camera : scene.test_cameras) {
    SCOPED_TRACE(camera.name);
    const Vector2d at = camera.center_map.head<2>();
    EXPECT_EQ(TrueLabelAt(scene, at), "plants") << "a camera stands in a passage, on the lawn";
    int k = 0;
    for (int t = 1; t < 4; ++t) {
      if (std::abs(twin_x[t] - at.x()) < std::abs(twin_x[k] - at.x())) k = t;
    }
    for (int other = 0; other < 4; ++other) {
      if (other == k) continue;
      const Vector2d spot = at + Vector2d((other - k) * period_m, 0.0);
      for (const Vector2d& d : {Vector2d(0, 0), Vector2d(0.5, 0), Vector2d(-0.5, 0),
                                Vector2d(0, 0.5), Vector2d(0, -0.5)}) {
        const std::optional<int> id = TrueSurfacePolygonAt(scene, spot + d);
        ASSERT_TRUE(id.has_value());
        EXPECT_TRUE(across.count(*id)) << "the spot before twin " << other << " is on polygon "
                                       << *id << " (" << scene.Polygon(*id).class_name << ")";
      }
    }
    int in_view = 0;
    for (int id : scene.across_building_ids) {
      const MapPolygon& b = scene.Polygon(id);
      const double top = b.base_height_m + *b.height_m;
      // In front, within 1.25 times the half field of view (beyond it the radial polynomial
      // folds points back into the image) and inside the image.
      const double f = camera.intrinsics.params[0];
      const double bound_x = 1.25 * camera.intrinsics.width_px / 2 / f;
      const double bound_y = 1.25 * camera.intrinsics.height_px / 2 / f;
      auto look = [&](const Vector3d& x) {
        const Vector3d x_cam = camera.cam_from_map.Apply(x);
        if (!(x_cam.z() > 0) || std::abs(x_cam.x()) > bound_x * x_cam.z() ||
            std::abs(x_cam.y()) > bound_y * x_cam.z())
          return;
        const auto px = camera.intrinsics.Project(x_cam);
        in_view += px && camera.intrinsics.Contains(*px);
      };
      Eigen::AlignedBox2d box;
      for (const Vector2d& v : b.exterior) box.extend(v);
      for (double x = box.min().x(); x <= box.max().x(); x += 0.25) {
        for (double y = box.min().y(); y <= box.max().y(); y += 0.25) look({x, y, top});
      }
      for (size_t e = 0; e < b.exterior.size(); ++e) {
        const Vector2d a = b.exterior[e], c = b.exterior[(e + 1) % b.exterior.size()];
        const int steps = static_cast<int>((c - a).norm() / 0.25) + 1;
        for (int s = 0; s <= steps; ++s) {
          const Vector2d xy = a + (c - a) * (static_cast<double>(s) / steps);
          for (double z = b.base_height_m; z <= top; z += 0.25) look({xy.x(), xy.y(), z});
        }
      }
    }
    EXPECT_EQ(in_view, 0) << "points of the buildings across in the image";
  }
  for (int id : scene.repeated_building_ids) {
    int tracked = 0;
    for (const SynthPoint& p : scene.points)
      tracked += p.polygon_id == id && p.surface == Surface::kFacade;
    EXPECT_GE(tracked, options.min_facade_points_per_camera) << "twin " << id;
  }
}

TEST(SynthRepeatedFacadesTest, APhotoOfOneBuildingMatchesTheOthers) {
  const SynthScene scene = GenerateSyntheticCampus(SmallOptions(3));
  const PhotoScene photos(scene);
  const MapPolygon& a = scene.Polygon(scene.repeated_building_ids[0]);
  const MapPolygon& b = scene.Polygon(scene.repeated_building_ids[1]);
  const Vector2d shift2 = b.exterior[0] - a.exterior[0];
  const Vector3d shift(shift2.x(), shift2.y(), 0.0);
  // The same view of the south facade of each: 10 m in front of its middle, eye height.
  Eigen::AlignedBox2d box;
  for (const Vector2d& p : a.exterior) box.extend(p);
  SynthCamera view = scene.cameras[0];
  view.center_map = Vector3d(box.center().x() + 2.0, box.min().y() - 10.0, 1.6);
  const Vector3d target(box.center().x(), box.min().y(), 4.0);
  view.cam_from_map.rotation = CamFromMapRotationLookingAt(view.center_map, target);
  view.cam_from_map.translation = -(view.cam_from_map.RotationMatrix() * view.center_map);
  SynthCamera other = view;
  other.center_map += shift;
  other.cam_from_map.translation = -(other.cam_from_map.RotationMatrix() * other.center_map);
  const Photo pa = photos.Render(view), pb = photos.Render(other);
  const SiftFeatures fa = FeaturesOf(pa), fb = FeaturesOf(pb);
  const auto ta = KeypointTruths(photos, view, pa, fa), tb = KeypointTruths(photos, other, pb, fb);
  int repeated = 0;
  const auto matches = MatchSift(fa, fb);
  for (const auto& [i, j] : matches) {
    if (ta[i].valid && tb[j].valid && (ta[i].xyz_map + shift - tb[j].xyz_map).norm() < 0.1)
      ++repeated;
  }
  std::printf(
      "repeated facades: %zu matches between two buildings of the row, %d of them the "
      "same facade point\n",
      matches.size(), repeated);
  EXPECT_GE(repeated, 30);
  // The first test camera looks at the row: of its matches to the database photos, many join
  // points one or more buildings apart (what a wrong pose along the row would explain).
  const SynthCamera& test = scene.test_cameras[0];
  const Photo pt = photos.Render(test);
  const SiftFeatures ft = FeaturesOf(pt);
  const auto tt = KeypointTruths(photos, test, pt, ft);
  int right = 0, shifted = 0;
  for (const SynthCamera& camera : scene.cameras) {
    const Photo p = photos.Render(camera);
    const SiftFeatures f = FeaturesOf(p);
    const auto t = KeypointTruths(photos, camera, p, f);
    for (const auto& [i, j] : MatchSift(ft, f)) {
      if (!tt[i].valid || !t[j].valid) continue;
      const Vector3d d = t[j].xyz_map - tt[i].xyz_map;
      if (d.norm() < 0.1) ++right;
      for (int k : {-2, -1, 1, 2}) shifted += (d - k * shift).norm() < 0.1;
    }
  }
  std::printf("test photo at the row: %d matches at the true points, %d a building or two off\n",
              right, shifted);
  EXPECT_GE(right, 12);
  EXPECT_GE(shifted, 12);
}

TEST(SynthPhotoCommandTest, WritesTheProjectDeterministicallyAndRejectsBadArguments) {
  const std::string binary = std::string(GEOLIFT_BINARY_DIR) + "/bin/geolift-synth";
  if (!std::filesystem::exists(binary)) GTEST_SKIP() << binary << " is not built";
  ScratchDir dir;
  const std::vector<std::string> args = {"--seed",
                                         "4",
                                         "--site-size",
                                         "200,200",
                                         "--buildings",
                                         "3",
                                         "--cameras",
                                         "9",
                                         "--image-size",
                                         "320,240",
                                         "--focal",
                                         "275",
                                         "--photos",
                                         "--test-photos",
                                         "2",
                                         "--repeated-facades",
                                         "2"};
  std::vector<std::string> first = {binary, "--out", (dir.path() / "a").string()};
  first.insert(first.end(), args.begin(), args.end());
  std::vector<std::string> second = {binary, "--out", (dir.path() / "b").string()};
  second.insert(second.end(), args.begin(), args.end());
  const RunResult a = RunProcess(first), b = RunProcess(second);
  ASSERT_EQ(a.exit_code, 0) << a.output;
  ASSERT_EQ(b.exit_code, 0) << b.output;
  EXPECT_THAT(a.output, ::testing::HasSubstr("SIFT keypoints"));
  for (const std::string file :
       {"photos/database.db", "photos/sparse/images.txt", "photos/sparse/points3D.txt",
        "photos/images/img_0009.jpg", "test_photos/images/test_0002.jpg",
        "test_photos/ground_truth/test_0002.json"}) {
    ASSERT_TRUE(std::filesystem::is_regular_file(dir.path() / "a" / file)) << file;
    EXPECT_EQ(ReadTextFile(dir.path() / "a" / file), ReadTextFile(dir.path() / "b" / file)) << file;
  }
  const cv::Mat test = cv::imread((dir.path() / "a/test_photos/images/test_0001.jpg").string());
  EXPECT_EQ(test.cols, 320);
  EXPECT_EQ(test.rows, 240);
  auto fails = [&](std::vector<std::string> extra, const std::string& message) {
    std::vector<std::string> argv = {binary, "--out", (dir.path() / "c").string()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    const RunResult r = RunProcess(argv);
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr(message));
  };
  fails({"--repeated-facades", "1"}, "repeated_facades");
  fails({"--supersample", "0"}, "supersampling");
  fails({"--test-photos", "x"}, "--test-photos");
}

}  // namespace
}  // namespace geolift::synth
