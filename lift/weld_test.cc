// WeldMesh: vertices closer than the tolerance merged, collapsed triangles dropped, closed shells
// kept closed.
#include "lift/weld.h"

#include <gtest/gtest.h>

#include "lift/mesh_builder.h"
#include "lift/writers/validate.h"

namespace geolift::lift {
namespace {

// The shortest edge of the mesh's triangles, metres.
double ShortestEdge(const FeatureMesh& mesh) {
  double shortest = 1e300;
  for (const auto& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      shortest = std::min(shortest, (mesh.vertices[t[k]] - mesh.vertices[t[(k + 1) % 3]]).norm());
    }
  }
  return shortest;
}

// A box prism over the plan square (0,0)-(10,10) with an extra footprint vertex `extra` on the
// edge y = 0, as the meshes pass builds buildings: roof, floor and walls sharing their vertices.
FeatureMesh Prism(double extra_x) {
  FeatureMesh mesh;
  mesh.solid = true;
  MeshBuilder b(mesh);
  const std::vector<Eigen::Vector2d> ring = {{0, 0}, {extra_x, 0}, {10, 0}, {10, 10}, {0, 10}};
  std::vector<int> top, bottom;
  for (const auto& p : ring) {
    top.push_back(b.Vertex({p.x(), p.y(), 6}));
    bottom.push_back(b.Vertex({p.x(), p.y(), 0}));
  }
  // A fan from the corner (10, 10), counter-clockwise seen from above.
  for (const auto& [i, j] : std::vector<std::pair<int, int>>{{4, 0}, {0, 1}, {1, 2}}) {
    b.Triangle(top[3], top[i], top[j], SurfaceKind::kRoof);
    b.Triangle(bottom[3], bottom[j], bottom[i], SurfaceKind::kFloor);
  }
  for (size_t i = 0; i < ring.size(); ++i) {
    const size_t j = (i + 1) % ring.size();
    b.Triangle(bottom[i], bottom[j], top[j], SurfaceKind::kWall);
    b.Triangle(bottom[i], top[j], top[i], SurfaceKind::kWall);
  }
  return mesh;
}

TEST(WeldMesh, MergesAFootprintVertexUnderTheToleranceAndKeepsTheSolidClosed) {
  FeatureMesh mesh = Prism(0.0007);  // 0.7 mm from the corner: a wall 0.7 mm wide
  ASSERT_TRUE(CheckShell(mesh).IsValidSolid());
  ASSERT_LT(ShortestEdge(mesh), 0.001);
  const WeldReport report = WeldMesh(mesh);
  EXPECT_EQ(report.merged_vertices, 2);  // its top and bottom
  EXPECT_GT(report.dropped_triangles, 0);
  EXPECT_GE(ShortestEdge(mesh), kWeldToleranceM);
  EXPECT_TRUE(CheckShell(mesh).IsValidSolid());
  EXPECT_EQ(mesh.kinds.size(), mesh.triangles.size());
}

TEST(WeldMesh, LeavesAMeshWithoutCloseVerticesAsItIs) {
  FeatureMesh mesh = Prism(5.0);
  const FeatureMesh before = mesh;
  const WeldReport report = WeldMesh(mesh);
  EXPECT_EQ(report.merged_vertices, 0);
  EXPECT_EQ(report.dropped_triangles, 0);
  EXPECT_EQ(mesh.triangles, before.triangles);
  EXPECT_EQ(mesh.kinds, before.kinds);
}

TEST(WeldMesh, DropsAWallOfASheetStepUnderAMillimetre) {
  // Two ground triangles, and a wall 0.4 mm high along their shared edge at x = 1.
  FeatureMesh mesh;
  MeshBuilder b(mesh);
  const int a = b.Vertex({0, 0, 0}), c = b.Vertex({1, 0, 0}), d = b.Vertex({1, 1, 0});
  const int e = b.Vertex({1, 0, 0.0004}), f = b.Vertex({1, 1, 0.0004}),
            g = b.Vertex({2, 0, 0.0004});
  b.Triangle(a, c, d, SurfaceKind::kGround);
  b.Triangle(e, g, f, SurfaceKind::kGround);
  b.Triangle(c, e, f, SurfaceKind::kWall);
  b.Triangle(c, f, d, SurfaceKind::kWall);
  ASSERT_EQ(mesh.triangles.size(), 4u);
  const WeldReport report = WeldMesh(mesh);
  EXPECT_EQ(report.dropped_triangles, 2);
  ASSERT_EQ(mesh.triangles.size(), 2u);
  EXPECT_EQ(mesh.kinds[0], SurfaceKind::kGround);
  EXPECT_EQ(mesh.kinds[1], SurfaceKind::kGround);
  EXPECT_GE(ShortestEdge(mesh), 0.9);
}

}  // namespace
}  // namespace geolift::lift
