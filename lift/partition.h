// Lift pass 2, partition: the lifted features' polygons become faces, and the faces of ground-level
// (stitched) features share noded vertices: snapped within kSnapM and split at T-junctions, so
// that neighbours meet edge to edge.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "lift/assign_rules.h"
#include "lift/lifter.h"

namespace geolift::lift {

constexpr double kSnapM = 1e-3;  // vertices closer than this are one vertex

// One polygon of a lifted feature.
struct Face {
  int feature = 0;  // index into the input's features
  const Rule* rule = nullptr;
  bool building = false;
  bool stitched = true;
  PolygonRings original;                // as input, oriented (exterior CCW, holes CW)
  std::vector<std::vector<int>> rings;  // partition vertex ids (noded where stitched)
};

// The shared vertices of the faces.
class Partition {
 public:
  void Reserve(size_t vertex_count);
  // The vertex within kSnapM of p, made if there is none.
  int VertexAt(const Eigen::Vector2d& p);
  // Splits every edge of the stitched faces at the vertices lying on it (T-junctions), after all
  // faces were added; drops repeated vertices and rings left with fewer than 3.
  void Node(std::vector<Face>& faces);

  std::vector<Eigen::Vector2d> vertices;

 private:
  static int64_t Key(int64_t x, int64_t y) { return (x << 32) ^ (y & 0xffffffff); }
  std::unordered_map<int64_t, int> snap_;
};

struct PartitionedMap {
  Partition partition;
  std::vector<Face> faces;  // in feature order, each feature's parts in order
};

// The faces of each feature that has a rule, from `parts_of` (by feature index: the polygons to
// lift, normally the feature's own parts; overlaps are resolved in them before this pass).
PartitionedMap BuildPartition(const std::vector<std::vector<PolygonRings>>& parts_of,
                              const RuleOf& rule_of);

double SignedArea(const Ring& r);
// Without a closing repeat, the exterior counter-clockwise and the holes clockwise.
PolygonRings Oriented(PolygonRings rings);

// A face's rings as local points for triangulation: the ring vertices (partition ids in
// `ring_vertex`), then `extra` points (interior ones) after them.
struct FacePoints {
  std::vector<Eigen::Vector2d> pts;
  std::vector<std::vector<int>> rings;  // local indices
  std::vector<int> ring_vertex;         // partition id per ring point
  std::vector<int> interior;            // local indices of the extra points
};
FacePoints FlattenFace(const Face& face, const Partition& partition,
                       const std::vector<Eigen::Vector3d>& extra = {});

}  // namespace geolift::lift
