// Alignment on synthetic reconstructions with a known similarity (tests/synth), with and without
// noise, 3D and 2D-plus-gravity, including an upside-down SfM frame, and the degenerate inputs.
#include "ingest/align.h"

#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "core/error.h"
#include "tests/synth/synthetic_campus.h"

namespace fs = std::filesystem;

namespace geolift::ingest {
namespace {

fs::path TempFile(const std::string& name, const std::string& text) {
  const fs::path dir =
      fs::temp_directory_path() / ("geolift-align-test-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path path = dir / name;
  std::ofstream(path) << text;
  return path;
}

synth::SynthScene Scene(uint64_t seed, double point_noise_m,
                        std::optional<synth::Similarity3> sfm_from_map = {}) {
  synth::SynthOptions o;
  o.seed = seed;
  o.buildings = 8;
  o.cameras = 12;
  o.points_per_building = 300;
  o.ground_points = 800;
  o.point_noise_sigma_m = point_noise_m;
  o.sfm_from_map = sfm_from_map;
  return synth::GenerateSyntheticCampus(o);
}

SfmFrameHints Hints(const synth::SynthScene& scene) {
  SfmFrameHints h;
  for (const auto& c : scene.cameras) {
    Rigid3d pose;
    pose.rotation = c.cam_from_sfm.rotation;
    pose.translation = c.cam_from_sfm.translation;
    h.cam_from_sfm.push_back(pose);
  }
  for (const auto& p : scene.points) h.points_sfm.push_back(p.xyz_sfm);
  return h;
}

// GCPs from the scene's own file, with Gaussian noise of `sigma_m` on the map coordinates.
std::vector<Gcp> Gcps(const synth::SynthScene& scene, double sigma_m, bool with_heights,
                      uint64_t seed = 1) {
  std::vector<Gcp> gcps = ReadGcpCsv(TempFile("gcp.csv", synth::GcpCsv(scene)));
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (Gcp& g : gcps) {
    g.map_xy += sigma_m * Eigen::Vector2d(noise(rng), noise(rng));
    if (with_heights) {
      *g.map_z += sigma_m * noise(rng);
    } else {
      g.map_z.reset();
    }
  }
  return gcps;
}

// The largest distance, over every scene point, between where the estimate and the truth put it.
double WorstDisplacement(const synth::SynthScene& scene, const Sim3d& estimate) {
  double worst = 0;
  for (const auto& p : scene.points) {
    const Eigen::Vector3d truth = scene.map_from_sfm.Apply(p.xyz_sfm);
    worst = std::max(worst, (estimate * p.xyz_sfm - truth).norm());
  }
  return worst;
}

synth::Similarity3 UpsideDown() {
  synth::Similarity3 s;
  s.scale = 0.37;
  s.rotation = (Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()) *
                Eigen::AngleAxisd(0.65, Eigen::Vector3d::UnitZ()))
                   .toRotationMatrix();
  s.translation = {1.0e5, -2.0e5, 3.0e4};
  return s;
}

TEST(Align, ThreeDimensionalGcpsRecoverTheSimilarityExactlyWithoutNoise) {
  for (uint64_t seed : {1, 2, 3}) {
    const synth::SynthScene scene = Scene(seed, 0.0);
    const Alignment a = AlignWithGcps(Gcps(scene, 0.0, true), Hints(scene), {});
    EXPECT_EQ(a.method, "gcp-3d");
    EXPECT_NEAR(a.map_from_sfm.scale, scene.map_from_sfm.scale, 1e-9 * scene.map_from_sfm.scale);
    EXPECT_LT(WorstDisplacement(scene, a.map_from_sfm), 1e-6) << "seed " << seed;
    EXPECT_LT(a.rms_m, 1e-6);
    EXPECT_FALSE(a.dropped_line.has_value());
  }
}

TEST(Align, ThreeDimensionalGcpsWithNoiseStayWithinTheBound) {
  // sigma = 5 cm per map coordinate on ~100 GCPs spread over ~300 m: least squares leaves about
  // sigma/sqrt(N) = 5 mm of translation and 5e-5 rad of rotation and relative scale, i.e. under
  // 2 cm anywhere on the site at 3 sigma; the test allows 5 cm.
  const synth::SynthScene scene = Scene(4, 0.0);
  const Alignment a = AlignWithGcps(Gcps(scene, 0.05, true), Hints(scene), {});
  EXPECT_LT(WorstDisplacement(scene, a.map_from_sfm), 0.05);
  EXPECT_NEAR(a.rms_m, 0.05 * std::sqrt(3.0), 0.02) << "the residual RMS reflects the noise";
  EXPECT_FALSE(a.dropped_line.has_value()) << "noise alone is not an outlier";
}

TEST(Align, TwoDimensionalGcpsWithGravityRecoverTheSimilarity) {
  const synth::SynthScene scene = Scene(5, 0.0);
  const Alignment a = AlignWithGcps(Gcps(scene, 0.0, false), Hints(scene), {});
  EXPECT_EQ(a.method, "gcp-2d-gravity");
  EXPECT_EQ(a.details["up_used"], "ground plane");
  EXPECT_EQ(a.details["vertical_from"], "ground plane");
  EXPECT_LT(WorstDisplacement(scene, a.map_from_sfm), 1e-6);
}

TEST(Align, TwoDimensionalGcpsAndNoisyPointsInAnUpsideDownFrame) {
  // Point noise 2 cm (map metres) on ~700 ground points fixes the tilt to ~1e-5 rad and the ground
  // height to ~1 mm; GCP noise 5 cm on ~50 distinct corners leaves ~1e-4 rad of heading and
  // relative scale, i.e. ~2 cm at 150 m: the bound is 6 cm.
  const synth::SynthScene scene = Scene(6, 0.02, UpsideDown());
  const Alignment a = AlignWithGcps(Gcps(scene, 0.05, false), Hints(scene), {});
  EXPECT_EQ(a.details["up_used"], "ground plane");
  EXPECT_LT(a.details["ground_plane"]["angle_to_camera_up_deg"].get<double>(), 10.0);
  EXPECT_LT(WorstDisplacement(scene, a.map_from_sfm), 0.06);
  // The up direction really was flipped: the SfM z axis points down in the map.
  EXPECT_LT((a.map_from_sfm.rotation * Eigen::Vector3d::UnitZ()).z(), -0.9);
}

TEST(Align, WithoutPointsTheCamerasPlaceTheFrame) {
  const synth::SynthScene scene = Scene(7, 0.0);
  SfmFrameHints hints = Hints(scene);
  hints.points_sfm.clear();
  const Alignment a = AlignWithGcps(Gcps(scene, 0.0, false), hints, {});
  EXPECT_EQ(a.details["up_used"], "cameras");
  EXPECT_FALSE(a.warnings.empty());
  // The cameras' mean up is off by their tilts (up to 8 degrees, a few on average) and the height
  // by their eye height spread: metres, not centimetres, over the site. Still the right way up.
  EXPECT_LT(WorstDisplacement(scene, a.map_from_sfm), 30.0);
  EXPECT_GT((a.map_from_sfm.rotation * scene.map_from_sfm.Inverse().rotation.col(2)).z(), 0.98);
}

TEST(Align, OneGrossOutlierIsFoundAndDropped) {
  const synth::SynthScene scene = Scene(8, 0.0);
  for (bool heights : {true, false}) {
    std::vector<Gcp> gcps = Gcps(scene, 0.01, heights);
    gcps[7].map_xy += Eigen::Vector2d(12.0, -9.0);  // a mistyped corner, 15 m off
    const Alignment a = AlignWithGcps(gcps, Hints(scene), {});
    ASSERT_TRUE(a.dropped_line.has_value()) << "heights " << heights;
    EXPECT_EQ(*a.dropped_line, gcps[7].line);
    EXPECT_LT(a.rms_m, 0.03);
    EXPECT_GT(a.gcps[7].residual_m.norm(), 10.0) << "the report shows how far off it was";
    EXPECT_FALSE(a.gcps[7].used);
    EXPECT_LT(WorstDisplacement(scene, a.map_from_sfm), 0.05);
  }
}

TEST(Align, DegenerateGcpsAreRefusedWithTheReason) {
  const synth::SynthScene scene = Scene(9, 0.0);
  const std::vector<Gcp> all = Gcps(scene, 0.0, true);
  auto message = [&](const std::vector<Gcp>& g) {
    try {
      AlignWithGcps(g, Hints(scene), {});
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message({all[0], all[1]}).find("at least 3"), std::string::npos);
  std::vector<Gcp> collinear;
  for (int i = 0; i < 5; ++i) {
    Gcp g = all[0];
    g.line = 10 + i;
    g.sfm = all[0].sfm + i * (all[1].sfm - all[0].sfm);
    const Eigen::Vector3d m = scene.map_from_sfm.Apply(g.sfm);
    g.map_xy = m.head<2>();
    g.map_z = m.z();
    collinear.push_back(g);
  }
  EXPECT_NE(message(collinear).find("collinear"), std::string::npos) << message(collinear);
  std::vector<Gcp> duplicated = {all[0], all[1], all[2], all[1]};
  duplicated[3].line = 99;
  EXPECT_NE(message(duplicated).find("duplicated"), std::string::npos) << message(duplicated);
}

TEST(Align, GcpFileErrorsNameTheLine) {
  auto message = [](const std::string& text) {
    try {
      ReadGcpCsv(TempFile("bad.csv", text));
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string header = "sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n";
  EXPECT_NE(
      message(header + "1,2,3,4,5,6\n1,2,x,4,5,6\n").find("bad.csv:3: sfm_z 'x' is not a number"),
      std::string::npos)
      << message(header + "1,2,3,4,5,6\n1,2,x,4,5,6\n");
  EXPECT_NE(message(header + "1,2,3,4\n").find("bad.csv:2: expected at least 6"),
            std::string::npos);
  EXPECT_NE(message(header + "1,2,nan,4,5,6\n").find("bad.csv:2: sfm_z is not finite"),
            std::string::npos);
  EXPECT_NE(
      message(header + "1,2,3,4,5,6\n1,2,3,4,5,\n").find("give heights on every row or on none"),
      std::string::npos);
  EXPECT_NE(message("a,b,c\n1,2,3\n").find("no column sfm_x"), std::string::npos);
  EXPECT_NE(message("").find("empty"), std::string::npos);
  // Columns in another order, extra columns, blank lines and comments are fine.
  const std::vector<Gcp> g = ReadGcpCsv(
      TempFile("ok.csv", "# corners\nid,map_z,map_y,map_x,sfm_z,sfm_y,sfm_x\n\nA,6,5,4,3,2,1\n"));
  ASSERT_EQ(g.size(), 1u);
  EXPECT_EQ(g[0].line, 4);
  EXPECT_EQ(g[0].sfm, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(*g[0].map_z, 6);
}

TEST(Align, GroundPlaneIgnoresFacadesAndOutliers) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-50, 50);
  std::vector<Eigen::Vector3d> points;
  const Eigen::Vector3d normal = Eigen::Vector3d(0.1, -0.2, 1).normalized();
  const Eigen::Vector3d a = normal.unitOrthogonal(), b = normal.cross(a);
  for (int i = 0; i < 500; ++i) points.push_back(u(rng) * a + u(rng) * b + 3.0 * normal);  // ground
  for (int i = 0; i < 800; ++i)
    points.push_back(20 * a + u(rng) * b + (std::abs(u(rng)) / 2 + 3.0) * normal);  // a facade
  for (int i = 0; i < 100; ++i) points.emplace_back(u(rng), u(rng), u(rng));        // clutter
  const auto plane = FitGroundPlane(points, Eigen::Vector3d::UnitZ());
  ASSERT_TRUE(plane.has_value());
  EXPECT_LT((plane->normal - normal).norm(), 1e-9);
  EXPECT_NEAR(plane->offset, 3.0, 1e-9);
}

}  // namespace
}  // namespace geolift::ingest
