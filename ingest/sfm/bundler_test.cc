// Bundler v0.3 fixtures with known poses: bundle.out in bundle/, list.txt and the images (PNG and
// JPEG headers only) in the project directory, as Bundler lays them out.
#include <gtest/gtest.h>

#include <cmath>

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

std::string PngHeader(uint32_t width, uint32_t height) {
  Bytes b(/*big_endian=*/true);
  b.Append(std::string("\x89PNG\r\n\x1a\n", 8)).Put<uint32_t>(13).Append("IHDR");
  b.Put<uint32_t>(width).Put<uint32_t>(height).Put<uint8_t>(8).Put<uint8_t>(2).Zeros(3);
  b.Put<uint32_t>(0x12345678);  // CRC, not checked
  return b.str();
}

std::string JpegHeader(uint16_t width, uint16_t height) {
  Bytes b(/*big_endian=*/true);
  b.Put<uint8_t>(0xff).Put<uint8_t>(0xd8);
  b.Put<uint8_t>(0xff)
      .Put<uint8_t>(0xe0)
      .Put<uint16_t>(16)
      .Append(std::string("JFIF\0", 5))
      .Zeros(9);
  b.Put<uint8_t>(0xff).Put<uint8_t>(0xe1).Put<uint16_t>(200).Append("Exif").Zeros(194);
  b.Put<uint8_t>(0xff).Put<uint8_t>(0xdb).Put<uint16_t>(67).Zeros(65);
  b.Put<uint8_t>(0xff).Put<uint8_t>(0xc4).Put<uint16_t>(20).Zeros(18);        // DHT, not a frame
  b.Put<uint8_t>(0xff).Put<uint8_t>(0xc2).Put<uint16_t>(17).Put<uint8_t>(8);  // progressive SOF
  b.Put<uint16_t>(height).Put<uint16_t>(width).Put<uint8_t>(3).Zeros(9);
  b.Put<uint8_t>(0xff).Put<uint8_t>(0xda).Zeros(20);
  return b.str();
}

struct GtCamera {
  double f, k1, k2;
  Eigen::Matrix3d r_colmap;  // cam_from_world in COLMAP's convention
  Eigen::Vector3d t_colmap;
};

struct Fixture {
  std::vector<GtCamera> cameras;  // index 1 unregistered (f = 0)
  std::vector<Eigen::Vector3d> points;
  std::string bundle_out;
  std::string list_txt;
};

// Bundler's own projection (camera looking down -z, y up, origin at the image centre).
Eigen::Vector2d BundlerProject(const GtCamera& c, const Eigen::Vector3d& x) {
  const Eigen::Matrix3d flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
  const Eigen::Matrix3d r = flip * c.r_colmap;
  const Eigen::Vector3d t = flip * c.t_colmap;
  const Eigen::Vector3d p = r * x + t;
  const Eigen::Vector2d n(-p.x() / p.z(), -p.y() / p.z());
  const double r2 = n.squaredNorm();
  return c.f * (1 + c.k1 * r2 + c.k2 * r2 * r2) * n;
}

Fixture MakeFixture() {
  Fixture fx;
  auto rot = [](double x, double y, double z) {
    const Eigen::Vector3d aa(x, y, z);
    return Eigen::AngleAxisd(aa.norm(), aa.normalized()).toRotationMatrix();
  };
  fx.cameras = {
      {700, -0.05, 0.01, rot(0.1, 0.2, -0.05), {0.2, -0.1, 5}},
      {0, 0, 0, Eigen::Matrix3d::Zero(), Eigen::Vector3d::Zero()},
      {900, 0.02, -0.003, rot(-0.2, 0.1, 0.3), {-0.5, 0.3, 6}},
      {650, 0, 0, rot(0.05, -0.3, 0.1), {1, 0, 7}},
  };
  fx.points = {{0.1, 0.2, 0.3}, {-0.5, 0.4, 1.0}, {0.7, -0.6, -0.2}};
  std::string out = "# Bundle file v0.3\n";
  out += fmt::format("{} {}\n", fx.cameras.size(), fx.points.size());
  const Eigen::Matrix3d flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
  for (const GtCamera& c : fx.cameras) {
    out += fmt::format("{} {} {}\n", c.f, c.k1, c.k2);
    const Eigen::Matrix3d r = flip * c.r_colmap;
    const Eigen::Vector3d t = flip * c.t_colmap;
    for (int i = 0; i < 3; ++i) out += fmt::format("{} {} {}\n", r(i, 0), r(i, 1), r(i, 2));
    out += fmt::format("{} {} {}\n", t.x(), t.y(), t.z());
  }
  for (size_t p = 0; p < fx.points.size(); ++p) {
    const Eigen::Vector3d& x = fx.points[p];
    out += fmt::format("{} {} {}\n{} {} {}\n3", x.x(), x.y(), x.z(), 10 * p, 20 * p, 255 - p);
    for (int camera : {0, 2, 3}) {
      const Eigen::Vector2d uv = BundlerProject(fx.cameras[camera], x);
      out += fmt::format(" {} {} {} {}", camera, 10 * p + camera, uv.x(), uv.y());
    }
    out += "\n";
  }
  fx.bundle_out = out;
  fx.list_txt = "a.png 0 700\nskipped.jpg\nb.jpg 0 900\nc.jpg\n\n";
  return fx;
}

void WriteProject(const fs::path& project, const Fixture& fx, bool images = true) {
  WriteFile(project / "bundle" / "bundle.out", fx.bundle_out);
  WriteFile(project / "list.txt", fx.list_txt);
  if (images) {
    WriteFile(project / "a.png", PngHeader(640, 480));
    WriteFile(project / "b.jpg", JpegHeader(800, 600));
  }
}

// COLMAP RADIAL projection with the converted camera and pose.
Eigen::Vector2d ColmapProject(const SfmCamera& c, const SfmImage& image, const Eigen::Vector3d& x) {
  const Eigen::Vector3d xc = image.cam_from_world_rotation * x + image.cam_from_world_translation;
  const double u = xc.x() / xc.z(), v = xc.y() / xc.z(), r2 = u * u + v * v;
  const double d = 1 + c.params[3] * r2 + c.params[4] * r2 * r2;
  return {c.params[0] * d * u + c.params[1], c.params[0] * d * v + c.params[2]};
}

TEST(BundlerReader, KnownPosesProjectToKnownPixels) {
  TempDir dir;
  const Fixture fx = MakeFixture();
  WriteProject(dir.path(), fx);
  EXPECT_EQ(DetectSfmFormat(dir.path()), SfmFormat::kBundler);
  EXPECT_EQ(DetectSfmFormat(dir / "bundle/bundle.out"), SfmFormat::kBundler);
  Reconstruction r = ReadReconstruction(dir.path(), SfmFormat::kAuto);
  EXPECT_EQ(r.format, "bundler");
  EXPECT_EQ(r.source_files, (std::vector<fs::path>{dir / "bundle/bundle.out", dir / "list.txt",
                                                   dir / "a.png", dir / "b.jpg"}));

  // Cameras 0, 2 and 3 are registered; 1 (f = 0) is not.
  ASSERT_EQ(r.images.size(), 3u);
  ASSERT_EQ(r.cameras.size(), 3u);
  const int64_t ids[] = {0, 2, 3};
  const char* names[] = {"a.png", "b.jpg", "c.jpg"};
  const std::optional<int> widths[] = {640, 800, std::nullopt};
  const std::optional<int> heights[] = {480, 600, std::nullopt};
  for (int i = 0; i < 3; ++i) {
    const GtCamera& gt = fx.cameras[ids[i]];
    EXPECT_EQ(r.images[i].image_id, ids[i]);
    EXPECT_EQ(r.images[i].camera_id, ids[i]);
    EXPECT_EQ(r.images[i].name, names[i]);
    EXPECT_TRUE(
        r.images[i].cam_from_world_rotation.toRotationMatrix().isApprox(gt.r_colmap, 1e-14));
    EXPECT_TRUE(r.images[i].cam_from_world_translation.isApprox(gt.t_colmap, 1e-14));
    const SfmCamera& c = r.cameras[i];
    EXPECT_EQ(c.camera_id, ids[i]);
    EXPECT_EQ(c.model, "RADIAL");
    EXPECT_EQ(c.width, widths[i]);
    EXPECT_EQ(c.height, heights[i]);
    const double cx = widths[i] ? *widths[i] / 2.0 : 0, cy = heights[i] ? *heights[i] / 2.0 : 0;
    EXPECT_EQ(c.params, (std::vector<double>{gt.f, cx, cy, gt.k1, gt.k2}));
  }
  // c.jpg is missing: a warning.
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("the size of 1 of 3 registered images is unknown"),
            std::string::npos);

  const std::vector<SfmPoint> points = ReadAllPoints(*r.points);
  ASSERT_EQ(points.size(), 3u);
  ASSERT_EQ(r.observations.size(), 9u);
  for (size_t p = 0; p < 3; ++p) {
    EXPECT_EQ(points[p].point_id, static_cast<int64_t>(p));
    EXPECT_EQ(points[p].xyz, fx.points[p]);
    EXPECT_EQ(points[p].rgb,
              (std::array<uint8_t, 3>{static_cast<uint8_t>(10 * p), static_cast<uint8_t>(20 * p),
                                      static_cast<uint8_t>(255 - p)}));
    EXPECT_EQ(points[p].track_length, 3);
  }
  for (size_t k = 0; k < r.observations.size(); ++k) {
    const SfmObservation& obs = r.observations[k];
    const int i = static_cast<int>(k % 3);  // image index: views are 0, 2, 3 per point
    ASSERT_EQ(obs.image_id, ids[i]);
    EXPECT_EQ(obs.point_id, static_cast<int64_t>(k / 3));
    EXPECT_EQ(obs.point2d_idx, 10 * obs.point_id + obs.image_id);
    // The pixel from Bundler's centred, y-up coordinates ...
    const Eigen::Vector2d uv = BundlerProject(fx.cameras[ids[i]], fx.points[obs.point_id]);
    const double cx = widths[i] ? *widths[i] / 2.0 : 0, cy = heights[i] ? *heights[i] / 2.0 : 0;
    EXPECT_NEAR(obs.x_px, cx + uv.x(), 1e-9);
    EXPECT_NEAR(obs.y_px, cy - uv.y(), 1e-9);
    // ... is where COLMAP's convention projects the point with the converted pose and camera.
    const Eigen::Vector2d px = ColmapProject(r.cameras[i], r.images[i], fx.points[obs.point_id]);
    EXPECT_NEAR(px.x(), obs.x_px, 1e-9);
    EXPECT_NEAR(px.y(), obs.y_px, 1e-9);
  }
}

TEST(BundlerReader, WithoutImagesOrListTxt) {
  TempDir dir;
  const Fixture fx = MakeFixture();
  WriteProject(dir.path(), fx, /*images=*/false);
  Reconstruction r = ReadReconstruction(dir / "bundle/bundle.out", SfmFormat::kBundler);
  for (const SfmCamera& c : r.cameras) {
    EXPECT_FALSE(c.width.has_value());
    EXPECT_EQ(c.params[1], 0);
    EXPECT_EQ(c.params[2], 0);
  }
  // Observations are (x, -y).
  const Eigen::Vector2d uv = BundlerProject(fx.cameras[0], fx.points[0]);
  EXPECT_EQ(r.observations[0].x_px, uv.x());
  EXPECT_EQ(r.observations[0].y_px, -uv.y());
  EXPECT_NE(r.warnings.at(0).find("the size of 3 of 3 registered images is unknown"),
            std::string::npos);

  fs::remove(dir / "list.txt");
  r = ReadReconstruction(dir / "bundle/bundle.out", SfmFormat::kBundler);
  EXPECT_EQ(r.images[1].name, "camera_2");
  EXPECT_EQ(r.source_files, std::vector<fs::path>{dir / "bundle/bundle.out"});
  EXPECT_NE(r.warnings.at(0).find("no list.txt"), std::string::npos);
}

TEST(BundlerErrors, RandomByteChangesNeverCrash) {
  TempDir dir;
  const Fixture fx = MakeFixture();
  WriteProject(dir.path(), fx);
  EXPECT_GT(test::FuzzBytes(dir / "bundle/bundle.out", fx.bundle_out, 500, dir.path(),
                            SfmFormat::kBundler),
            100);
  test::FuzzBytes(dir / "list.txt", fx.list_txt, 100, dir.path(), SfmFormat::kBundler);
  test::FuzzBytes(dir / "b.jpg", JpegHeader(800, 600), 300, dir.path(), SfmFormat::kBundler);
  test::FuzzBytes(dir / "a.png", PngHeader(640, 480), 100, dir.path(), SfmFormat::kBundler);
}

TEST(BundlerErrors, BadFiles) {
  TempDir dir;
  const fs::path path = dir / "bundle.out";
  const std::string p = path.string();
  const Fixture fx = MakeFixture();
  WriteFile(dir / "list.txt", fx.list_txt);
  auto error_for = [&](const std::string& content) {
    WriteFile(path, content);
    return ErrorOf([&] { ReadReconstruction(path, SfmFormat::kBundler); });
  };
  auto replace = [&](std::string from, std::string to) {
    std::string s = fx.bundle_out;
    const size_t at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return s.replace(at, from.size(), to);
  };
  EXPECT_EQ(error_for("#Bundle v0.2\n"),
            p + ": not a Bundler file (it starts with \"#Bundle v0.2\\n\"; a Bundler file starts "
                "with \"# Bundle file v0.3\")");
  // A view in camera 1, which is not registered.
  EXPECT_EQ(error_for(replace("3 0 0 ", "3 1 0 ")),
            p + ":25 (point 0): view 0 refers to camera 1, which is not registered (f = 0)");
  EXPECT_EQ(error_for(replace("3 0 0 ", "3 9 0 ")),
            p + ":25 (point 0): view 0 refers to camera 9, but the file has 4 cameras");
  EXPECT_EQ(error_for(replace("\n0.1 0.2 0.3\n", "\n0.1 nan 0.3\n")),
            p + ":23: a point coordinate is nan");
  EXPECT_EQ(error_for(replace("\n0 0 255\n", "\n0 0.5 255\n")),
            p + ":24: cannot parse a colour component from \"0.5\"");
  EXPECT_EQ(error_for(replace("4 3\n", "4 1099511627776\n")),
            p + ":2: 4 cameras and 1099511627776 points cannot fit in the " +
                std::to_string(fx.bundle_out.size() - 22) + " bytes that follow");
  EXPECT_EQ(error_for(fx.bundle_out.substr(0, fx.bundle_out.rfind(" 3 23 ") + 5)),
            p + ":31: the file ends before a view's x");
  EXPECT_EQ(error_for("# Bundle file v0.3\n1 0\n500 0 0\n2 0 0\n0 1 0\n0 0 1\n0 0 0\n"),
            p + ":3 (camera 0): R is not a rotation matrix");
  WriteFile(dir / "list.txt", "a.png\nb.png\n");
  EXPECT_EQ(error_for(fx.bundle_out),
            (dir / "list.txt").string() + ": names 2 images, but " + p + " has 4 cameras");
}

}  // namespace
}  // namespace geolift::ingest
