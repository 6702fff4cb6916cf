// COLMAP text and binary models written by the test from one in-memory ground truth.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>

#include "ingest/sfm/reconstruction.h"
#include "ingest/sfm/test_util.h"

namespace geolift::ingest {
namespace {

namespace fs = std::filesystem;
using test::Bytes;
using test::ErrorOf;
using test::ReadAllPoints;
using test::TempDir;
using test::WriteFile;

struct GtCamera {
  int64_t id;
  int model_id;
  std::string model;
  int width, height;
  std::vector<double> params;
};
struct GtKeypoint {
  double x, y;
  int64_t point3d_id;  // -1: none
};
struct GtImage {
  int64_t id;
  double qw, qx, qy, qz;  // as written (not necessarily unit)
  Eigen::Vector3d t;
  int64_t camera_id;
  std::string name;
  std::vector<GtKeypoint> keypoints;
};
struct GtPoint {
  int64_t id;
  Eigen::Vector3d xyz;
  std::array<uint8_t, 3> rgb;
  double error;
  std::vector<std::pair<int64_t, int64_t>> track;
};
struct GtModel {
  std::vector<GtCamera> cameras;
  std::vector<GtImage> images;
  std::vector<GtPoint> points;
};

const std::vector<std::pair<std::string, int>> kModels = {
    {"SIMPLE_PINHOLE", 3},
    {"PINHOLE", 4},
    {"SIMPLE_RADIAL", 4},
    {"RADIAL", 5},
    {"OPENCV", 8},
    {"OPENCV_FISHEYE", 8},
    {"FULL_OPENCV", 12},
    {"FOV", 5},
    {"SIMPLE_RADIAL_FISHEYE", 4},
    {"RADIAL_FISHEYE", 5},
    {"THIN_PRISM_FISHEYE", 12},
    {"RAD_TAN_THIN_PRISM_FISHEYE", 16},
};

GtModel MakeModel() {
  GtModel m;
  for (int id = 0; id < static_cast<int>(kModels.size()); ++id) {
    GtCamera c{10 + id, id, kModels[id].first, 640 + id, 480 + 2 * id, {}};
    for (int p = 0; p < kModels[id].second; ++p) c.params.push_back(100.125 * (p + 1) + id / 7.0);
    m.cameras.push_back(c);
  }
  m.images.push_back({1,
                      2,
                      0,
                      0,
                      0,
                      {0.1, -0.2, 0.30000000000000004},
                      10,
                      "a.jpg",
                      {{10.5, 20.25, 100},
                       {11.5, 21.25, -1},
                       {1e-3, 479.999, 101},
                       {320.125, 240.0625, 205},
                       {5, 6, -1}}});
  m.images.push_back({2,
                      0.9,
                      0.1,
                      -0.2,
                      0.3,
                      {1.0 / 3, 2.0 / 3, -7.25},
                      13,
                      "dir/b with space.png",
                      {{1, 2, 101}, {3, 4, 100}, {5.5, 6.5, 300}, {7, 8, 205}}});
  m.images.push_back({7, 0.5, 0.5, 0.5, 0.5, {0, 0, 0}, 21, "c.jpg", {}});
  m.points = {
      {100, {1.5, -2.25, 10.125}, {255, 0, 7}, 0.5, {}},
      {101, {std::acos(-1.0), 1e-7, -3e5}, {1, 2, 3}, -1, {}},
      {205, {0, 0, 1}, {10, 20, 30}, 1.25, {}},
      {300, {-1, -1, -1}, {0, 255, 128}, 0.0, {}},
  };
  // Tracks from the keypoints, stored in reverse order (order must not matter).
  for (const GtImage& image : m.images) {
    for (size_t k = 0; k < image.keypoints.size(); ++k) {
      if (image.keypoints[k].point3d_id < 0) continue;
      for (GtPoint& p : m.points) {
        if (p.id == image.keypoints[k].point3d_id) p.track.emplace_back(image.id, k);
      }
    }
  }
  for (GtPoint& p : m.points) std::reverse(p.track.begin(), p.track.end());
  return m;
}

// --- Encoders ----------------------------------------------------------------------------------

struct TextFiles {
  std::string cameras, images, points;
};

TextFiles EncodeText(const GtModel& m) {
  TextFiles t;
  t.cameras =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      "# Number of cameras: 12\n";
  for (const GtCamera& c : m.cameras) {
    t.cameras += fmt::format("{} {} {} {}", c.id, c.model, c.width, c.height);
    for (double p : c.params) t.cameras += fmt::format(" {}", p);
    t.cameras += "\n";
  }
  t.images =
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  for (const GtImage& i : m.images) {
    t.images += fmt::format("{} {} {} {} {} {} {} {} {} {}\n", i.id, i.qw, i.qx, i.qy, i.qz,
                            i.t.x(), i.t.y(), i.t.z(), i.camera_id, i.name);
    std::string line;
    for (const GtKeypoint& k : i.keypoints) {
      line += fmt::format("{}{} {} {}", line.empty() ? "" : " ", k.x, k.y, k.point3d_id);
    }
    t.images += line + "\n";
  }
  t.points =
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  for (const GtPoint& p : m.points) {
    t.points += fmt::format("{} {} {} {} {} {} {} {}", p.id, p.xyz.x(), p.xyz.y(), p.xyz.z(),
                            p.rgb[0], p.rgb[1], p.rgb[2], p.error);
    for (const auto& [image, idx] : p.track) t.points += fmt::format(" {} {}", image, idx);
    t.points += "\n";
  }
  return t;
}

struct BinaryFiles {
  std::string cameras, images, points;
};

BinaryFiles EncodeBinary(const GtModel& m) {
  BinaryFiles b;
  Bytes cameras;
  cameras.Put<uint64_t>(m.cameras.size());
  for (const GtCamera& c : m.cameras) {
    cameras.Put<uint32_t>(c.id)
        .Put<int32_t>(c.model_id)
        .Put<uint64_t>(c.width)
        .Put<uint64_t>(c.height);
    for (double p : c.params) cameras.Put<double>(p);
  }
  b.cameras = cameras.str();
  Bytes images;
  images.Put<uint64_t>(m.images.size());
  for (const GtImage& i : m.images) {
    images.Put<uint32_t>(i.id).Put(i.qw).Put(i.qx).Put(i.qy).Put(i.qz);
    images.Put(i.t.x()).Put(i.t.y()).Put(i.t.z()).Put<uint32_t>(i.camera_id);
    images.Append(i.name).Put<char>('\0');
    images.Put<uint64_t>(i.keypoints.size());
    for (const GtKeypoint& k : i.keypoints) images.Put(k.x).Put(k.y).Put<int64_t>(k.point3d_id);
  }
  b.images = images.str();
  Bytes points;
  points.Put<uint64_t>(m.points.size());
  for (const GtPoint& p : m.points) {
    points.Put<uint64_t>(p.id).Put(p.xyz.x()).Put(p.xyz.y()).Put(p.xyz.z());
    points.Put(p.rgb[0]).Put(p.rgb[1]).Put(p.rgb[2]).Put(p.error).Put<uint64_t>(p.track.size());
    for (const auto& [image, idx] : p.track) points.Put<uint32_t>(image).Put<uint32_t>(idx);
  }
  b.points = points.str();
  return b;
}

void WriteText(const fs::path& dir, const TextFiles& t) {
  WriteFile(dir / "cameras.txt", t.cameras);
  WriteFile(dir / "images.txt", t.images);
  WriteFile(dir / "points3D.txt", t.points);
}

void WriteBinary(const fs::path& dir, const BinaryFiles& b) {
  WriteFile(dir / "cameras.bin", b.cameras);
  WriteFile(dir / "images.bin", b.images);
  WriteFile(dir / "points3D.bin", b.points);
}

// Checks every field of `r` against the ground truth.
void ExpectMatches(const GtModel& m, Reconstruction& r) {
  EXPECT_EQ(r.format, "colmap");
  ASSERT_EQ(r.cameras.size(), m.cameras.size());
  for (size_t i = 0; i < m.cameras.size(); ++i) {
    const SfmCamera& c = r.cameras[i];
    EXPECT_EQ(c.camera_id, m.cameras[i].id);
    EXPECT_EQ(c.model, m.cameras[i].model);
    EXPECT_EQ(c.width, m.cameras[i].width);
    EXPECT_EQ(c.height, m.cameras[i].height);
    EXPECT_EQ(c.params, m.cameras[i].params) << c.model;
  }
  ASSERT_EQ(r.images.size(), m.images.size());
  std::vector<SfmObservation> expected_obs;
  for (size_t i = 0; i < m.images.size(); ++i) {
    const SfmImage& image = r.images[i];
    const GtImage& gt = m.images[i];
    EXPECT_EQ(image.image_id, gt.id);
    EXPECT_EQ(image.name, gt.name);
    EXPECT_EQ(image.camera_id, gt.camera_id);
    const Eigen::Quaterniond q = Eigen::Quaterniond(gt.qw, gt.qx, gt.qy, gt.qz).normalized();
    EXPECT_NEAR(image.cam_from_world_rotation.w(), q.w(), 1e-15);
    EXPECT_NEAR(image.cam_from_world_rotation.x(), q.x(), 1e-15);
    EXPECT_NEAR(image.cam_from_world_rotation.y(), q.y(), 1e-15);
    EXPECT_NEAR(image.cam_from_world_rotation.z(), q.z(), 1e-15);
    EXPECT_NEAR(image.cam_from_world_rotation.norm(), 1.0, 1e-15);
    EXPECT_EQ(image.cam_from_world_translation, gt.t);
    EXPECT_FALSE(image.gps_lat_lon_alt.has_value());
    for (size_t k = 0; k < gt.keypoints.size(); ++k) {
      if (gt.keypoints[k].point3d_id < 0) continue;
      expected_obs.push_back({gt.id, static_cast<int32_t>(k), gt.keypoints[k].x, gt.keypoints[k].y,
                              gt.keypoints[k].point3d_id});
    }
  }
  ASSERT_EQ(r.observations.size(), expected_obs.size());
  for (size_t i = 0; i < expected_obs.size(); ++i) {
    EXPECT_EQ(r.observations[i].image_id, expected_obs[i].image_id);
    EXPECT_EQ(r.observations[i].point2d_idx, expected_obs[i].point2d_idx);
    EXPECT_EQ(r.observations[i].x_px, expected_obs[i].x_px);
    EXPECT_EQ(r.observations[i].y_px, expected_obs[i].y_px);
    EXPECT_EQ(r.observations[i].point_id, expected_obs[i].point_id);
  }
  ASSERT_TRUE(r.points);
  EXPECT_EQ(r.points->TotalHint(), m.points.size());
  const std::vector<SfmPoint> points = ReadAllPoints(*r.points, 3);
  ASSERT_EQ(points.size(), m.points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const GtPoint& gt = m.points[i];
    EXPECT_EQ(points[i].point_id, gt.id);
    EXPECT_EQ(points[i].xyz, gt.xyz);
    ASSERT_TRUE(points[i].rgb.has_value());
    EXPECT_EQ(*points[i].rgb, gt.rgb);
    if (gt.error < 0) {
      EXPECT_FALSE(points[i].error.has_value());
    } else {
      EXPECT_EQ(points[i].error, static_cast<float>(gt.error));
    }
    EXPECT_EQ(points[i].track_length, static_cast<int32_t>(gt.track.size()));
    EXPECT_FALSE(points[i].classification.has_value());
  }
}

// --- Round trips -------------------------------------------------------------------------------

TEST(ColmapModels, ParamCountsAndIds) {
  for (int id = 0; id < static_cast<int>(kModels.size()); ++id) {
    EXPECT_EQ(ColmapModelName(id), kModels[id].first);
    EXPECT_EQ(ColmapModelParamCount(kModels[id].first), kModels[id].second);
  }
  EXPECT_FALSE(ColmapModelName(12).has_value());
  EXPECT_FALSE(ColmapModelName(-1).has_value());
  EXPECT_FALSE(ColmapModelParamCount("SPHERICAL").has_value());
  EXPECT_FALSE(ColmapModelParamCount("pinhole").has_value());
}

TEST(ColmapReader, TextRoundTrip) {
  TempDir dir;
  const GtModel m = MakeModel();
  WriteText(dir.path(), EncodeText(m));
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kColmap);
  ExpectMatches(m, r);
  EXPECT_EQ(r.source_files,
            (std::vector<fs::path>{dir / "cameras.txt", dir / "images.txt", dir / "points3D.txt"}));
  EXPECT_TRUE(r.warnings.empty());
}

TEST(ColmapReader, BinaryRoundTrip) {
  TempDir dir;
  const GtModel m = MakeModel();
  WriteBinary(dir.path(), EncodeBinary(m));
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kAuto);
  ExpectMatches(m, r);
  EXPECT_EQ(r.source_files,
            (std::vector<fs::path>{dir / "cameras.bin", dir / "images.bin", dir / "points3D.bin"}));
}

TEST(ColmapReader, BinaryPreferredOverText) {
  TempDir dir;
  GtModel m = MakeModel();
  WriteBinary(dir.path(), EncodeBinary(m));
  GtModel other = m;
  other.cameras[0].params[0] = 1.0;
  WriteText(dir.path(), EncodeText(other));
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kColmap);
  ExpectMatches(m, r);
  EXPECT_EQ(r.source_files[0], dir / "cameras.bin");
}

TEST(ColmapReader, ModelInSparseSubfolder) {
  TempDir dir;
  const GtModel m = MakeModel();
  WriteBinary(dir / "sparse/0", EncodeBinary(m));
  EXPECT_EQ(DetectSfmFormat(dir.path()), SfmFormat::kColmap);
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kAuto);
  ExpectMatches(m, r);
  EXPECT_EQ(r.source_files[0], dir / "sparse/0/cameras.bin");
  // A second model makes the choice ambiguous.
  WriteBinary(dir / "sparse/1", EncodeBinary(m));
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir.path(), SfmFormat::kAuto);
            }).find("holds 2 COLMAP models"),
            std::string::npos);
}

TEST(ColmapReader, ImageWithoutPointsAndQuaternionNormalised) {
  TempDir dir;
  const GtModel m = MakeModel();
  WriteText(dir.path(), EncodeText(m));
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kColmap);
  // Image 1 was written as (2, 0, 0, 0): the identity.
  EXPECT_TRUE(r.images[0].cam_from_world_rotation.isApprox(Eigen::Quaterniond::Identity(), 1e-15));
  EXPECT_EQ(r.images[2].image_id, 7);
}

// --- Errors: binary ----------------------------------------------------------------------------

// Every cut of every binary file must give a geolift::Error naming the file, never a crash.
TEST(ColmapErrors, TruncatedBinaryFilesAtEveryOffset) {
  TempDir dir;
  const BinaryFiles b = EncodeBinary(MakeModel());
  WriteBinary(dir.path(), b);
  const std::vector<std::pair<std::string, std::string>> files = {
      {"cameras.bin", b.cameras}, {"images.bin", b.images}, {"points3D.bin", b.points}};
  int cuts = 0;
  for (const auto& [name, data] : files) {
    for (size_t cut = 0; cut < data.size(); ++cut) {
      WriteFile(dir / name, data.substr(0, cut));
      const std::string message =
          ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); });
      EXPECT_NE(message.find(name), std::string::npos)
          << name << " cut at " << cut << ": " << message;
      ++cuts;
    }
    WriteFile(dir / name, data);
  }
  EXPECT_GT(cuts, 1500);
  // Spot checks of the messages (cuts late enough to pass the count checks).
  WriteFile(dir / "points3D.bin", b.points.substr(0, b.points.size() - 4));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}: byte {} (point 300): 1 track elements need at least 8 bytes each but "
                        "only 4 bytes remain (corrupt count or truncated file)",
                        (dir / "points3D.bin").string(), b.points.size() - 8));
  WriteFile(dir / "points3D.bin", b.points);
  const size_t name_at = b.images.size() - 8 - 1 - 5;  // "c.jpg", NUL, 0 points2D
  WriteFile(dir / "images.bin", b.images.substr(0, name_at + 5));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}: byte {} (image 7): the image name has no terminating NUL byte before "
                        "the end of the file",
                        (dir / "images.bin").string(), name_at));
  WriteFile(dir / "images.bin", b.images.substr(0, 8));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}: byte 8: 3 images need at least 73 bytes each but only 0 bytes remain "
                        "(corrupt count or truncated file)",
                        (dir / "images.bin").string()));
}

TEST(ColmapErrors, RandomByteChangesNeverCrash) {
  TempDir dir;
  const BinaryFiles b = EncodeBinary(MakeModel());
  const TextFiles t = EncodeText(MakeModel());
  WriteBinary(dir / "bin", b);
  WriteText(dir / "txt", t);
  int errors = 0;
  for (const auto& [name, data] : std::vector<std::pair<std::string, std::string>>{
           {"cameras.bin", b.cameras}, {"images.bin", b.images}, {"points3D.bin", b.points}}) {
    errors += test::FuzzBytes(dir / "bin" / name, data, 300, dir / "bin", SfmFormat::kColmap);
  }
  for (const auto& [name, data] : std::vector<std::pair<std::string, std::string>>{
           {"cameras.txt", t.cameras}, {"images.txt", t.images}, {"points3D.txt", t.points}}) {
    errors += test::FuzzBytes(dir / "txt" / name, data, 300, dir / "txt", SfmFormat::kColmap);
  }
  EXPECT_GT(errors, 900);  // most changes are caught
}

TEST(ColmapErrors, TrailingBytes) {
  TempDir dir;
  BinaryFiles b = EncodeBinary(MakeModel());
  b.points += "xyz";
  WriteBinary(dir.path(), b);
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir.path(), SfmFormat::kColmap);
            }).find("3 bytes follow the last of the 4 points"),
            std::string::npos);
}

TEST(ColmapErrors, HugeCountsFailBeforeAllocating) {
  TempDir dir;
  const GtModel m = MakeModel();
  const BinaryFiles good = EncodeBinary(m);
  const uint64_t huge = uint64_t{1} << 40;
  struct Case {
    const char* file;
    size_t offset;
  };
  const size_t num_points2d_offset = 8 + 4 + 56 + 4 + m.images[0].name.size() + 1;
  const size_t track_length_offset = 8 + 8 + 24 + 3 + 8;
  for (const Case& c :
       {Case{"cameras.bin", 0}, Case{"images.bin", 0}, Case{"images.bin", num_points2d_offset},
        Case{"points3D.bin", 0}, Case{"points3D.bin", track_length_offset}}) {
    BinaryFiles b = good;
    std::string& data = std::string(c.file) == "cameras.bin"  ? b.cameras
                        : std::string(c.file) == "images.bin" ? b.images
                                                              : b.points;
    Bytes patched;
    patched.Append(data);
    patched.PutAt<uint64_t>(c.offset, huge);
    data = patched.str();
    WriteBinary(dir.path(), b);
    const std::string message =
        ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); });
    EXPECT_NE(message.find(c.file), std::string::npos) << message;
    EXPECT_NE(message.find("1099511627776"), std::string::npos) << message;
    EXPECT_NE(message.find("corrupt count or truncated file"), std::string::npos) << message;
  }
}

TEST(ColmapErrors, TrackReferencesMissingImage) {
  TempDir dir;
  GtModel m = MakeModel();
  m.points[1].track.emplace_back(99, 0);
  WriteBinary(dir.path(), EncodeBinary(m));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}: byte 75: point 101: track element 2 refers to image 99, which "
                        "images.bin does not have",
                        (dir / "points3D.bin").string()));
  fs::remove(dir / "points3D.bin");
  WriteText(dir.path(), EncodeText(m));
  fs::remove(dir / "cameras.bin");
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}:4: point 101: track element 2 refers to image 99, which images.txt "
                        "does not have",
                        (dir / "points3D.txt").string()));
}

TEST(ColmapErrors, TrackPoint2dIndexOutOfRange) {
  for (bool binary : {true, false}) {
    TempDir dir;
    GtModel m = MakeModel();
    m.points[0].track.emplace_back(2, 4);  // image 2 has 4 points2D: 0..3
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    const std::string message =
        ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); });
    EXPECT_NE(message.find("point 100: track element 2 refers to point2D 4 of image 2, which has "
                           "only 4 points2D"),
              std::string::npos)
        << message;
  }
}

TEST(ColmapErrors, TrackAndKeypointsDisagree) {
  TempDir dir;
  GtModel m = MakeModel();
  m.points[0].track.pop_back();  // image 1 point2D 0 says point 100, the track no longer does
  WriteText(dir.path(), EncodeText(m));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}:5 (image 1, point2D 0): refers to 3D point 100, but that point's "
                        "track in points3D.txt does not list it",
                        (dir / "images.txt").string()));
  m = MakeModel();
  m.images[1].keypoints[2].point3d_id = 999;  // and point 300's track lists it
  WriteText(dir.path(), EncodeText(m));
  EXPECT_NE(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); })
                .find("point 300: track element 0 is image 2 point2D 2, but images.txt assigns "
                      "that point2D to point 999"),
            std::string::npos);
  m = MakeModel();
  m.images[0].keypoints[1].point3d_id = 12345;  // no such point at all
  WriteBinary(dir.path(), EncodeBinary(m));
  EXPECT_NE(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); })
                .find("(image 1, point2D 1): refers to 3D point 12345, which points3D.bin does "
                      "not have"),
            std::string::npos);
}

TEST(ColmapErrors, NanCoordinates) {
  for (bool binary : {true, false}) {
    TempDir dir;
    GtModel m = MakeModel();
    m.points[2].xyz.y() = std::numeric_limits<double>::quiet_NaN();
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    const std::string message =
        ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); });
    EXPECT_NE(message.find("point 205 has coordinates (0, nan, 1)"), std::string::npos) << message;
  }
  for (bool binary : {true, false}) {
    TempDir dir;
    GtModel m = MakeModel();
    m.images[1].keypoints[0].x = std::numeric_limits<double>::infinity();
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    EXPECT_NE(ErrorOf([&] {
                ReadReconstruction(dir.path(), SfmFormat::kColmap);
              }).find("image 2: point2D 0 has coordinates (inf, 2)"),
              std::string::npos);
  }
  TempDir dir;
  GtModel m = MakeModel();
  m.images[2].t.z() = std::numeric_limits<double>::quiet_NaN();
  WriteBinary(dir.path(), EncodeBinary(m));
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir.path(), SfmFormat::kColmap);
            }).find("image 7: the translation (0, 0, nan) is not finite"),
            std::string::npos);
}

TEST(ColmapErrors, ImageRefersToMissingCamera) {
  for (bool binary : {true, false}) {
    TempDir dir;
    GtModel m = MakeModel();
    m.images[0].camera_id = 9;
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    const std::string where = binary ? fmt::format("{}: byte 8", (dir / "images.bin").string())
                                     : fmt::format("{}:4", (dir / "images.txt").string());
    EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
              fmt::format("{}: image 1 refers to camera 9, which cameras.{} does not have", where,
                          binary ? "bin" : "txt"));
  }
}

TEST(ColmapErrors, DuplicateIds) {
  for (bool binary : {true, false}) {
    TempDir dir;
    GtModel m = MakeModel();
    m.cameras[3].id = m.cameras[1].id;
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    EXPECT_NE(ErrorOf([&] {
                ReadReconstruction(dir.path(), SfmFormat::kColmap);
              }).find("duplicate camera id 11"),
              std::string::npos);
    m = MakeModel();
    m.images[2].id = 1;
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    EXPECT_NE(ErrorOf([&] {
                ReadReconstruction(dir.path(), SfmFormat::kColmap);
              }).find("duplicate image id 1"),
              std::string::npos);
    m = MakeModel();
    m.points[3].id = 205;
    m.points[3].track.clear();
    m.images[1].keypoints[2].point3d_id = -1;
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    EXPECT_NE(ErrorOf([&] {
                ReadReconstruction(dir.path(), SfmFormat::kColmap);
              }).find("duplicate point3D id 205"),
              std::string::npos);
  }
}

TEST(ColmapErrors, WrongParamCountAndUnknownModel) {
  TempDir dir;
  GtModel m = MakeModel();
  m.cameras[1].params.pop_back();  // PINHOLE with 3
  WriteText(dir.path(), EncodeText(m));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}:5: camera 11: model PINHOLE takes 4 parameters, but 3 are given",
                        (dir / "cameras.txt").string()));
  m = MakeModel();
  m.cameras[0].model = "PINHOLEX";
  WriteText(dir.path(), EncodeText(m));
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir.path(), SfmFormat::kColmap);
            }).find("unknown camera model \"PINHOLEX\""),
            std::string::npos);
  m = MakeModel();
  m.cameras[0].model_id = 42;
  WriteBinary(dir.path(), EncodeBinary(m));
  EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }),
            fmt::format("{}: byte 8 (camera 10): unknown camera model id 42",
                        (dir / "cameras.bin").string()));
}

TEST(ColmapErrors, QuaternionThatCannotBeNormalised) {
  for (bool binary : {true, false}) {
    TempDir dir;
    GtModel m = MakeModel();
    m.images[1].qw = m.images[1].qx = m.images[1].qy = m.images[1].qz = 0;
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    EXPECT_NE(ErrorOf([&] {
                ReadReconstruction(dir.path(), SfmFormat::kColmap);
              }).find("image 2: the rotation quaternion (0, 0, 0, 0) cannot be normalised"),
              std::string::npos);
    m.images[1].qw = std::numeric_limits<double>::quiet_NaN();
    binary ? WriteBinary(dir.path(), EncodeBinary(m)) : WriteText(dir.path(), EncodeText(m));
    EXPECT_NE(ErrorOf([&] {
                ReadReconstruction(dir.path(), SfmFormat::kColmap);
              }).find("cannot be normalised"),
              std::string::npos);
  }
}

// --- Errors: text ------------------------------------------------------------------------------

TEST(ColmapErrors, BadTextLines) {
  TempDir dir;
  const TextFiles good = EncodeText(MakeModel());
  auto expect = [&](const TextFiles& t, const std::string& expected) {
    WriteText(dir.path(), t);
    EXPECT_EQ(ErrorOf([&] { ReadReconstruction(dir.path(), SfmFormat::kColmap); }), expected);
  };
  TextFiles t = good;
  t.cameras.replace(t.cameras.find("11 PINHOLE 641"), 14, "11 PINHOLE abc");
  expect(t, fmt::format("{}:5: cannot parse WIDTH from \"abc\"", (dir / "cameras.txt").string()));
  t = good;
  t.cameras += "13\n";
  expect(t, fmt::format("{}:16: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], got \"13\"",
                        (dir / "cameras.txt").string()));
  t = good;
  t.images.replace(t.images.find("1 2 101"), 7, "1 2");  // POINTS2D of image 2 loses a value
  expect(t, fmt::format("{}:7: image 2: POINTS2D must be X Y POINT3D_ID triples, got 11 values",
                        (dir / "images.txt").string()));
  t = good;
  t.images.resize(t.images.rfind("c.jpg") + 5);  // image 7 without its POINTS2D line
  expect(t, fmt::format("{}:8: image 7: the file ends before its POINTS2D line",
                        (dir / "images.txt").string()));
  t = good;
  t.points.replace(t.points.find("300 -1"), 6, "300 -1x");
  expect(t, fmt::format("{}:6: cannot parse X from \"-1x\"", (dir / "points3D.txt").string()));
  t = good;
  t.points += "400 1 2 3 4 5 6 0.5 1\n";  // odd track
  expect(t, fmt::format("{}:7: expected POINT3D_ID X Y Z R G B ERROR followed by IMAGE_ID "
                        "POINT2D_IDX pairs, got 9 values",
                        (dir / "points3D.txt").string()));
  t = good;
  t.points.replace(t.points.find("255 0 7"), 7, "256 0 7");
  expect(t, fmt::format("{}:3: point 100: colour component 256 is outside 0-255",
                        (dir / "points3D.txt").string()));
}

TEST(ColmapErrors, IncompleteModelDirectory) {
  TempDir dir;
  WriteBinary(dir.path(), EncodeBinary(MakeModel()));
  fs::remove(dir / "images.bin");
  EXPECT_NE(ErrorOf([&] { DetectSfmFormat(dir.path()); })
                .find("an incomplete COLMAP model: it has cameras.bin, points3D.bin but not "
                      "images.bin"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              ReadReconstruction(dir.path(), SfmFormat::kColmap);
            }).find("not a COLMAP model directory"),
            std::string::npos);
}

}  // namespace
}  // namespace geolift::ingest
