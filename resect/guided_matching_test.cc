// Guided matching at a known pose: a wall 20 m in front of the camera, points on it and behind
// it, keypoints where they project; which keypoints match which points is known exactly.
#include "resect/guided_matching.h"

#include <gtest/gtest.h>

#include <map>
#include <random>

#include "core/error.h"
#include "resect/test_boxes.h"

namespace geolift::resect {
namespace {

using test_scenes::Pinhole;

struct Fixture {
  Camera camera = Pinhole();
  Rigid3d pose = CamFromWorldLookingAt({10, -20, 1.6}, {10, 0, 1.6});
  query::ContextMaps maps;
  ResectionPoints points;
  PhotoFeatures photo;
  std::mt19937 rng{7};

  Fixture() {
    // A 12 m high wall block from y = 0 to 10, seen square on from 20 m.
    query::SceneTriangles s;
    test_scenes::AddBox(s, {0, 0, 0}, {20, 10, 12}, 1, 1);
    const query::RayScene scene(s);
    scene.Render(query::PixelRays(camera), pose, maps);
  }
  std::vector<uint8_t> RandomDescriptor() {
    std::uniform_int_distribution<int> byte(0, 80);
    std::vector<uint8_t> d(kSiftDims);
    for (auto& b : d) b = static_cast<uint8_t>(byte(rng));
    return d;
  }
  int AddPoint(const Eigen::Vector3d& x, const std::vector<uint8_t>& d) {
    points.points_local.push_back(x);
    points.descriptors.insert(points.descriptors.end(), d.begin(), d.end());
    points.cameras_of_point.push_back({});
    return static_cast<int>(points.points_local.size()) - 1;
  }
  int AddKeypoint(const Eigen::Vector2d& px, const std::vector<uint8_t>& d) {
    photo.keypoints_px.push_back(px);
    photo.descriptors.insert(photo.descriptors.end(), d.begin(), d.end());
    return static_cast<int>(photo.keypoints_px.size()) - 1;
  }
  Eigen::Vector2d Project(const Eigen::Vector3d& x) const { return camera.ImgFromCam(pose * x); }
  std::map<int, int> Match(const GuidedMatchOptions& options = {}) const {
    const GuidedMatches g = MatchGuided(points, camera, pose, photo, {&maps, 1.0}, options);
    EXPECT_EQ(g.keypoints.size(), g.points.size());
    std::map<int, int> point_of;
    for (size_t i = 0; i < g.keypoints.size(); ++i) point_of[g.keypoints[i]] = g.points[i];
    return point_of;
  }
};

TEST(GuidedMatching, MatchesVisiblePointsNearTheirProjectionsOnly) {
  Fixture f;
  std::map<int, int> want;
  // On the wall's face: seen, matched (keypoints 2 px off their projection).
  for (int i = 0; i < 5; ++i) {
    const auto d = f.RandomDescriptor();
    const int p = f.AddPoint({4.0 + 3 * i, 0, 2.0 + i}, d);
    want[f.AddKeypoint(f.Project(f.points.points_local[p]) + Eigen::Vector2d(2, 0), d)] = p;
  }
  // Behind the wall (inside the block, 5 m back): hidden, however well it matches.
  {
    const auto d = f.RandomDescriptor();
    const int p = f.AddPoint({10, 5, 3}, d);
    f.AddKeypoint(f.Project(f.points.points_local[p]), d);
  }
  // Behind the camera, and outside the image: never candidates.
  {
    const auto d = f.RandomDescriptor();
    f.AddPoint({10, -30, 1.6}, d);
    f.AddKeypoint({320, 240}, d);
    f.AddPoint({60, 0, 2}, d);
  }
  // A keypoint 10 px from the projection of its point: outside the 6 px window.
  {
    const auto d = f.RandomDescriptor();
    const int p = f.AddPoint({2, 0, 8}, d);
    f.AddKeypoint(f.Project(f.points.points_local[p]) + Eigen::Vector2d(0, 10), d);
  }
  EXPECT_EQ(f.Match(), want);

  // A wider window takes the last one too; a larger hidden margin lets the point behind through.
  GuidedMatchOptions wide;
  wide.radius_px = 12;
  EXPECT_EQ(f.Match(wide).size(), want.size() + 1);
  GuidedMatchOptions lenient;
  lenient.hidden_margin_m = 6;
  EXPECT_EQ(f.Match(lenient).size(), want.size() + 1);
}

TEST(GuidedMatching, AmbiguousNeighboursFailTheRatioTestAndAPointIsMatchedOnce) {
  Fixture f;
  // Two points 1 px apart on the wall with the same descriptor: the keypoint cannot choose.
  const auto twin = f.RandomDescriptor();
  const int a = f.AddPoint({10, 0, 3}, twin);
  f.AddPoint(f.points.points_local[a] + Eigen::Vector3d(0.02, 0, 0), twin);
  f.AddKeypoint(f.Project(f.points.points_local[a]), twin);
  EXPECT_TRUE(f.Match().empty());
  // The same descriptor far away on the wall is no competitor: only what projects near counts.
  Fixture g;
  const int b = g.AddPoint({10, 0, 3}, twin);
  g.AddPoint({18, 0, 9}, twin);
  const int k = g.AddKeypoint(g.Project(g.points.points_local[b]), twin);
  EXPECT_EQ(g.Match(), (std::map<int, int>{{k, b}}));
  // Two keypoints on one point: the nearer descriptor keeps it.
  auto far = twin;
  far[0] = static_cast<uint8_t>(far[0] + 40);
  g.AddKeypoint(g.Project(g.points.points_local[b]) + Eigen::Vector2d(1, 1), far);
  const auto m = g.Match();
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m.begin()->first, k);
  // An unrelated descriptor at the right place is no match (beyond max_distance).
  Fixture h;
  const int c = h.AddPoint({10, 0, 3}, h.RandomDescriptor());
  std::vector<uint8_t> unrelated(kSiftDims, 0);
  for (int i = 0; i < 8; ++i) unrelated[i] = 255;
  h.AddKeypoint(h.Project(h.points.points_local[c]), unrelated);
  EXPECT_TRUE(h.Match().empty());
}

TEST(GuidedMatching, RefusesBadOptionsAndAMissingView) {
  Fixture f;
  GuidedMatchOptions bad;
  bad.radius_px = 0;
  EXPECT_THROW(f.Match(bad), UsageError);
  bad = {};
  bad.ratio = 1.5;
  EXPECT_THROW(f.Match(bad), UsageError);
  EXPECT_THROW(MatchGuided(f.points, f.camera, f.pose, f.photo, {nullptr, 1.0}, {}), Error);
}

}  // namespace
}  // namespace geolift::resect
