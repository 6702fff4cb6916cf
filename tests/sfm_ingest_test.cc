// Ingest of SfM reconstructions and point clouds against a real PostGIS server: synthetic COLMAP
// models with exact ground truth (text and binary), the real Delft lidar and Berlin OpenSfM model,
// and bad inputs that must leave the database as it was.
#include "ingest/sfm_ingest.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <limits>

#include "core/error.h"
#include "ingest/gis.h"
#include "sql/connection.h"
#include "tests/support/pg_test.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

using ingest::SfmIngestOptions;
using ingest::SfmIngestReport;
using testing::SharedDataDir;
using testing::TempDir;
using testing::TestDatabase;

SfmIngestReport Ingest(const TestDatabase& db, SfmIngestOptions options) {
  sql::Connection conn = db.Connect();
  sql::Transaction tx(conn);
  SfmIngestReport report = ingest::IngestSfm(conn, options);
  tx.Commit();
  return report;
}

SfmIngestOptions Options(const fs::path& path, const std::string& name) {
  SfmIngestOptions o;
  o.path = path;
  o.name = name;
  return o;
}

std::string MustFail(const TestDatabase& db, const SfmIngestOptions& options) {
  const std::string before = db.Fingerprint();
  std::string message;
  try {
    Ingest(db, options);
    ADD_FAILURE() << "ingest of " << options.path << " succeeded";
  } catch (const Error& e) {
    message = e.what();
  }
  EXPECT_EQ(db.Fingerprint(), before) << "a failed ingest changed the database: " << message;
  EXPECT_EQ(db.Count("SELECT 1 FROM pg_tables WHERE schemaname = 'geolift' AND tablename ~ "
                     "'^sfm_(points|observations)_'"),
            db.Count("geolift.reconstructions") * 2)
      << "no partition may outlive a failed ingest";
  return message;
}

void WriteBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

synth::SynthScene SmallCampus() {
  synth::SynthOptions o;
  o.seed = 7;
  o.buildings = 6;
  o.cameras = 8;
  o.points_per_building = 200;
  o.ground_points = 300;
  return synth::GenerateSyntheticCampus(o);
}

template <typename T>
void Put(std::string& out, T value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

// COLMAP's binary model of the scene in its SfM frame, written here independently of the readers.
void WriteColmapBinary(const synth::SynthScene& scene, const fs::path& dir) {
  fs::create_directories(dir);
  std::string cameras;
  Put<uint64_t>(cameras, scene.cameras.size());
  for (const auto& c : scene.cameras) {
    Put<uint32_t>(cameras, static_cast<uint32_t>(c.image_id));
    Put<int32_t>(cameras, c.intrinsics.model == synth::CameraModel::kPinhole ? 1 : 2);
    Put<uint64_t>(cameras, static_cast<uint64_t>(c.intrinsics.width_px));
    Put<uint64_t>(cameras, static_cast<uint64_t>(c.intrinsics.height_px));
    for (double p : c.intrinsics.params) Put<double>(cameras, p);
  }
  // 2D points per image, in point2d_index order.
  std::vector<std::vector<std::pair<Eigen::Vector2d, int64_t>>> points2d(scene.cameras.size());
  for (const auto& p : scene.points) {
    for (const auto& o : p.observations) {
      auto& list = points2d[o.camera_index];
      if (list.size() <= static_cast<size_t>(o.point2d_index))
        list.resize(o.point2d_index + 1, {Eigen::Vector2d::Zero(), -1});
      list[o.point2d_index] = {o.pixel, p.point3d_id};
    }
  }
  std::string images;
  Put<uint64_t>(images, scene.cameras.size());
  for (size_t i = 0; i < scene.cameras.size(); ++i) {
    const auto& c = scene.cameras[i];
    Put<uint32_t>(images, static_cast<uint32_t>(c.image_id));
    const auto& q = c.cam_from_sfm.rotation;
    for (double v : {q.w(), q.x(), q.y(), q.z()}) Put<double>(images, v);
    for (int k = 0; k < 3; ++k) Put<double>(images, c.cam_from_sfm.translation[k]);
    Put<uint32_t>(images, static_cast<uint32_t>(c.image_id));
    images += c.name;
    images.push_back('\0');
    Put<uint64_t>(images, points2d[i].size());
    for (const auto& [xy, id] : points2d[i]) {
      Put<double>(images, xy.x());
      Put<double>(images, xy.y());
      Put<int64_t>(images, id);
    }
  }
  std::string points;
  Put<uint64_t>(points, scene.points.size());
  for (const auto& p : scene.points) {
    Put<uint64_t>(points, static_cast<uint64_t>(p.point3d_id));
    for (int k = 0; k < 3; ++k) Put<double>(points, p.xyz_sfm[k]);
    for (uint8_t c : p.rgb) Put<uint8_t>(points, c);
    Put<double>(points, 0.0);
    Put<uint64_t>(points, p.observations.size());
    for (const auto& o : p.observations) {
      Put<uint32_t>(points, static_cast<uint32_t>(scene.cameras[o.camera_index].image_id));
      Put<uint32_t>(points, static_cast<uint32_t>(o.point2d_index));
    }
  }
  WriteBytes(dir / "cameras.bin", cameras);
  WriteBytes(dir / "images.bin", images);
  WriteBytes(dir / "points3D.bin", points);
}

// Checks every stored value against the scene.
void ExpectSceneStored(const TestDatabase& db, const synth::SynthScene& scene,
                       const std::string& name) {
  sql::Connection conn = db.Connect();
  const int64_t id =
      conn.Query("SELECT id FROM geolift.reconstructions WHERE name = $1", name).Int(0, 0);
  sql::Result cams = conn.Query(
      "SELECT camera_id, model, width, height, params::text FROM geolift.sfm_cameras "
      "WHERE recon_id = $1 ORDER BY camera_id",
      id);
  ASSERT_EQ(cams.Rows(), static_cast<int>(scene.cameras.size()));
  for (int i = 0; i < cams.Rows(); ++i) {
    const auto& c = scene.cameras[i];
    EXPECT_EQ(cams.Int(i, 0), c.image_id);
    EXPECT_EQ(cams.Text(i, 1), synth::CameraModelName(c.intrinsics.model));
    EXPECT_EQ(cams.Int(i, 2), c.intrinsics.width_px);
    EXPECT_EQ(cams.Int(i, 3), c.intrinsics.height_px);
    std::string expected = "{";
    for (size_t k = 0; k < c.intrinsics.params.size(); ++k)
      expected += (k ? "," : "") + fmt::format("{}", c.intrinsics.params[k]);
    EXPECT_EQ(cams.Text(i, 4), expected + "}");
  }
  sql::Result ims = conn.Query(
      "SELECT image_id, name, camera_id, qw, qx, qy, qz, tx, ty, tz FROM geolift.sfm_images "
      "WHERE recon_id = $1 ORDER BY image_id",
      id);
  ASSERT_EQ(ims.Rows(), static_cast<int>(scene.cameras.size()));
  for (int i = 0; i < ims.Rows(); ++i) {
    const auto& c = scene.cameras[i];
    EXPECT_EQ(ims.Text(i, 1), c.name);
    const auto& q = c.cam_from_sfm.rotation;
    EXPECT_NEAR(ims.Double(i, 3), q.w(), 1e-15);
    EXPECT_NEAR(ims.Double(i, 4), q.x(), 1e-15);
    EXPECT_NEAR(ims.Double(i, 5), q.y(), 1e-15);
    EXPECT_NEAR(ims.Double(i, 6), q.z(), 1e-15);
    for (int k = 0; k < 3; ++k)
      EXPECT_DOUBLE_EQ(ims.Double(i, 7 + k), c.cam_from_sfm.translation[k]);
  }
  sql::Result pts = conn.Query(
      "SELECT point_id, x, y, z, rgb, track_length FROM geolift.sfm_points "
      "WHERE recon_id = $1 ORDER BY point_id",
      id);
  ASSERT_EQ(pts.Rows(), static_cast<int>(scene.points.size()));
  size_t observations = 0;
  for (int i = 0; i < pts.Rows(); ++i) {
    const auto& p = scene.points[i];
    EXPECT_EQ(pts.Int(i, 0), p.point3d_id);
    for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(pts.Double(i, 1 + k), p.xyz_sfm[k]);
    EXPECT_EQ(pts.Int(i, 4), (p.rgb[0] << 16) | (p.rgb[1] << 8) | p.rgb[2]);
    EXPECT_EQ(pts.Int(i, 5), static_cast<int64_t>(p.observations.size()));
    observations += p.observations.size();
  }
  EXPECT_EQ(
      db.Count("SELECT 1 FROM geolift.sfm_observations WHERE recon_id = " + std::to_string(id)),
      static_cast<int64_t>(observations));
  // Every observation is the scene's pixel of that point in that image.
  const auto& p = scene.points[scene.points.size() / 2];
  for (const auto& o : p.observations) {
    sql::Result r = conn.Query(
        "SELECT x_px, y_px FROM geolift.sfm_observations WHERE recon_id = $1 AND "
        "image_id = $2 AND point2d_idx = $3 AND point_id = $4",
        id, scene.cameras[o.camera_index].image_id, o.point2d_index, p.point3d_id);
    ASSERT_EQ(r.Rows(), 1);
    EXPECT_DOUBLE_EQ(r.Double(0, 0), o.pixel.x());
    EXPECT_DOUBLE_EQ(r.Double(0, 1), o.pixel.y());
  }
  EXPECT_EQ(
      db.Scalar("SELECT crs IS NULL FROM geolift.reconstructions WHERE id = " + std::to_string(id)),
      "t")
      << "an SfM model without --crs stays in its own frame";
}

TEST(SfmIngest, SyntheticColmapTextAndBinaryStoreTheSameExactValues) {
  const synth::SynthScene scene = SmallCampus();
  TempDir dir;
  synth::WriteScene(scene, dir.path(), "test");
  WriteColmapBinary(scene, dir / "sfm_bin");
  TestDatabase db;
  const SfmIngestReport text = Ingest(db, Options(dir / "sfm", "campus_text"));
  EXPECT_EQ(text.format, "colmap");
  EXPECT_EQ(text.points, static_cast<int64_t>(scene.points.size()));
  ExpectSceneStored(db, scene, "campus_text");
  const SfmIngestReport binary = Ingest(db, Options(dir / "sfm_bin", "campus_bin"));
  EXPECT_EQ(binary.images, static_cast<int64_t>(scene.cameras.size()));
  ExpectSceneStored(db, scene, "campus_bin");
  const std::string digest =
      "SELECT md5(string_agg(concat_ws(',', point_id, x, y, z, rgb, track_length), '|' ORDER BY "
      "point_id)) "
      "FROM geolift.sfm_points p JOIN geolift.reconstructions r ON r.id = p.recon_id WHERE r.name "
      "= ";
  EXPECT_EQ(db.Scalar(digest + "'campus_text'"), db.Scalar(digest + "'campus_bin'"));
}

TEST(SfmIngest, SyntheticMapIngestsWithClassesAndHeights) {
  const synth::SynthScene scene = SmallCampus();
  TempDir dir;
  synth::WriteScene(scene, dir.path(), "test");
  TestDatabase db;
  ingest::GisIngestOptions o;
  o.path = dir / "map.geojson";
  o.label_field = "class";
  o.height_field = "height_m";
  sql::Connection conn = db.Connect();
  ingest::IngestGis(conn, o);
  const synth::SceneStats stats = synth::ComputeStats(scene);
  for (const auto& [label, n] : stats.polygons_per_label) {
    EXPECT_EQ(db.Count("SELECT 1 FROM geolift.features f JOIN geolift.labels l ON l.id = "
                       "f.label_id WHERE l.name = '" +
                       label + "'"),
              n)
        << label;
  }
  for (const auto& poly : scene.polygons) {
    if (!poly.height_m) continue;
    EXPECT_EQ(
        std::stod(db.Scalar("SELECT height_m FROM geolift.features WHERE attributes->>'id' = '" +
                            std::to_string(poly.id) + "'")),
        *poly.height_m);
  }
  EXPECT_EQ(db.Scalar("SELECT round(sum(ST_Area(geom))) FROM geolift.features"), "90000")
      << "the site tiles 300 m x 300 m";
}

TEST(SfmIngest, DelftLidarInItsCrs) {
  GEOLIFT_REQUIRE_SHARED_DATA("delft/ahn3_las/ahn3_cropped_2.las");
  const fs::path las = SharedDataDir() / "delft/ahn3_las/ahn3_cropped_2.las";
  TestDatabase db;
  ingest::GisIngestOptions bgt;
  bgt.path = SharedDataDir() / "delft/bgt_sqlite/bgt_pand.sqlite";
  {
    sql::Connection conn = db.Connect();
    ingest::IngestGis(conn, bgt);
  }
  SfmIngestOptions o = Options(las, "ahn3_2");
  o.crs = "EPSG:7415";
  const SfmIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.points, 208432);
  EXPECT_EQ(r.format, "las");
  EXPECT_EQ(*r.crs, "EPSG:7415");
  EXPECT_EQ(db.Count("geolift.sfm_points"), 208432);
  EXPECT_EQ(
      db.Count("SELECT 1 FROM geolift.sfm_points WHERE classification NOT IN (1, 2, 6, 9, 26)"), 0);
  EXPECT_GT(db.Count("SELECT 1 FROM geolift.sfm_points WHERE classification = 6"), 1000)
      << "buildings";
  // The first point, decoded here from the file's own header (scale and offset) and record.
  const std::string bytes = ReadBytes(las);
  uint32_t offset = 0;
  std::memcpy(&offset, bytes.data() + 96, 4);
  double scale[3], origin[3];
  std::memcpy(scale, bytes.data() + 131, 24);
  std::memcpy(origin, bytes.data() + 155, 24);
  int32_t xyz[3];
  std::memcpy(xyz, bytes.data() + offset, 12);
  sql::Connection conn = db.Connect();
  sql::Result first = conn.Exec("SELECT x, y, z FROM geolift.sfm_points WHERE point_id = 0");
  for (int k = 0; k < 3; ++k)
    EXPECT_DOUBLE_EQ(first.Double(0, k), xyz[k] * scale[k] + origin[k]) << k;
  // The stored bounds are the header's (max x, min x, max y, min y, max z, min z at byte 179).
  double header_bounds[6];
  std::memcpy(header_bounds, bytes.data() + 179, 48);
  sql::Result b =
      conn.Exec("SELECT max_x, min_x, max_y, min_y, max_z, min_z FROM geolift.reconstructions");
  for (int k = 0; k < 6; ++k) EXPECT_NEAR(b.Double(0, k), header_bounds[k], 1e-6) << k;
  // And the cloud overlaps the map it belongs to.
  EXPECT_EQ(
      db.Scalar(
          "SELECT ST_Intersects(ST_SetSRID(ST_Extent(f.geom)::geometry, 28992), "
          "ST_MakeEnvelope(r.min_x, r.min_y, r.max_x, r.max_y, 28992)) FROM geolift.features f, "
          "geolift.reconstructions r GROUP BY r.id"),
      "t");
}

TEST(SfmIngest, LidarSetsTheProjectCrsFromItsHorizontalPart) {
  GEOLIFT_REQUIRE_SHARED_DATA("dtcc_minimal/pointcloud.las");
  TestDatabase db;
  SfmIngestOptions o = Options(SharedDataDir() / "delft/ahn3_las/ahn3_cropped_2.las", "ahn3");
  o.crs = "EPSG:7415";
  Ingest(db, o);
  EXPECT_EQ(db.Scalar("SELECT crs FROM geolift.project"), "EPSG:28992");
  EXPECT_EQ(db.Scalar("SELECT origin_x IS NOT NULL FROM geolift.project"), "t");
  // z (NAP heights) is kept as it is: RD New has no vertical axis to transform into.
  EXPECT_EQ(db.Scalar("SELECT min(z) > -20 AND max(z) < 100 FROM geolift.sfm_points"), "t");
}

TEST(SfmIngest, DtccLidarInWebMercator) {
  GEOLIFT_REQUIRE_SHARED_DATA("dtcc_minimal/pointcloud.las");
  TestDatabase db;
  SfmIngestOptions o = Options(SharedDataDir() / "dtcc_minimal/pointcloud.las", "dtcc");
  o.crs = "EPSG:3857";
  const SfmIngestReport r = Ingest(db, o);
  EXPECT_EQ(r.points, 8148);
  EXPECT_EQ(db.Scalar("SELECT crs FROM geolift.project"), "EPSG:3857");
  EXPECT_EQ(db.Count("geolift.sfm_points"), 8148);
}

TEST(SfmIngest, NamesAndContentAreUniqueUnlessReplaced) {
  const synth::SynthScene scene = SmallCampus();
  TempDir dir;
  synth::WriteScene(scene, dir.path(), "test");
  TestDatabase db;
  const SfmIngestReport first = Ingest(db, Options(dir / "sfm", "campus"));
  EXPECT_NE(MustFail(db, Options(dir / "sfm", "campus")).find("exists already"), std::string::npos);
  EXPECT_NE(MustFail(db, Options(dir / "sfm", "other")).find("ingested before as 'campus'"),
            std::string::npos);
  SfmIngestOptions replace = Options(dir / "sfm", "campus");
  replace.replace = true;
  const SfmIngestReport second = Ingest(db, replace);
  EXPECT_EQ(second.replaced_id, first.recon_id);
  EXPECT_EQ(db.Count("geolift.reconstructions"), 1);
  EXPECT_EQ(db.Count("SELECT 1 FROM pg_tables WHERE tablename = 'sfm_points_" +
                     std::to_string(first.recon_id) + "'"),
            0)
      << "the old partition is dropped";
  EXPECT_EQ(db.Count("geolift.sfm_points"), static_cast<int64_t>(scene.points.size()));
  // Deleting by hand in SQL drops the partitions too.
  db.Connect().Exec("DELETE FROM geolift.reconstructions");
  EXPECT_EQ(db.Count("SELECT 1 FROM pg_tables WHERE tablename ~ '^sfm_(points|observations)_'"), 0);
}

TEST(SfmIngest, BerlinOpenSfmKeepsItsReference) {
  GEOLIFT_REQUIRE_SHARED_DATA("berlin_opensfm/reconstruction_example.json");
  TestDatabase db;
  const SfmIngestReport r =
      Ingest(db, Options(SharedDataDir() / "berlin_opensfm/reconstruction_example.json", "berlin"));
  EXPECT_EQ(r.format, "opensfm");
  EXPECT_EQ(r.images, 3);
  EXPECT_EQ(r.points, 1430);
  EXPECT_DOUBLE_EQ(std::stod(db.Scalar("SELECT reference_lat FROM geolift.reconstructions")),
                   52.51896296296295);
  EXPECT_DOUBLE_EQ(std::stod(db.Scalar("SELECT reference_lon FROM geolift.reconstructions")),
                   13.400376851851851);
  EXPECT_EQ(db.Scalar("SELECT model FROM geolift.sfm_cameras"), "RADIAL");
  EXPECT_EQ(db.Scalar("SELECT width || 'x' || height FROM geolift.sfm_cameras"), "3264x2448");
}

TEST(SfmBadInputs, LeaveTheDatabaseAsItWas) {
  const synth::SynthScene scene = SmallCampus();
  TempDir dir;
  synth::WriteScene(scene, dir.path(), "test");
  WriteColmapBinary(scene, dir / "good_bin");
  TestDatabase db;
  Ingest(db, Options(dir / "good_bin", "good"));  // something to preserve

  // Truncated binary files, cut at several places each.
  for (const char* file : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const std::string bytes = ReadBytes(dir / "good_bin" / file);
    for (size_t cut : {size_t(4), size_t(13), bytes.size() / 2, bytes.size() - 1}) {
      const fs::path bad = dir / fmt::format("cut_{}_{}", file, cut);
      fs::create_directories(bad);
      for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"})
        fs::copy_file(dir / "good_bin" / f, bad / f);
      WriteBytes(bad / file, bytes.substr(0, cut));
      const std::string message = MustFail(db, Options(bad, "cut"));
      EXPECT_NE(message.find(file), std::string::npos)
          << file << " cut at " << cut << ": " << message;
    }
  }
  // A count field claiming 2^40 records.
  {
    const fs::path bad = dir / "huge";
    fs::create_directories(bad);
    for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"})
      fs::copy_file(dir / "good_bin" / f, bad / f);
    std::string bytes = ReadBytes(bad / "points3D.bin");
    const uint64_t huge = uint64_t{1} << 40;
    std::memcpy(bytes.data(), &huge, 8);
    WriteBytes(bad / "points3D.bin", bytes);
    MustFail(db, Options(bad, "huge"));
  }
  // points3D.txt whose track names an image that images.txt lacks.
  {
    const fs::path bad = dir / "missing_image";
    fs::create_directories(bad);
    for (const char* f : {"cameras.txt", "images.txt"}) fs::copy_file(dir / "sfm" / f, bad / f);
    WriteBytes(bad / "points3D.txt", "# 3D point list\n1 0.5 0.5 0.5 10 20 30 0.1 999 0 1 0\n");
    const std::string message = MustFail(db, Options(bad, "missing"));
    EXPECT_NE(message.find("999"), std::string::npos) << message;
  }
  // NaN in a point cloud, far into the file (the COPY has begun).
  {
    std::string ply =
        "ply\nformat ascii 1.0\nelement vertex 5000\nproperty float x\nproperty float y\nproperty "
        "float z\nend_header\n";
    for (int i = 0; i < 5000; ++i)
      ply += (i == 4321 ? std::string("nan 1 2\n") : fmt::format("{} 1 2\n", i));
    WriteBytes(dir / "nan.ply", ply);
    const std::string message = MustFail(db, Options(dir / "nan.ply", "nan"));
    EXPECT_NE(message.find("4321"), std::string::npos) << message;
  }
  // Files that are not what their extension says, and an empty directory.
  WriteBytes(dir / "text.las", "this is not a LAS file");
  EXPECT_NE(MustFail(db, Options(dir / "text.las", "x")).find("text.las"), std::string::npos);
  WriteBytes(dir / "garbage.ply", std::string("\x00\x01\x02garbage", 10));
  EXPECT_NE(MustFail(db, Options(dir / "garbage.ply", "x")).find("garbage.ply"), std::string::npos);
  fs::create_directories(dir / "empty");
  EXPECT_NE(MustFail(db, Options(dir / "empty", "x")).find("empty"), std::string::npos);
  EXPECT_EQ(db.Count("geolift.reconstructions"), 1);
}

}  // namespace
}  // namespace geolift
