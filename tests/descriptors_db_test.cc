// Issue 15, the resection's inputs: SIFT descriptors of the reconstructions' 3D points (migration
// 0013). `geolift ingest sfm` of a COLMAP model takes them from its database.db (built here in
// COLMAP 3.8's schema with known descriptors, and once written by COLMAP itself); `geolift
// features` computes them with OpenCV on images drawn here. Bad databases and images are refused
// by name, with the database left as it was.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/error.h"
#include "core/process.h"
#include "ingest/colmap_database.h"
#include "ingest/sift_features.h"
#include "ingest/sqlite.h"
#include "sql/point_descriptors.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using ingest::SqliteDatabase;
using testing::CliResult;
using testing::RunGeolift;
using testing::TempDir;
using testing::TestDatabase;
using Bytes = std::array<uint8_t, 128>;

// The tables as COLMAP 3.8 creates them (`colmap database_creator`, then sqlite3's .schema).
constexpr const char* kColmapSchema = R"sql(
CREATE TABLE cameras   (camera_id            INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    model                INTEGER                             NOT NULL,    width                INTEGER                             NOT NULL,    height               INTEGER                             NOT NULL,    params               BLOB,    prior_focal_length   INTEGER                             NOT NULL);
CREATE TABLE images   (image_id   INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    name       TEXT                                NOT NULL UNIQUE,    camera_id  INTEGER                             NOT NULL,    prior_qw   REAL,    prior_qx   REAL,    prior_qy   REAL,    prior_qz   REAL,    prior_tx   REAL,    prior_ty   REAL,    prior_tz   REAL,CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX index_name ON images(name);
CREATE TABLE keypoints   (image_id  INTEGER  PRIMARY KEY  NOT NULL,    rows      INTEGER               NOT NULL,    cols      INTEGER               NOT NULL,    data      BLOB,FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE descriptors   (image_id  INTEGER  PRIMARY KEY  NOT NULL,    rows      INTEGER               NOT NULL,    cols      INTEGER               NOT NULL,    data      BLOB,FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE matches   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB);
CREATE TABLE two_view_geometries   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB,    config   INTEGER               NOT NULL,    F        BLOB,    E        BLOB,    H        BLOB,    qvec     BLOB,    tvec     BLOB);
)sql";

// One image of a COLMAP database: keypoints (x, y and an affine shape: 6 columns) and descriptors.
struct DbImage {
  int64_t id = 0;
  std::string name;
  std::vector<std::array<float, 6>> keypoints;
  std::vector<Bytes> descriptors;
};

void WriteColmapDatabase(const fs::path& path, const std::vector<DbImage>& images) {
  SqliteDatabase db(path, SqliteDatabase::Mode::kCreate);
  db.Exec(kColmapSchema);
  db.Exec("BEGIN");
  const double params[4] = {500, 500, 320, 240};
  auto camera =
      db.Prepare("INSERT INTO cameras VALUES (1, 1, 640, 480, ?1, 0)", "writing the camera");
  camera.BindBlob(1, params, sizeof(params));
  camera.Step();
  auto image = db.Prepare("INSERT INTO images (image_id, name, camera_id) VALUES (?1, ?2, 1)",
                          "writing images");
  auto keypoints = db.Prepare("INSERT INTO keypoints VALUES (?1, ?2, 6, ?3)", "writing keypoints");
  auto descriptors =
      db.Prepare("INSERT INTO descriptors VALUES (?1, ?2, 128, ?3)", "writing descriptors");
  for (const DbImage& im : images) {
    image.Reset();
    image.BindInt64(1, im.id);
    image.BindText(2, im.name);
    image.Step();
    keypoints.Reset();
    keypoints.BindInt64(1, im.id);
    keypoints.BindInt64(2, static_cast<int64_t>(im.keypoints.size()));
    keypoints.BindBlob(3, im.keypoints.data(), im.keypoints.size() * sizeof(im.keypoints[0]));
    keypoints.Step();
    descriptors.Reset();
    descriptors.BindInt64(1, im.id);
    descriptors.BindInt64(2, static_cast<int64_t>(im.descriptors.size()));
    descriptors.BindBlob(3, im.descriptors.data(), im.descriptors.size() * 128);
    descriptors.Step();
  }
  db.Exec("COMMIT");
}

synth::SynthScene SmallCampus() {
  synth::SynthOptions o;
  o.seed = 11;
  o.buildings = 4;
  o.cameras = 6;
  o.points_per_building = 150;
  o.ground_points = 200;
  return synth::GenerateSyntheticCampus(o);
}

// The scene's images in a COLMAP database, with random descriptors, keypoints at the model's
// points2D (float, as COLMAP stores them), database ids other than the model's (images are
// matched by name) and one image the model does not have.
std::vector<DbImage> DatabaseOf(const synth::SynthScene& scene) {
  std::mt19937 rng(5);
  std::vector<DbImage> images(scene.cameras.size());
  for (size_t c = 0; c < scene.cameras.size(); ++c) {
    images[c].id = 100 + static_cast<int64_t>(scene.cameras.size() - c);
    images[c].name = scene.cameras[c].name;
  }
  for (const synth::SynthPoint& p : scene.points) {
    for (const synth::Observation& o : p.observations) {
      auto& kps = images[o.camera_index].keypoints;
      if (kps.size() <= static_cast<size_t>(o.point2d_index)) kps.resize(o.point2d_index + 1);
      kps[o.point2d_index] = {
          static_cast<float>(o.pixel.x()), static_cast<float>(o.pixel.y()), 2.0f, 0.0f, 0.0f, 2.0f};
    }
  }
  for (DbImage& im : images) {
    im.descriptors.resize(im.keypoints.size());
    for (Bytes& d : im.descriptors)
      for (uint8_t& b : d) b = static_cast<uint8_t>(rng() % 256);
  }
  DbImage extra{1, "not_registered.jpg", {{10, 10, 2, 0, 0, 2}}, {Bytes{}}};
  images.push_back(extra);
  return images;
}

// What every point's descriptor must be: the mean of its observations' (rounded half up), with
// the model's ids of the images that see it.
struct Expected {
  Bytes mean{};
  std::vector<uint32_t> images;
};
std::map<int64_t, Expected> ExpectedMeans(const synth::SynthScene& scene,
                                          const std::vector<DbImage>& db) {
  std::map<int64_t, Expected> out;
  for (const synth::SynthPoint& p : scene.points) {
    std::array<uint32_t, 128> sum{};
    Expected& e = out[p.point3d_id];
    for (const synth::Observation& o : p.observations) {
      const Bytes& d = db[o.camera_index].descriptors[o.point2d_index];
      for (int k = 0; k < 128; ++k) sum[k] += d[k];
      e.images.push_back(static_cast<uint32_t>(scene.cameras[o.camera_index].image_id));
    }
    const uint32_t n = static_cast<uint32_t>(p.observations.size());
    for (int k = 0; k < 128; ++k) e.mean[k] = static_cast<uint8_t>((sum[k] + n / 2) / n);
    std::sort(e.images.begin(), e.images.end());
  }
  return out;
}

int64_t ReconId(const TestDatabase& db, const std::string& name) {
  return std::stoll(
      db.Scalar("SELECT id FROM geolift.reconstructions WHERE name = '" + name + "'"));
}

sql::PointDescriptors Load(const TestDatabase& db, const std::string& name) {
  sql::Connection conn = db.Connect();
  return sql::LoadPointDescriptors(conn, ReconId(db, name), name);
}

void ExpectStored(const TestDatabase& db, const std::string& name,
                  const std::map<int64_t, Expected>& expected) {
  const sql::PointDescriptors got = Load(db, name);
  ASSERT_EQ(got.size(), expected.size());
  size_t i = 0;
  for (const auto& [point_id, e] : expected) {
    ASSERT_EQ(got.point_ids[i], point_id);
    EXPECT_TRUE(std::equal(e.mean.begin(), e.mean.end(), got.Descriptor(i)))
        << "point " << point_id;
    const auto images = got.Images(i);
    EXPECT_EQ(std::vector<uint32_t>(images.begin(), images.end()), e.images)
        << "point " << point_id;
    ++i;
  }
}

CliResult MustFail(const TestDatabase& db, const std::vector<std::string>& args) {
  const std::string before = db.Fingerprint();
  CliResult r = RunGeolift(db, args);
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  EXPECT_EQ(db.Fingerprint(), before) << "a refused command changed the database: " << r.err;
  EXPECT_EQ(db.Count("SELECT 1 FROM pg_tables WHERE schemaname = 'geolift' AND tablename ~ "
                     "'^point_descriptors_'"),
            db.Count("geolift.point_descriptor_sets"));
  return r;
}

// A COLMAP project as COLMAP lays it out: PROJECT/database.db beside PROJECT/sfm (the model).
struct ColmapProject {
  TempDir dir;
  synth::SynthScene scene = SmallCampus();
  std::vector<DbImage> images = DatabaseOf(scene);
  fs::path model() const { return dir.path() / "sfm"; }
  fs::path database() const { return dir.path() / "database.db"; }
  ColmapProject() {
    synth::WriteScene(scene, dir.path(), "descriptors_db_test");
    WriteColmapDatabase(database(), images);
  }
};

TEST(ColmapDescriptorsTest, IngestTakesTheDatabaseBesideTheModelAndStoresTrackMeans) {
  TestDatabase db;
  ColmapProject project;
  const CliResult r =
      RunGeolift(db, {"ingest", "sfm", project.model().string(), "--name", "campus", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json report = testing::Json(r);
  EXPECT_EQ(report["descriptors"]["database"], project.database().string());
  EXPECT_EQ(report["descriptors"]["points"], static_cast<int64_t>(project.scene.points.size()));
  const auto expected = ExpectedMeans(project.scene, project.images);
  ExpectStored(db, "campus", expected);
  // The SQL function reads the same from the blocks.
  const int64_t id = ReconId(db, "campus");
  for (const auto& [point_id, e] : expected) {
    if (point_id % 37 != 1) continue;
    std::string hex, images;
    for (uint8_t b : e.mean) hex += fmt::format("{:02x}", b);
    for (uint32_t i : e.images) images += (images.empty() ? "" : ",") + std::to_string(i);
    EXPECT_EQ(db.Scalar(fmt::format("SELECT encode(descriptor, 'hex') || ' ' || images::text FROM "
                                    "geolift.point_descriptor({}, {})",
                                    id, point_id)),
              hex + " {" + images + "}");
  }
  EXPECT_EQ(db.Count(fmt::format("SELECT * FROM geolift.point_descriptor({}, 999999)", id)), 0);
  const nlohmann::json info = testing::Json(RunGeolift(db, {"info", "--json"}));
  EXPECT_EQ(info["reconstructions"][0]["descriptors"]["points"],
            static_cast<int64_t>(project.scene.points.size()));
  EXPECT_EQ(info["reconstructions"][0]["descriptors"]["source"], "colmap-database");
  const CliResult text = RunGeolift(db, {"info"});
  EXPECT_NE(text.out.find(fmt::format("{} points with descriptors", project.scene.points.size())),
            std::string::npos)
      << text.out;

  // Replacing the reconstruction drops its descriptors with it.
  const int64_t old_id = ReconId(db, "campus");
  testing::RunOk(db, {"ingest", "sfm", project.model().string(), "--name", "campus", "--replace",
                      "--no-descriptors"});
  EXPECT_EQ(db.Count(fmt::format("SELECT 1 FROM pg_tables WHERE tablename = "
                                 "'point_descriptors_{}'",
                                 old_id)),
            0);
  EXPECT_EQ(db.Count("geolift.point_descriptor_sets"), 0);
  EXPECT_TRUE(testing::Json(RunGeolift(db, {"info", "--json"}))["reconstructions"][0]["descriptors"]
                  .is_null());
}

TEST(ColmapDescriptorsTest, ANamedDatabaseIsTakenAndNoDescriptorsSkipsIt) {
  TestDatabase db;
  ColmapProject project;
  const fs::path elsewhere = project.dir / "elsewhere.db";
  fs::rename(project.database(), elsewhere);
  // No database beside the model: the ingest stores none and says how to get them.
  const CliResult none = RunGeolift(db, {"ingest", "sfm", project.model().string(), "--name", "a"});
  ASSERT_EQ(none.exit_code, 0) << none.err;
  EXPECT_NE(none.err.find("geolift features a --images DIR"), std::string::npos) << none.err;
  EXPECT_EQ(db.Count("geolift.point_descriptor_sets"), 0);
  {
    sql::Connection conn = db.Connect();
    try {
      sql::LoadPointDescriptors(conn, ReconId(db, "a"), "a");
      ADD_FAILURE() << "a reconstruction without descriptors loaded some";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("reconstruction 'a' has no point descriptors"),
                std::string::npos)
          << e.what();
    }
  }
  testing::RunOk(db, {"ingest", "sfm", project.model().string(), "--name", "b", "--database",
                      elsewhere.string(), "--replace"});
  ExpectStored(db, "b", ExpectedMeans(project.scene, project.images));
  const CliResult both = RunGeolift(db, {"ingest", "sfm", project.model().string(), "--name", "c",
                                         "--database", elsewhere.string(), "--no-descriptors"});
  EXPECT_EQ(both.exit_code, 2) << both.err;
}

TEST(ColmapDescriptorsTest, TheDatabaseOfAnotherModelIsRefusedNamingFileAndImage) {
  TestDatabase db;
  ColmapProject project;
  // One keypoint 0.01 px off the model's point2D.
  const synth::Observation& o = project.scene.points[3].observations[0];
  std::vector<DbImage> moved = project.images;
  moved[o.camera_index].keypoints[o.point2d_index][0] += 0.01f;
  fs::remove(project.database());
  WriteColmapDatabase(project.database(), moved);
  const std::string image = project.scene.cameras[o.camera_index].name;
  CliResult r = MustFail(db, {"ingest", "sfm", project.model().string(), "--name", "campus"});
  EXPECT_NE(r.err.find(project.database().string()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("image '" + image + "': keypoint " + std::to_string(o.point2d_index)),
            std::string::npos)
      << r.err;
  // --no-descriptors leaves the wrong database alone.
  testing::RunOk(
      db, {"ingest", "sfm", project.model().string(), "--name", "campus", "--no-descriptors"});

  // A database without one of the model's images.
  std::vector<DbImage> missing = project.images;
  missing.erase(missing.begin() + 2);
  fs::remove(project.database());
  WriteColmapDatabase(project.database(), missing);
  r = MustFail(db, {"ingest", "sfm", project.model().string(), "--name", "other", "--replace"});
  EXPECT_NE(r.err.find("has no image named '" + project.scene.cameras[2].name + "'"),
            std::string::npos)
      << r.err;

  // Fewer keypoints than the model's points2D.
  std::vector<DbImage> short_of = project.images;
  short_of[0].keypoints.resize(short_of[0].keypoints.size() / 2);
  short_of[0].descriptors.resize(short_of[0].keypoints.size());
  fs::remove(project.database());
  WriteColmapDatabase(project.database(), short_of);
  r = MustFail(db, {"ingest", "sfm", project.model().string(), "--name", "other", "--replace"});
  EXPECT_NE(r.err.find("image '" + project.scene.cameras[0].name + "' has "), std::string::npos)
      << r.err;
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

void WriteAll(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

TEST(ColmapDescriptorsTest, CorruptOrTruncatedDatabasesAreErrorsNamingTheFile) {
  TestDatabase db;
  ColmapProject project;
  const std::string good = ReadAll(project.database());
  ASSERT_GT(good.size(), 64u * 1024);
  const std::string model = project.model().string();
  const std::string file = project.database().string();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"truncated to half", good.substr(0, good.size() / 2)},
      {"truncated to its first page", good.substr(0, 4096)},
      {"text", "this is not a database\n"},
      {"empty", ""},
      {"pages zeroed", good.substr(0, 8192) + std::string(good.size() - 8192, '\0')},
  };
  for (const auto& [what, bytes] : cases) {
    SCOPED_TRACE(what);
    WriteAll(project.database(), bytes);
    const CliResult r = MustFail(db, {"ingest", "sfm", model, "--name", "campus"});
    EXPECT_NE(r.err.find(file), std::string::npos) << r.err;
  }
  // A database of another program: no keypoints table.
  fs::remove(project.database());
  {
    SqliteDatabase other(project.database(), SqliteDatabase::Mode::kCreate);
    other.Exec("CREATE TABLE images (image_id INTEGER, name TEXT)");
  }
  const CliResult r = MustFail(db, {"ingest", "sfm", model, "--name", "campus"});
  EXPECT_NE(r.err.find(file + ": not a COLMAP database: it has no table keypoints"),
            std::string::npos)
      << r.err;
  // A blob shorter than its rows x cols say.
  fs::remove(project.database());
  WriteColmapDatabase(project.database(), project.images);
  {
    SqliteDatabase edit(project.database(), SqliteDatabase::Mode::kCreate);
    edit.Exec("UPDATE descriptors SET data = substr(data, 1, 1000) WHERE image_id = " +
              std::to_string(project.images[1].id));
  }
  const CliResult blob = MustFail(db, {"ingest", "sfm", model, "--name", "campus"});
  EXPECT_NE(blob.err.find("table descriptors, image '" + project.images[1].name + "'"),
            std::string::npos)
      << blob.err;
}

// --- geolift features ----------------------------------------------------------------------------

constexpr int kWidth = 400, kHeight = 300;

// A picture of textured blobs: one Gaussian blob (dark or bright, 2 to 4 px) per observation at
// its pixel (COLMAP convention) over a faint noise.
cv::Mat DrawImage(const std::vector<cv::Point2d>& blobs_px, const std::vector<double>& sigmas,
                  uint32_t seed) {
  std::mt19937 rng(seed);
  cv::Mat image(kHeight, kWidth, CV_32F, cv::Scalar(128));
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) image.at<float>(y, x) += static_cast<float>(rng() % 9) - 4.0f;
  for (size_t b = 0; b < blobs_px.size(); ++b) {
    const double s = sigmas[b], cx = blobs_px[b].x - 0.5, cy = blobs_px[b].y - 0.5;
    const float amplitude = (b % 2 ? 90.0f : -90.0f);
    for (int y = std::max(0, int(cy - 4 * s)); y <= std::min(kHeight - 1, int(cy + 4 * s)); ++y)
      for (int x = std::max(0, int(cx - 4 * s)); x <= std::min(kWidth - 1, int(cx + 4 * s)); ++x)
        image.at<float>(y, x) +=
            amplitude * static_cast<float>(
                            std::exp(-((x - cx) * (x - cx) + (y - cy) * (y - cy)) / (2 * s * s)));
  }
  cv::Mat bytes;
  image.convertTo(bytes, CV_8U);
  return bytes;
}

// A COLMAP text model of three images (PNG, JPEG, TIFF) of 40 points seen in all three, and the
// images drawn with a blob at every observation.
struct DrawnModel {
  TempDir dir;
  std::vector<std::string> names = {"a.png", "b.jpg", "c.tif"};
  std::vector<std::vector<cv::Point2d>> pixels;  // per image, per point
  fs::path model() const { return dir.path() / "proj" / "sparse" / "0"; }
  fs::path images() const { return dir.path() / "images"; }

  DrawnModel() {
    std::mt19937 rng(3);
    const int points = 40;
    pixels.resize(names.size());
    std::vector<double> sigmas;
    for (int p = 0; p < points; ++p) sigmas.push_back(2.0 + (p % 5) * 0.5);
    for (auto& list : pixels) {
      while (list.size() < static_cast<size_t>(points)) {
        const cv::Point2d c(30 + rng() % (kWidth - 60) + 0.5, 30 + rng() % (kHeight - 60) + 0.5);
        bool apart = true;
        for (const auto& q : list) apart = apart && cv::norm(q - c) > 24;
        if (apart) list.push_back(c);
      }
    }
    fs::create_directories(model());
    fs::create_directories(images());
    std::string cameras, images_txt, points3d;
    for (size_t i = 0; i < names.size(); ++i) {
      cameras += fmt::format("{} PINHOLE {} {} 300 300 200 150\n", i + 1, kWidth, kHeight);
      images_txt += fmt::format("{} 1 0 0 0 0 0 {} {} {}\n", i + 1, i, i + 1, names[i]);
      for (int p = 0; p < points; ++p)
        images_txt +=
            fmt::format("{}{} {} {}", p ? " " : "", pixels[i][p].x, pixels[i][p].y, p + 1);
      images_txt += "\n";
      const cv::Mat picture = DrawImage(pixels[i], sigmas, static_cast<uint32_t>(i + 1));
      const std::vector<int> jpeg = {cv::IMWRITE_JPEG_QUALITY, 97};
      EXPECT_TRUE(cv::imwrite((images() / names[i]).string(), picture,
                              names[i].ends_with(".jpg") ? jpeg : std::vector<int>{}));
    }
    for (int p = 0; p < points; ++p) {
      points3d += fmt::format("{} {} {} 10 128 128 128 0.5", p + 1, p * 0.1, p * 0.2);
      for (size_t i = 0; i < names.size(); ++i) points3d += fmt::format(" {} {}", i + 1, p);
      points3d += "\n";
    }
    WriteAll(model() / "cameras.txt", cameras);
    WriteAll(model() / "images.txt", images_txt);
    WriteAll(model() / "points3D.txt", points3d);
  }
};

// The descriptors geolift features must store, computed here with OpenCV directly: SIFT keypoints
// of each image, the nearest within 2 px of each observation (of equally near ones the first
// detected) gives its size, angle and octave at the observation's position, else the median
// detection (by size, then detection order) its size and octave, upright; COLMAP's L1-root bytes;
// the mean per point. `fallbacks` counts the observations without a detection near.
std::map<int64_t, Expected> OpenCvMeans(const DrawnModel& m, int* fallbacks = nullptr) {
  std::map<int64_t, std::array<uint32_t, 128>> sums;
  std::map<int64_t, Expected> out;
  for (size_t i = 0; i < m.names.size(); ++i) {
    const cv::Mat grey = cv::imread((m.images() / m.names[i]).string(), cv::IMREAD_GRAYSCALE);
    cv::Ptr<cv::SIFT> sift = cv::SIFT::create();
    std::vector<cv::KeyPoint> detected, at;
    sift->detect(grey, detected);
    std::vector<size_t> by_size(detected.size());
    for (size_t k = 0; k < by_size.size(); ++k) by_size[k] = k;
    std::stable_sort(by_size.begin(), by_size.end(),
                     [&](size_t a, size_t b) { return detected[a].size < detected[b].size; });
    const cv::KeyPoint& median = detected.at(by_size[by_size.size() / 2]);
    for (const cv::Point2d& px : m.pixels[i]) {
      const cv::Point2f p(static_cast<float>(px.x - 0.5), static_cast<float>(px.y - 0.5));
      const cv::KeyPoint* best = nullptr;
      for (const cv::KeyPoint& d : detected) {
        if (cv::norm(d.pt - p) <= 2 && (!best || cv::norm(d.pt - p) < cv::norm(best->pt - p)))
          best = &d;
      }
      if (best) {
        at.push_back(*best);
      } else {
        at.emplace_back(p, median.size, 0.0f, 0.0f, median.octave);
        if (fallbacks) ++*fallbacks;
      }
      at.back().pt = p;
    }
    cv::Mat d;
    sift->compute(grey, at, d);
    for (int p = 0; p < d.rows; ++p) {
      const float* row = d.ptr<float>(p);
      double l1 = 0;
      for (int k = 0; k < 128; ++k) l1 += row[k];
      auto& sum = sums[p + 1];
      for (int k = 0; k < 128; ++k)
        sum[k] += static_cast<uint32_t>(std::min(255.0, std::round(512 * std::sqrt(row[k] / l1))));
      out[p + 1].images.push_back(static_cast<uint32_t>(i + 1));
    }
  }
  for (auto& [id, e] : out) {
    const uint32_t n = static_cast<uint32_t>(e.images.size());
    for (int k = 0; k < 128; ++k) e.mean[k] = static_cast<uint8_t>((sums[id][k] + n / 2) / n);
  }
  return out;
}

TEST(FeaturesTest, DescriptorsAreOpenCvSiftAtTheObservationsAveragedPerPoint) {
  TestDatabase db;
  DrawnModel m;
  const CliResult ingest = RunGeolift(db, {"ingest", "sfm", m.model().string(), "--name", "drawn"});
  ASSERT_EQ(ingest.exit_code, 0) << ingest.err;
  EXPECT_EQ(db.Count("geolift.point_descriptor_sets"), 0) << "no database.db: no descriptors";
  const CliResult r =
      RunGeolift(db, {"features", "drawn", "--images", m.images().string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json report = testing::Json(r);
  EXPECT_EQ(report["points"], 40);
  EXPECT_EQ(report["observations"], 120);
  int fallbacks = 0;
  const auto expected = OpenCvMeans(m, &fallbacks);
  EXPECT_EQ(report["fallback"], fallbacks);
  EXPECT_EQ(report["matched"], 120 - fallbacks);
  EXPECT_GE(report["matched"], 100) << "nearly every blob is a SIFT keypoint";
  EXPECT_EQ(report["replaced"], false);
  ExpectStored(db, "drawn", expected);
  EXPECT_EQ(db.Scalar("SELECT source FROM geolift.point_descriptor_sets"), "opencv-sift");

  // Again: refused without --replace; the same descriptors with it, two images at a time.
  const CliResult again = MustFail(db, {"features", "drawn", "--images", m.images().string()});
  EXPECT_NE(again.err.find("has descriptors already"), std::string::npos) << again.err;
  const CliResult replaced = RunGeolift(db, {"features", "drawn", "--images", m.images().string(),
                                             "--replace", "--jobs", "2", "--json"});
  ASSERT_EQ(replaced.exit_code, 0) << replaced.err;
  EXPECT_EQ(testing::Json(replaced)["replaced"], true);
  ExpectStored(db, "drawn", expected);
}

TEST(FeaturesTest, MissingBadAndTruncatedImagesAreErrorsNamingTheFile) {
  TestDatabase db;
  DrawnModel m;
  testing::RunOk(db, {"ingest", "sfm", m.model().string(), "--name", "drawn"});
  const std::string dir = m.images().string();
  const std::vector<std::string> args = {"features", "drawn", "--images", dir};
  const fs::path jpeg = m.images() / "b.jpg", png = m.images() / "a.png",
                 tiff = m.images() / "c.tif";
  const std::string jpeg_bytes = ReadAll(jpeg), png_bytes = ReadAll(png),
                    tiff_bytes = ReadAll(tiff);

  fs::remove(tiff);
  CliResult r = MustFail(db, args);
  EXPECT_NE(r.err.find(tiff.string() + ": no such file"), std::string::npos) << r.err;
  WriteAll(tiff, tiff_bytes);

  WriteAll(jpeg, jpeg_bytes.substr(0, jpeg_bytes.size() * 2 / 3));
  r = MustFail(db, args);
  EXPECT_NE(r.err.find(jpeg.string() + ": a truncated JPEG"), std::string::npos) << r.err;
  WriteAll(jpeg, jpeg_bytes);

  WriteAll(png, png_bytes.substr(0, png_bytes.size() / 2));
  r = MustFail(db, args);
  EXPECT_NE(r.err.find(png.string() + ": a truncated PNG"), std::string::npos) << r.err;

  WriteAll(png, "this is no image\n");
  r = MustFail(db, args);
  EXPECT_NE(r.err.find(png.string() + ": not an image"), std::string::npos) << r.err;

  WriteAll(tiff, tiff_bytes.substr(0, tiff_bytes.size() / 2));
  WriteAll(png, png_bytes);
  r = MustFail(db, args);
  EXPECT_NE(r.err.find(tiff.string()), std::string::npos) << r.err;
  WriteAll(tiff, tiff_bytes);

  // An image of another size than its camera.
  cv::Mat small;
  cv::resize(cv::imread(png.string()), small, cv::Size(kWidth / 2, kHeight / 2));
  cv::imwrite(png.string(), small);
  r = MustFail(db, args);
  EXPECT_NE(r.err.find(png.string() + ": 200x150 pixels, but the reconstruction's camera"),
            std::string::npos)
      << r.err;
  WriteAll(png, png_bytes);

  r = MustFail(db, {"features", "nothing", "--images", dir});
  EXPECT_NE(r.err.find("no reconstruction named 'nothing'"), std::string::npos) << r.err;
  testing::RunOk(db, args);  // all well again
}

TEST(FeaturesTest, KeypointsTakeTheNearestDetectionElseTheMedianScaleUpright) {
  const std::vector<cv::KeyPoint> detections = {{{10, 10}, 3.0f, 40.0f, 0.01f, 1},
                                                {{11.5f, 10}, 5.0f, 80.0f, 0.01f, 2},
                                                {{50, 50}, 9.0f, 120.0f, 0.01f, 256}};
  std::vector<bool> matched;
  // COLMAP pixels: (11.5, 10.5) is OpenCV's (11, 10): nearest the second detection (0.5 px).
  const auto kps = ingest::KeypointsAtObservations(
      detections, {{11.5, 10.5}, {30.5, 30.5}, {52.5, 50.5}}, 2.0, matched);
  ASSERT_EQ(kps.size(), 3u);
  EXPECT_EQ(matched, (std::vector<bool>{true, false, true}));
  EXPECT_EQ(kps[0].size, 5.0f);
  EXPECT_EQ(kps[0].angle, 80.0f);
  EXPECT_EQ(kps[0].pt, cv::Point2f(11, 10));
  EXPECT_EQ(kps[1].size, 5.0f) << "the median size";
  EXPECT_EQ(kps[1].octave, 2);
  EXPECT_EQ(kps[1].angle, 0.0f) << "upright";
  EXPECT_EQ(kps[1].pt, cv::Point2f(30, 30));
  EXPECT_EQ(kps[2].size, 9.0f);
  EXPECT_EQ(kps[2].pt, cv::Point2f(52, 50));
}

// --- A database COLMAP wrote
// -----------------------------------------------------------------------

TEST(RealColmapTest, OurReaderReadsWhatColmapsFeatureExtractorWrote) {
  if (!fs::exists("/usr/bin/colmap")) GTEST_SKIP() << "colmap is not installed";
  TestDatabase db;
  DrawnModel m;
  const fs::path database = m.dir / "proj" / "database.db";
  RunOptions run;
  run.timeout_s = 300;
  run.env = {"QT_QPA_PLATFORM=offscreen"};
  const RunResult extract = RunProcess(
      {"/usr/bin/colmap", "feature_extractor", "--database_path", database.string(), "--image_path",
       m.images().string(), "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", "1"},
      run);
  ASSERT_EQ(extract.exit_code, 0) << extract.output;

  // Every drawn blob is one of COLMAP's keypoints, at the same pixel in COLMAP's convention, and
  // the descriptors are COLMAP's bytes (L1-root: unit vectors times 512, so their norm is ~512).
  ingest::ColmapDatabase colmap(database);
  std::vector<ingest::ColmapImageFeatures> features;
  std::vector<std::vector<size_t>> nearest(m.names.size());
  for (size_t i = 0; i < m.names.size(); ++i) {
    const auto id = colmap.ImageId(m.names[i]);
    ASSERT_TRUE(id) << m.names[i];
    features.push_back(colmap.Read(*id, m.names[i]));
    const auto& f = features.back();
    EXPECT_EQ(f.keypoint_cols, 6);
    ASSERT_GT(f.count, 40u);
    for (size_t k = 0; k < f.count; ++k) {
      double norm = 0;
      for (int b = 0; b < 128; ++b) norm += f.Descriptor(k)[b] * double(f.Descriptor(k)[b]);
      EXPECT_NEAR(std::sqrt(norm), 512, 15) << m.names[i] << " keypoint " << k;
    }
    for (const cv::Point2d& px : m.pixels[i]) {
      size_t best = 0;
      for (size_t k = 1; k < f.count; ++k) {
        if (std::hypot(f.X(k) - px.x, f.Y(k) - px.y) <
            std::hypot(f.X(best) - px.x, f.Y(best) - px.y))
          best = k;
      }
      EXPECT_LT(std::hypot(f.X(best) - px.x, f.Y(best) - px.y), 0.5) << m.names[i] << " " << px;
      nearest[i].push_back(best);
    }
  }
  // The drawn model with COLMAP's keypoints as its points2D (all of them, in the database's
  // order, the blobs' observed by the 40 points): its ingest takes the database beside it.
  std::string images_txt, points3d;
  for (size_t i = 0; i < m.names.size(); ++i) {
    images_txt += fmt::format("{} 1 0 0 0 0 0 {} {} {}\n", i + 1, i, i + 1, m.names[i]);
    std::vector<int> point_of(features[i].count, -1);
    for (size_t p = 0; p < nearest[i].size(); ++p)
      point_of[nearest[i][p]] = static_cast<int>(p + 1);
    for (size_t k = 0; k < features[i].count; ++k)
      images_txt +=
          fmt::format("{}{} {} {}", k ? " " : "", features[i].X(k), features[i].Y(k), point_of[k]);
    images_txt += "\n";
  }
  std::map<int64_t, Expected> expected;
  for (size_t p = 0; p < 40; ++p) {
    points3d += fmt::format("{} {} 0 10 128 128 128 0.5", p + 1, p * 0.1);
    std::array<uint32_t, 128> sum{};
    for (size_t i = 0; i < m.names.size(); ++i) {
      points3d += fmt::format(" {} {}", i + 1, nearest[i][p]);
      for (int b = 0; b < 128; ++b) sum[b] += features[i].Descriptor(nearest[i][p])[b];
      expected[p + 1].images.push_back(static_cast<uint32_t>(i + 1));
    }
    points3d += "\n";
    for (int b = 0; b < 128; ++b) expected[p + 1].mean[b] = static_cast<uint8_t>((sum[b] + 1) / 3);
  }
  WriteAll(m.model() / "images.txt", images_txt);
  WriteAll(m.model() / "points3D.txt", points3d);
  const CliResult r = RunGeolift(db, {"ingest", "sfm", m.model().string(), "--name", "colmap"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("descriptors of 40 points"), std::string::npos) << r.out;
  ExpectStored(db, "colmap", expected);
}

}  // namespace
}  // namespace geolift
