// The GCP outlier test of AlignWithGcps (externally studentised residuals, AlignOptions) on
// random GCP layouts with a known similarity: how often a blunder-free set loses a GCP, how often
// a 2 m blunder is the GCP dropped, whether the normalised residuals have the spread the test
// assumes, and the case of issue 12 (a far, high-leverage corner among five). Both the 3D path
// (map_z given) and the 2D-plus-gravity path (no map_z; the up direction from cameras and the
// ground plane of a few points).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "ingest/align.h"

namespace geolift::ingest {
namespace {

// Projected map coordinates of the kind a national grid gives (RD New near Delft).
const Eigen::Vector3d kSiteOrigin(85000.0, 445000.0, 0.0);

Sim3d RandomSimilarity(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> log_scale(std::log(0.05), std::log(20.0));
  Sim3d sfm_from_map;
  sfm_from_map.scale = std::exp(log_scale(rng));
  sfm_from_map.rotation =
      Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng)).normalized().matrix();
  sfm_from_map.translation = 50.0 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  return sfm_from_map.Inverse();
}

// What the 2D path needs to level the frame: 8 cameras looking level across the site at eye
// height (their up is the map's +z) and 60 points on the ground.
SfmFrameHints Hints(const Sim3d& map_from_sfm, std::mt19937_64& rng) {
  const Sim3d sfm_from_map = map_from_sfm.Inverse();
  std::uniform_real_distribution<double> across(-150.0, 150.0);
  SfmFrameHints hints;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d centre = kSiteOrigin + Eigen::Vector3d(across(rng), across(rng), 1.6);
    const Eigen::Vector3d target = kSiteOrigin + Eigen::Vector3d(across(rng), across(rng), 1.6);
    hints.cam_from_sfm.push_back(
        TransformPose(CamFromWorldLookingAt(centre, target), sfm_from_map));
  }
  for (int k = 0; k < 60; ++k)
    hints.points_sfm.push_back(sfm_from_map *
                               (kSiteOrigin + Eigen::Vector3d(across(rng), across(rng), 0.0)));
  return hints;
}

// GCPs at exact map positions, clicked with Gaussian error of sigma_m per map coordinate (only
// x and y without heights).
std::vector<Gcp> Clicked(const std::vector<Eigen::Vector3d>& map_points, const Sim3d& map_from_sfm,
                         double sigma_m, bool with_heights, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, sigma_m);
  const Sim3d sfm_from_map = map_from_sfm.Inverse();
  std::vector<Gcp> gcps;
  for (size_t i = 0; i < map_points.size(); ++i) {
    Gcp g;
    g.line = static_cast<int>(i) + 2;
    g.sfm = sfm_from_map * map_points[i];
    g.map_xy = map_points[i].head<2>() + Eigen::Vector2d(normal(rng), normal(rng));
    if (with_heights) g.map_z = map_points[i].z() + normal(rng);
    gcps.push_back(g);
  }
  return gcps;
}

// n corners across a 300 m site, each at the ground or on a roof 6-40 m up.
std::vector<Eigen::Vector3d> RandomLayout(int n, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> across(-150.0, 150.0), roof(6.0, 40.0);
  std::bernoulli_distribution on_roof(0.5);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < n; ++i) {
    points.push_back(kSiteOrigin +
                     Eigen::Vector3d(across(rng), across(rng), on_roof(rng) ? roof(rng) : 0.0));
  }
  return points;
}

// A 2 m blunder in a random direction (horizontal without heights).
void AddBlunder(Gcp& g, bool with_heights, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d direction(normal(rng), normal(rng), with_heights ? normal(rng) : 0.0);
  direction = 2.0 * direction.normalized();
  g.map_xy += direction.head<2>();
  if (with_heights) *g.map_z += direction.z();
}

struct Mode {
  bool with_heights;
  std::optional<double> sigma_m;  // given, or estimated
  std::string Name() const {
    return std::string(with_heights ? "3D" : "2D") +
           (sigma_m ? ", sigma given" : ", sigma estimated");
  }
};
const Mode kModes[] = {{true, 0.05}, {true, std::nullopt}, {false, 0.05}, {false, std::nullopt}};

TEST(GcpOutliers, FiveGoodGcpsAreKeptInAtLeast99PercentOfRandomLayouts) {
  for (const Mode& mode : kModes) {
    std::mt19937_64 rng(20261219);
    AlignOptions options;
    options.gcp_sigma_m = mode.sigma_m;
    int dropped = 0, untested = 0;
    const int trials = 1000;
    for (int t = 0; t < trials; ++t) {
      const Sim3d map_from_sfm = RandomSimilarity(rng);
      const std::vector<Gcp> gcps =
          Clicked(RandomLayout(5, rng), map_from_sfm, 0.05, mode.with_heights, rng);
      const SfmFrameHints hints = mode.with_heights ? SfmFrameHints{} : Hints(map_from_sfm, rng);
      const Alignment a = AlignWithGcps(gcps, hints, options);
      ASSERT_EQ(a.method, mode.with_heights ? "gcp-3d" : "gcp-2d-gravity");
      ASSERT_EQ(a.gcps.size(), 5u);
      dropped += a.dropped_line.has_value();
      for (const GcpResidual& g : a.gcps) untested += !g.normalised_residual.has_value();
    }
    // Every GCP was tested: none passed as fixed by the fit (I - H_ii singular).
    EXPECT_EQ(untested, 0) << mode.Name();
    const double kept_share = 1.0 - static_cast<double>(dropped) / trials;
    std::cout << mode.Name() << ": nothing dropped in " << 100 * kept_share << "% of " << trials
              << " layouts\n";
    EXPECT_GE(kept_share, 0.99) << mode.Name();
  }
}

TEST(GcpOutliers, A2MetreBlunderAmongSixOrMoreIsTheGcpDroppedInAtLeast95Percent) {
  for (const Mode& mode : kModes) {
    for (int n : {6, 10}) {
      std::mt19937_64 rng(7 + n);
      AlignOptions options;
      options.gcp_sigma_m = mode.sigma_m;
      int right = 0, wrong = 0;
      const int trials = 1000;
      for (int t = 0; t < trials; ++t) {
        const Sim3d map_from_sfm = RandomSimilarity(rng);
        std::vector<Gcp> gcps =
            Clicked(RandomLayout(n, rng), map_from_sfm, 0.05, mode.with_heights, rng);
        const size_t blunder = std::uniform_int_distribution<size_t>(0, n - 1)(rng);
        AddBlunder(gcps[blunder], mode.with_heights, rng);
        const SfmFrameHints hints = mode.with_heights ? SfmFrameHints{} : Hints(map_from_sfm, rng);
        const Alignment a = AlignWithGcps(gcps, hints, options);
        if (a.dropped_line) (*a.dropped_line == gcps[blunder].line ? right : wrong) += 1;
      }
      std::cout << mode.Name() << ", " << n << " GCPs, one 2 m off: the blunder dropped in "
                << 100.0 * right / trials << "%, another GCP in " << 100.0 * wrong / trials
                << "%\n";
      EXPECT_GE(right, 0.95 * trials) << mode.Name() << ", " << n << " GCPs";
    }
  }
}

// With sigma given, T_i / d of a good GCP has mean 1 and P(p < 0.05) = 0.05 exactly for a linear
// model; a test that ignored the leverage (the residual's spread sigma^2 (I - H_ii)) would see
// residuals too small: mean (n d - p) / (n d) = 8/15 for five GCPs in 3D.
TEST(GcpOutliers, NormalisedResidualsHaveTheSpreadTheTestAssumes) {
  for (const Mode& mode : {kModes[0], kModes[2]}) {
    std::mt19937_64 rng(99);
    AlignOptions options;
    options.gcp_sigma_m = mode.sigma_m;
    double sum_squares = 0;
    int count = 0, significant = 0;
    const int trials = 1000;
    for (int t = 0; t < trials; ++t) {
      const Sim3d map_from_sfm = RandomSimilarity(rng);
      const std::vector<Gcp> gcps =
          Clicked(RandomLayout(5, rng), map_from_sfm, 0.05, mode.with_heights, rng);
      const SfmFrameHints hints = mode.with_heights ? SfmFrameHints{} : Hints(map_from_sfm, rng);
      const Alignment a = AlignWithGcps(gcps, hints, options);
      if (a.dropped_line) continue;
      double trace = 0;
      for (const GcpResidual& g : a.gcps) {
        ASSERT_TRUE(g.normalised_residual && g.p_value);
        sum_squares += *g.normalised_residual * *g.normalised_residual;
        significant += *g.p_value < 0.05;
        trace += g.leverage;
        ++count;
      }
      // The leverages of a fit sum to its number of parameters: trace(H) = p.
      ASSERT_NEAR(trace * (mode.with_heights ? 3 : 2), mode.with_heights ? 7 : 4, 1e-6);
    }
    // Sampling spread over 1,000 layouts: about 0.03 and 0.005 (over 20,000 layouts, two seeds:
    // 0.987-0.995 and 0.048-0.049); ignoring the leverage would give 0.53 (3D) and 0.6 (2D).
    std::cout << mode.Name() << ": mean T/d " << sum_squares / count << ", share with p < 0.05 "
              << static_cast<double>(significant) / count << "\n";
    EXPECT_NEAR(sum_squares / count, 1.0, 0.08) << mode.Name();
    EXPECT_NEAR(static_cast<double>(significant) / count, 0.05, 0.015) << mode.Name();
  }
}

// The rule this test replaced: the GCP whose residual, with the fit to the others, exceeds 5x
// the others' RMS and 0.25 m (3D only: kept here to show the layout below is the one it failed).
std::optional<size_t> OldLeaveOneOutRule(const std::vector<Gcp>& gcps) {
  std::optional<size_t> worst;
  double worst_ratio = 0;
  for (size_t i = 0; i < gcps.size(); ++i) {
    std::vector<Eigen::Vector3d> src, dst;
    for (size_t j = 0; j < gcps.size(); ++j) {
      if (j == i) continue;
      src.push_back(gcps[j].sfm);
      dst.emplace_back(gcps[j].map_xy.x(), gcps[j].map_xy.y(), *gcps[j].map_z);
    }
    const Sim3d fit = EstimateSim3(src, dst);
    double sum2 = 0;
    for (size_t k = 0; k < src.size(); ++k) sum2 += (fit * src[k] - dst[k]).squaredNorm();
    const double rest = std::sqrt(sum2 / src.size());
    const Eigen::Vector3d map(gcps[i].map_xy.x(), gcps[i].map_xy.y(), *gcps[i].map_z);
    const double residual = (fit * gcps[i].sfm - map).norm();
    if (residual > 0.25 && residual > 5 * rest && residual / rest > worst_ratio) {
      worst = i;
      worst_ratio = residual / rest;
    }
  }
  return worst;
}

// Issue 12: five ground-level corners, four of a block near the middle of the site and one at its
// edge. The far corner's leave-one-out residual is large by nature (its position extrapolates
// the other four's fit); the old rule dropped it. Over 500 click draws, at 5 cm and at 1 m click
// error, sigma given or estimated, it is not dropped (the test's rate for any GCP is alpha,
// 0.1%: measured 18-22 in 20,000 draws), and keeping it gives a fit as good at the edge as the
// leverage predicts.
TEST(GcpOutliers, AFarGoodCornerAmongFiveIsNotDropped) {
  const std::vector<Eigen::Vector3d> corners = {
      kSiteOrigin + Eigen::Vector3d(0, 0, 0), kSiteOrigin + Eigen::Vector3d(45, 0, 0),
      kSiteOrigin + Eigen::Vector3d(45, 30, 0), kSiteOrigin + Eigen::Vector3d(0, 30, 0),
      kSiteOrigin + Eigen::Vector3d(260, 150, 0)};
  const Eigen::Vector3d edge = corners[4];
  const int draws = 500;
  {
    std::mt19937_64 rng(12);
    int old_far = 0;
    for (int t = 0; t < draws; ++t) {
      const Sim3d map_from_sfm = RandomSimilarity(rng);
      old_far += OldLeaveOneOutRule(Clicked(corners, map_from_sfm, 0.05, true, rng)) == 4u;
    }
    std::cout << "the old rule drops the far corner in " << 100.0 * old_far / draws << "%\n";
    EXPECT_GT(old_far, draws / 10) << "the layout reproduces the issue";
  }
  for (const bool with_heights : {true, false}) {
    for (const double sigma_m : {0.05, 1.0}) {
      for (const bool given : {true, false}) {
        const std::string what = std::string(with_heights ? "3D" : "2D") + ", click error " +
                                 std::to_string(sigma_m) + (given ? " (given)" : " (estimated)");
        std::mt19937_64 rng(12);
        AlignOptions options;
        if (given) options.gcp_sigma_m = sigma_m;
        int dropped = 0, far_dropped = 0;
        double sum_edge_error2 = 0, sum_far_leverage = 0;
        for (int t = 0; t < draws; ++t) {
          const Sim3d map_from_sfm = RandomSimilarity(rng);
          const std::vector<Gcp> gcps = Clicked(corners, map_from_sfm, sigma_m, with_heights, rng);
          const SfmFrameHints hints = with_heights ? SfmFrameHints{} : Hints(map_from_sfm, rng);
          const Alignment a = AlignWithGcps(gcps, hints, options);
          dropped += a.dropped_line.has_value();
          far_dropped += a.dropped_line == gcps[4].line;
          if (a.dropped_line) continue;
          // The far corner is tested (not skipped as fixed by the fit) and passes.
          ASSERT_TRUE(a.gcps[4].normalised_residual.has_value()) << what;
          // The far corner has the highest leverage, by far.
          for (int i = 0; i < 4; ++i) ASSERT_GT(a.gcps[4].leverage, a.gcps[i].leverage);
          sum_far_leverage += a.gcps[4].leverage;
          const Eigen::Vector3d estimated = a.map_from_sfm * (map_from_sfm.Inverse() * edge);
          const Eigen::Vector3d error = estimated - edge;
          sum_edge_error2 += with_heights ? error.squaredNorm() : error.head<2>().squaredNorm();
        }
        EXPECT_EQ(far_dropped, 0) << what;
        EXPECT_LE(dropped, 2) << what;
        // Keeping all five, the edge is off by sigma * sqrt(trace H_ii) = sigma sqrt(d h) on
        // average (the corner's own prediction covariance, sigma^2 H_ii).
        const int d = with_heights ? 3 : 2;
        const int kept = draws - dropped;
        const double rms_edge_error = std::sqrt(sum_edge_error2 / kept);
        const double predicted = sigma_m * std::sqrt(d * sum_far_leverage / kept);
        std::cout << what << ": far corner leverage " << sum_far_leverage / kept
                  << ", RMS error there " << rms_edge_error << " m (predicted " << predicted
                  << " m)\n";
        EXPECT_NEAR(rms_edge_error, predicted, 0.15 * predicted) << what;
      }
    }
  }
}

TEST(GcpOutliers, TheReportDescribesTheTest) {
  std::mt19937_64 rng(5);
  const Sim3d map_from_sfm = RandomSimilarity(rng);
  std::vector<Gcp> gcps = Clicked(RandomLayout(8, rng), map_from_sfm, 0.05, true, rng);
  *gcps[3].map_z += 3.0;
  const Alignment estimated = AlignWithGcps(gcps, {}, {});
  ASSERT_EQ(estimated.dropped_line, gcps[3].line);
  const nlohmann::json& test = estimated.details["gcp_test"];
  EXPECT_EQ(test["sigma_source"], "estimated");
  EXPECT_EQ(test["distribution"], "F(3,14)");  // (8 - 1) * 3 - 7 coordinates left without one
  EXPECT_EQ(test["gcps_tested"], 8);
  EXPECT_DOUBLE_EQ(test["per_gcp_alpha"].get<double>(), 0.001 / 8);
  EXPECT_GT(*estimated.gcps[3].normalised_residual,
            test["critical_normalised_residual"].get<double>());
  EXPECT_FALSE(estimated.gcps[3].used);
  EXPECT_EQ(test["after_drop"]["distribution"], "F(3,11)");
  // After the drop the estimate is the clicks' accuracy again.
  EXPECT_NEAR(test["after_drop"]["sigma_m"].get<double>(), 0.05, 0.03);

  AlignOptions given;
  given.gcp_sigma_m = 0.05;
  const Alignment with_sigma = AlignWithGcps(gcps, {}, given);
  EXPECT_EQ(with_sigma.details["gcp_test"]["sigma_source"], "given");
  EXPECT_EQ(with_sigma.details["gcp_test"]["distribution"], "chi-square(3)");
  EXPECT_EQ(with_sigma.dropped_line, gcps[3].line);

  // Three GCPs: nothing left to estimate sigma from, and nothing dropped.
  const std::vector<Gcp> three(gcps.begin(), gcps.begin() + 3);
  const Alignment few = AlignWithGcps(three, {}, {});
  EXPECT_EQ(few.details["gcp_test"]["sigma_source"], "default");
  EXPECT_FALSE(few.details["gcp_test"]["searched"].get<bool>());
  EXPECT_FALSE(few.dropped_line.has_value());
}

// Only one GCP is dropped (the worst); a second blunder is named in a warning, and its
// normalised residual in the final fit shows it.
TEST(GcpOutliers, ASecondBlunderIsNamedInAWarning) {
  std::mt19937_64 rng(31);
  const Sim3d map_from_sfm = RandomSimilarity(rng);
  std::vector<Gcp> gcps = Clicked(RandomLayout(10, rng), map_from_sfm, 0.05, true, rng);
  gcps[2].map_xy.x() += 4.0;
  *gcps[7].map_z -= 3.0;
  AlignOptions options;
  options.gcp_sigma_m = 0.05;
  const Alignment a = AlignWithGcps(gcps, {}, options);
  ASSERT_EQ(a.dropped_line, gcps[2].line);
  const double critical =
      a.details["gcp_test"]["after_drop"]["critical_normalised_residual"].get<double>();
  EXPECT_GT(*a.gcps[7].normalised_residual, critical);
  ASSERT_EQ(a.warnings.size(), 1u);
  EXPECT_NE(a.warnings[0].find(fmt::format("the GCP on line {} is also off", gcps[7].line)),
            std::string::npos)
      << a.warnings[0];
}

TEST(GcpOutliers, ABadSigmaOrSignificanceIsRefused) {
  AlignOptions o;
  o.gcp_sigma_m = 0.0;
  EXPECT_THROW(o.Check(), Error);
  o.gcp_sigma_m = 0.05;
  o.outlier_alpha = 1.5;
  EXPECT_THROW(o.Check(), Error);
}

}  // namespace
}  // namespace geolift::ingest
