// Pass 2: faces oriented, vertices within a millimetre snapped into one, T-junctions split in the
// stitched faces only.
#include "lift/partition.h"

#include <gtest/gtest.h>

#include "lift/test_maps.h"

namespace geolift::lift {
namespace {

using test::Rect;

const Rules& TwoRules() {
  static const Rules rules = ParseRules(R"(
rules:
  - {name: ground, match: {labels: [plants]}, lift: ground}
  - {name: bridge, match: {labels: [bridge]}, lift: ground, stitch: false}
)",
                                        "test rules");
  return rules;
}

TEST(Partition, NeighboursShareSnappedVerticesAndTJunctionsAreSplit) {
  // A 10 x 10 square, and two 10 x 5 rectangles east of it whose corners are 0.4 mm off its own:
  // its east edge gets the vertex at (10, 5) that the two share.
  const Rule* ground = &TwoRules().rules[0];
  std::vector<std::vector<PolygonRings>> parts = {
      {Rect(0, 0, 10, 10)}, {Rect(10.0004, 0, 20, 5)}, {Rect(10.0004, 5, 20, 10.0004)}};
  // The second rectangle clockwise: the pass orients it.
  std::reverse(parts[1][0][0].begin(), parts[1][0][0].end());
  const PartitionedMap map = BuildPartition(parts, {ground, ground, ground});
  ASSERT_EQ(map.faces.size(), 3u);
  EXPECT_EQ(map.partition.vertices.size(), 8u) << "the square's 4, and 4 more: 3 corners snapped";
  const auto& square = map.faces[0].rings[0];
  ASSERT_EQ(square.size(), 5u) << "the square's east edge split at (10, 5)";
  EXPECT_NEAR((map.partition.vertices[square[2]] - Eigen::Vector2d(10, 5)).norm(), 0, 1e-3);
  for (const Face& face : map.faces) {
    EXPECT_GT(SignedArea(face.original[0]), 0) << "exteriors counter-clockwise";
    EXPECT_EQ(face.rule, ground);
  }
  EXPECT_EQ(map.faces[1].feature, 1);
  EXPECT_EQ(map.faces[1].rings[0],
            (std::vector<int>{map.faces[0].rings[0][1], 4, 5, map.faces[0].rings[0][2]}))
      << "the rectangle meets the square at the square's own vertices";
}

TEST(Partition, FeaturesWithoutARuleAndElevatedOnesAreLeftOutOfTheNoding) {
  const Rule* ground = &TwoRules().rules[0];
  const Rule* bridge = &TwoRules().rules[1];
  std::vector<std::vector<PolygonRings>> parts = {
      {Rect(0, 0, 10, 10)}, {Rect(10, 0, 20, 5)}, {Rect(10, 5, 20, 10)}, {Rect(30, 0, 40, 10)}};
  const PartitionedMap map = BuildPartition(parts, {bridge, ground, ground, nullptr});
  ASSERT_EQ(map.faces.size(), 3u) << "no face for the feature without a rule";
  EXPECT_FALSE(map.faces[0].stitched);
  EXPECT_EQ(map.faces[0].rings[0].size(), 4u) << "an elevated face is not split";
  // A hole: oriented clockwise.
  PolygonRings court = Rect(0, 0, 30, 30);
  court.push_back(Rect(10, 10, 20, 20)[0]);
  const PartitionedMap holed = BuildPartition({{court}}, {ground});
  ASSERT_EQ(holed.faces[0].original.size(), 2u);
  EXPECT_LT(SignedArea(holed.faces[0].original[1]), 0);
  const FacePoints fp = FlattenFace(holed.faces[0], holed.partition, {{15, 5, 1.0}});
  EXPECT_EQ(fp.pts.size(), 9u);
  EXPECT_EQ(fp.interior, std::vector<int>{8});
  EXPECT_EQ(fp.rings.size(), 2u);
}

}  // namespace
}  // namespace geolift::lift
