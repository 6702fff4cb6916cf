// Resection on a site with two identical buildings (A and B, the same facade 100 m apart): a photo
// of B matches A's points as well as B's, and only the map tells the poses apart.
#include "resect/resection.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "core/error.h"
#include "resect/test_boxes.h"

namespace geolift::resect {
namespace {

constexpr uint8_t kBuilding = 1, kPavement = 3;

using test_scenes::AddBox;

enum class Across { kBuilding, kWall, kNothing };

// Pavement; A (x 0..20) and B (x 100..120), y 0..10, 12 m high. Across the street from A only:
// a building C where the photo's twin position would stand (y -30..-20), or a tall wall between
// that position and A (y -12..-11).
query::RayScene Site(Across across) {
  query::SceneTriangles s;
  s.Add({{-100, -100, 0}, {250, -100, 0}, {250, 100, 0}, {-100, 100, 0}}, {{0, 1, 2}, {0, 2, 3}}, 1,
        kPavement);
  AddBox(s, {0, 0, 0}, {20, 10, 12}, 2, kBuilding);
  AddBox(s, {100, 0, 0}, {120, 10, 12}, 3, kBuilding);
  if (across == Across::kBuilding)
    AddBox(s, {-5, -30, 0}, {25, -20, 10}, 4, kBuilding);
  else if (across == Across::kWall)
    AddBox(s, {-20, -12, 0}, {40, -11, 20}, 4, kBuilding);
  return query::RayScene(s);
}

using test_scenes::Pinhole;

struct Scene {
  ResectionPoints points;
  PhotoFeatures photo;
  Rigid3d photo_pose;
};

// The south facades (y = 0) of A and B carry the same 12 x 8 grid of features; two database
// cameras look at each facade from 5 m away; the photo stands 25 m south of B.
Scene MakeScene(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> byte(0, 80), jitter(-3, 3);
  std::normal_distribution<double> noise_px(0, 0.3);
  Scene s;
  std::vector<uint8_t> grid;
  for (int i = 0; i < 12 * 8 * kSiftDims; ++i) grid.push_back(static_cast<uint8_t>(byte(rng)));
  s.points.camera_centres_local = {{6, -5, 1.6}, {14, -5, 1.6}, {106, -5, 1.6}, {114, -5, 1.6}};
  for (int b = 0; b < 2; ++b) {
    for (int i = 0; i < 12 * 8; ++i) {
      s.points.points_local.emplace_back(100 * b + 2 + 16.0 * (i % 12) / 11, 0,
                                         1 + 10.0 * (i / 12) / 7);
      s.points.descriptors.insert(s.points.descriptors.end(), grid.begin() + i * kSiftDims,
                                  grid.begin() + (i + 1) * kSiftDims);
      s.points.cameras_of_point.push_back({2 * b, 2 * b + 1});
    }
  }
  const Camera camera = Pinhole();
  s.photo_pose = CamFromWorldLookingAt({110, -25, 1.6}, {110, 0, 5});
  for (int i = 0; i < 12 * 8; ++i) {
    const Eigen::Vector3d x = s.photo_pose * s.points.points_local[12 * 8 + i];
    const Eigen::Vector2d px = camera.ImgFromCam(x) + Eigen::Vector2d(noise_px(rng), noise_px(rng));
    s.photo.keypoints_px.push_back(px);
    for (int d = 0; d < kSiftDims; ++d)
      s.photo.descriptors.push_back(
          static_cast<uint8_t>(std::clamp(grid[i * kSiftDims + d] + jitter(rng), 0, 255)));
  }
  return s;
}

TEST(Resection, TheMapPicksTheRightOneOfTwoIdenticalFacades) {
  const Scene s = MakeScene(1);
  const ResectionModel model(s.points, 2);
  ASSERT_EQ(model.ClusterCount(), 2);
  const Camera camera = Pinhole();
  for (const Across across : {Across::kBuilding, Across::kWall}) {
    SCOPED_TRACE(across == Across::kBuilding ? "a building across from A" : "a wall across from A");
    const query::RayScene site = Site(across);
    ResectionOptions no_map;
    no_map.use_gis = false;
    const ResectionResult blind = Resect(model, camera, s.photo, &site, {kBuilding}, no_map);
    ASSERT_EQ(blind.candidates.size(), 2u);
    for (const auto& cand : blind.candidates) {
      ASSERT_TRUE(cand.pose_found) << cand.reason;
      EXPECT_GE(cand.inliers, 90);
      EXPECT_EQ(cand.verdict == "chosen" || cand.verdict == "plausible", true);
    }
    // Without the map the two candidates tie: one of them stands 100 m off, at A's twin spot.
    const double off_a =
        (blind.candidates[0].cam_from_local.Origin() - Eigen::Vector3d(10, -25, 1.6)).norm();
    const double off_b =
        (blind.candidates[1].cam_from_local.Origin() - Eigen::Vector3d(10, -25, 1.6)).norm();
    EXPECT_LT(std::min(off_a, off_b), 0.1);

    const ResectionResult seen = Resect(model, camera, s.photo, &site, {kBuilding}, {});
    ASSERT_TRUE(seen.posed) << seen.reason;
    EXPECT_LT((seen.cam_from_local.Origin() - s.photo_pose.Origin()).norm(), 0.1);
    EXPECT_LT(seen.cam_from_local.rotation.angularDistance(s.photo_pose.rotation), 0.005);
    int rejected = 0;
    for (const auto& cand : seen.candidates) {
      // The poses a period (100 m) along from the clusters' ones stand where no point is seen.
      if (cand.verdict == "chosen" || cand.twin_shift_local) continue;
      ++rejected;
      EXPECT_EQ(cand.verdict,
                across == Across::kBuilding ? "inside_building" : "contradicted by the model")
          << cand.reason;
    }
    EXPECT_EQ(rejected, 1);
  }
}

// Both twin spots plausible, and the ratio test against B's cluster, which sees A's facade as well,
// loses the facade: B's cluster keeps only the 20 unique ground points before B, A's cluster all
// 96 facade matches. On inliers the twin spot before A wins; matched again at each pose against
// what it can see, the true pose has the facade and the ground.
TEST(Resection, GuidedMatchingPicksTheTwinWhoseSurroundingsThePhotoShows) {
  Scene s = MakeScene(3);
  for (size_t p = 0; p < 12 * 8; ++p) s.points.cameras_of_point[p] = {0, 1, 2};
  std::mt19937 rng(4);
  std::uniform_int_distribution<int> byte(0, 80), jitter(-3, 3);
  const Camera camera = Pinhole();
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d x(104 + 12.0 * i / 19, -4.0 - 3.0 * (i % 4), 0);
    std::vector<uint8_t> d(kSiftDims);
    for (auto& b : d) b = static_cast<uint8_t>(byte(rng));
    s.points.points_local.push_back(x);
    s.points.descriptors.insert(s.points.descriptors.end(), d.begin(), d.end());
    s.points.cameras_of_point.push_back({2, 3});
    s.photo.keypoints_px.push_back(camera.ImgFromCam(s.photo_pose * x));
    for (uint8_t b : d)
      s.photo.descriptors.push_back(static_cast<uint8_t>(std::clamp(b + jitter(rng), 0, 255)));
  }
  MatchOptions ratio_test_only;
  ratio_test_only.max_repeats = 1;
  const ResectionModel model(s.points, 2, ratio_test_only);
  const query::RayScene site = Site(Across::kNothing);
  ResectionOptions by_inliers;
  by_inliers.guided_verification = false;
  const ResectionResult blind = Resect(model, camera, s.photo, &site, {kBuilding}, by_inliers);
  ASSERT_TRUE(blind.posed) << blind.reason;
  EXPECT_LT((blind.cam_from_local.Origin() - Eigen::Vector3d(10, -25, 1.6)).norm(), 0.1);
  // Keeping the equally near points of a descriptor (the default matching) gives B's cluster the
  // facade back: then the inliers alone choose right as well.
  const ResectionModel one_to_many(s.points, 2);
  const ResectionResult kept = Resect(one_to_many, camera, s.photo, &site, {kBuilding}, by_inliers);
  ASSERT_TRUE(kept.posed) << kept.reason;
  EXPECT_LT((kept.cam_from_local.Origin() - s.photo_pose.Origin()).norm(), 0.1);
  EXPECT_GE(kept.inliers, 110);

  const ResectionResult guided = Resect(model, camera, s.photo, &site, {kBuilding}, {});
  ASSERT_TRUE(guided.posed) << guided.reason;
  EXPECT_LT((guided.cam_from_local.Origin() - s.photo_pose.Origin()).norm(), 0.1);
  for (const auto& cand : guided.candidates) {
    if (cand.twin_shift_local) {  // periods along beyond A and B, where no facade stands
      EXPECT_NE(cand.verdict, "chosen") << cand.reason;
      continue;
    }
    ASSERT_TRUE(cand.verified_matches) << cand.verdict << ": " << cand.reason;
    const bool at_b = (cand.cam_from_local.Origin() - s.photo_pose.Origin()).norm() < 0.1;
    EXPECT_EQ(*cand.verified_matches, at_b ? 116 : 96) << cand.cluster;
    EXPECT_EQ(cand.verdict, at_b ? "chosen" : "plausible");
  }
}

// Every cluster stands at the twin spot: both clusters see both facades, and the model knows B's
// facade only in part (40 of its 96 features), so RANSAC in each cluster finds the pose before A
// with all 96 inliers, and the true pose before B is no cluster's candidate. The spot before A is
// inside building C; without twin shifts the map can only refuse every candidate. The model's
// points repeat 100 m east (40 pairs of A's and B's points with near descriptors): the pose moved
// by that offset is the true one, which the map finds plausible.
TEST(Resection, TwinShiftsLetTheMapFindThePoseNoClusterStandsAt) {
  const Scene full = MakeScene(5);
  Scene s = full;
  s.points = {};
  s.points.camera_centres_local = full.points.camera_centres_local;
  for (size_t p = 0; p < full.points.points_local.size(); ++p) {
    if (p >= 12 * 8 && (p - 12 * 8) % 12 >= 5) continue;  // B's points of columns 5 to 11
    s.points.points_local.push_back(full.points.points_local[p]);
    const auto* d = full.points.descriptors.data() + p * kSiftDims;
    s.points.descriptors.insert(s.points.descriptors.end(), d, d + kSiftDims);
    s.points.cameras_of_point.push_back({0, 1, 2, 3});
  }
  ASSERT_EQ(s.points.points_local.size(), 96u + 40u);
  const ResectionModel model(s.points, 2);
  const Camera camera = Pinhole();
  const query::RayScene site = Site(Across::kBuilding);
  const Eigen::Vector3d twin_spot(10, -25, 1.6);

  ResectionOptions no_map;
  no_map.use_gis = false;
  const ResectionResult blind = Resect(model, camera, s.photo, &site, {kBuilding}, no_map);
  ASSERT_TRUE(blind.posed) << blind.reason;
  ASSERT_EQ(blind.candidates.size(), 2u) << "no twin shifts without the map";
  for (const auto& cand : blind.candidates) {
    ASSERT_TRUE(cand.pose_found) << cand.reason;
    EXPECT_LT((cand.cam_from_local.Origin() - twin_spot).norm(), 0.1) << cand.cluster;
    EXPECT_GE(cand.inliers, 90);
  }

  ResectionOptions unshifted;
  unshifted.twin_shifts = false;
  const ResectionResult refused = Resect(model, camera, s.photo, &site, {kBuilding}, unshifted);
  EXPECT_FALSE(refused.posed);
  EXPECT_NE(refused.reason.find("no plausible pose"), std::string::npos) << refused.reason;
  for (const auto& cand : refused.candidates) EXPECT_EQ(cand.verdict, "inside_building");

  const ResectionResult seen = Resect(model, camera, s.photo, &site, {kBuilding}, {});
  ASSERT_TRUE(seen.posed) << seen.reason;
  EXPECT_LT((seen.cam_from_local.Origin() - s.photo_pose.Origin()).norm(), 0.1);
  EXPECT_LT(seen.cam_from_local.rotation.angularDistance(s.photo_pose.rotation), 0.005);
  int at_b = 0;
  for (const auto& cand : seen.candidates) {
    if (!cand.twin_shift_local) {
      EXPECT_EQ(cand.verdict, "inside_building") << cand.reason;
      continue;
    }
    if ((*cand.twin_shift_local - Eigen::Vector3d(100, 0, 0)).norm() > 0.05) {
      EXPECT_NE(cand.verdict, "chosen") << cand.reason;  // 100 m west of A, 200 m east, ...
      continue;
    }
    ++at_b;  // both clusters propose the same spot: it is tried once
    EXPECT_EQ(cand.verdict, "chosen") << cand.reason;
  }
  EXPECT_EQ(at_b, 1);
}

TEST(Resection, APriorSkipsFarClustersAndNoMatchesMeansNoPose) {
  const Scene s = MakeScene(2);
  const ResectionModel model(s.points, 2);
  const query::RayScene site = Site(Across::kBuilding);
  ResectionOptions near_b;
  near_b.use_gis = false;
  near_b.prior_local = Eigen::Vector2d(112, -20);
  near_b.prior_radius_m = 50;
  const ResectionResult r = Resect(model, Pinhole(), s.photo, &site, {kBuilding}, near_b);
  ASSERT_TRUE(r.posed);
  EXPECT_LT((r.cam_from_local.Origin() - s.photo_pose.Origin()).norm(), 0.1);
  int skipped = 0;
  for (const auto& cand : r.candidates) skipped += cand.verdict == "too far from the prior";
  EXPECT_EQ(skipped, 1);

  PhotoFeatures blank;
  blank.keypoints_px = {{10, 10}};
  blank.descriptors.assign(kSiftDims, 200);
  const ResectionResult none = Resect(model, Pinhole(), blank, &site, {kBuilding}, {});
  EXPECT_FALSE(none.posed);
  EXPECT_NE(none.reason.find("too few matches"), std::string::npos) << none.reason;
  EXPECT_THROW(Resect(model, Pinhole(), blank, nullptr, {kBuilding}, {}), Error);
}

}  // namespace
}  // namespace geolift::resect
