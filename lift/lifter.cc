#include "lift/lifter.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <numeric>

#include "lift/assign_rules.h"
#include "lift/heights.h"
#include "lift/meshes.h"
#include "lift/overlay.h"
#include "lift/partition.h"
#include "lift/points.h"
#include "lift/stairs.h"
#include "lift/stitching.h"

namespace geolift::lift {

// ---------------------------------------------------------------------------------------------------
bool IsClosedOutwardShell(const std::vector<Eigen::Vector3d>& vertices,
                          const std::vector<std::array<int, 3>>& triangles) {
  if (triangles.empty()) return false;
  // Merge vertices by position (to the micrometre) so that the check does not depend on the
  // mesh's indexing: sorted keys, then one id per distinct key.
  using Key = std::array<int64_t, 3>;
  std::vector<std::pair<Key, int>> keyed(vertices.size());
  for (size_t i = 0; i < vertices.size(); ++i) {
    keyed[i] = {{std::llround(vertices[i].x() * 1e6), std::llround(vertices[i].y() * 1e6),
                 std::llround(vertices[i].z() * 1e6)},
                static_cast<int>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<int> canonical(vertices.size());
  int next = -1;
  for (size_t k = 0; k < keyed.size(); ++k) {
    if (k == 0 || keyed[k].first != keyed[k - 1].first) ++next;
    canonical[keyed[k].second] = next;
  }
  // Closed and consistently oriented: every directed edge once, and its reverse once. That is:
  // no directed edge twice, and the edges reversed are the same set. Edges as one 64-bit key each
  // (sorting those is several times faster than sorting pairs and searching each reverse).
  const size_t n = triangles.size() * 3;
  std::vector<uint64_t> directed, reversed;
  directed.reserve(n);
  reversed.reserve(n);
  auto key = [](int p, int q) {
    return (uint64_t{static_cast<uint32_t>(p)} << 32) | static_cast<uint32_t>(q);
  };
  double volume6 = 0;
  for (const auto& t : triangles) {
    const int v[3] = {canonical[t[0]], canonical[t[1]], canonical[t[2]]};
    if (v[0] == v[1] || v[1] == v[2] || v[2] == v[0]) return false;  // a degenerate triangle
    for (int c = 0; c < 3; ++c) {
      directed.push_back(key(v[c], v[(c + 1) % 3]));
      reversed.push_back(key(v[(c + 1) % 3], v[c]));
    }
    volume6 += vertices[t[0]].dot(vertices[t[1]].cross(vertices[t[2]]));
  }
  std::sort(directed.begin(), directed.end());
  if (std::adjacent_find(directed.begin(), directed.end()) != directed.end()) return false;
  std::sort(reversed.begin(), reversed.end());
  return directed == reversed && volume6 > 0;
}

LiftedModel Lift(const LiftInput& input, const Rules& rules, LiftReport& report) {
  std::vector<int64_t> sheet_features;
  LiftedModel model = LiftMeshes(input, rules, report, sheet_features);
  AddChecks(CheckModel(model, sheet_features), report);
  return model;
}

void AddChecks(const LiftReport& checks, LiftReport& report) {
  report.triangles += checks.triangles;
  report.buildings += checks.buildings;
  report.closed_solids += checks.closed_solids;
  report.open_solids += checks.open_solids;
  report.crack_edges += checks.crack_edges;
  report.problems.insert(report.problems.end(), checks.problems.begin(), checks.problems.end());
}

// The lift as passes, each in its own file: rules (assign_rules.h), partition (partition.h),
// heights (heights.h), stitching (stitching.h), stairs (stairs.h), meshes (meshes.h).
LiftedModel LiftMeshes(const LiftInput& input, const Rules& rules, LiftReport& report,
                       std::vector<int64_t>& sheet_features, const MeshSink& sink) {
  auto section_start = std::chrono::steady_clock::now();
  auto section = [&section_start](const char* what) {
    const auto now = std::chrono::steady_clock::now();
    spdlog::debug("lift: {} in {:.3f} s", what,
                  std::chrono::duration<double>(now - section_start).count());
    section_start = now;
  };
  const PointGrid grid(input.points, kPointGridCellM, input.point_frame);
  report = LiftReport();
  report.features = static_cast<int64_t>(input.features.size());

  // 1. Which rule lifts which feature.
  const RuleOf rule_of = AssignRules(input, rules, report);
  section("rules");

  // 2. Overlaps resolved (lift/overlay.h: each place lifted once, by label priority), then the
  // faces and the noded partition of the stitched ones, from the polygons to lift.
  OverlayResult overlay = ResolveOverlaps(input.features, rule_of, rules, input.layer_rank);
  report.overlaps = std::move(overlay.report);
  section("overlaps");
  std::vector<std::vector<PolygonRings>> parts_of(input.features.size());
  for (size_t i = 0; i < input.features.size(); ++i) {
    if (!rule_of[i]) continue;
    parts_of[i] = overlay.parts[i] ? std::move(*overlay.parts[i]) : input.features[i].parts;
  }
  PartitionedMap map = BuildPartition(parts_of, rule_of);
  section("faces and partition");

  // 3. Heights per feature (roof, base, surface) and per face vertex.
  Heights heights = LiftHeights(input, rules, rule_of, map, grid, report);
  section("heights");

  // 4. Stitching neighbours' heights at their shared vertices.
  Stitched stitched = Stitch(input, rules, rule_of, map, heights, report);
  section("stitching");

  // 5. Stairs: their steps' outline points into the partition; 6. the meshes.
  const std::vector<std::optional<StairPlan>> stair_plans = PlanStairs(map, heights, stitched);
  LiftedModel model = BuildMeshes(input, rule_of, map, heights, stitched, stair_plans, report,
                                  sheet_features, sink);
  section("meshes");
  return model;
}

namespace {

// Cracks: boundary edges of the ground sheet (ground faces, their walls, building floors) whose
// plan view is shared by another boundary edge: two sides of a gap. Vertices are merged across
// meshes by position (to the micrometre) by sorting their keys, edges are 64-bit keys of the
// merged ids (no hash map: the campus x10 has 230,000 such vertices).
int64_t CountCrackEdges(const LiftedModel& model, const std::vector<int64_t>& sheet_features) {
  int64_t crack_edges = 0;
  using Key = std::array<int64_t, 3>;
  auto key_of = [](const Eigen::Vector3d& p) {
    return Key{std::llround(p.x() * 1e6), std::llround(p.y() * 1e6), std::llround(p.z() * 1e6)};
  };
  std::vector<Key> keys;          // one per (mesh, vertex) that a sheet triangle uses
  std::vector<uint32_t> corners;  // three per sheet triangle: indices into keys
  std::vector<int> slot;
  for (const FeatureMesh& mesh : model.meshes) {
    if (!std::binary_search(sheet_features.begin(), sheet_features.end(), mesh.feature_id))
      continue;
    slot.assign(mesh.vertices.size(), -1);
    for (size_t t = 0; t < mesh.triangles.size(); ++t) {
      if (mesh.solid && mesh.kinds[t] != SurfaceKind::kFloor) continue;
      for (int v : mesh.triangles[t]) {
        if (slot[v] < 0) {
          slot[v] = static_cast<int>(keys.size());
          keys.push_back(key_of(mesh.vertices[v]));
        }
        corners.push_back(static_cast<uint32_t>(slot[v]));
      }
    }
  }
  // The merged id of each key: its rank among the distinct keys.
  std::vector<uint32_t> order(keys.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t i, uint32_t j) { return keys[i] < keys[j]; });
  std::vector<uint32_t> id(keys.size());
  std::vector<uint32_t> key_of_id;  // a key of each merged id
  for (size_t r = 0; r < order.size(); ++r) {
    if (r == 0 || keys[order[r]] != keys[order[r - 1]]) key_of_id.push_back(order[r]);
    id[order[r]] = static_cast<uint32_t>(key_of_id.size() - 1);
  }
  std::vector<uint64_t> edges;  // undirected (smaller id high), one entry per use
  edges.reserve(corners.size());
  for (size_t c = 0; c < corners.size(); c += 3) {
    for (int e = 0; e < 3; ++e) {
      const uint32_t p = id[corners[c + e]], q = id[corners[c + (e + 1) % 3]];
      edges.push_back((uint64_t{std::min(p, q)} << 32) | std::max(p, q));
    }
  }
  std::sort(edges.begin(), edges.end());
  std::vector<std::array<int64_t, 4>> plan;  // the plan view of each boundary edge
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    const uint64_t e = edges[i];
    const size_t n = j - i;
    i = j;
    if (n != 1) continue;
    const Key& a = keys[key_of_id[e >> 32]];
    const Key& c = keys[key_of_id[e & 0xFFFFFFFFu]];
    std::array<int64_t, 4> k = {a[0], a[1], c[0], c[1]};
    if (std::make_pair(k[0], k[1]) > std::make_pair(k[2], k[3])) k = {k[2], k[3], k[0], k[1]};
    plan.push_back(k);
  }
  std::sort(plan.begin(), plan.end());
  for (size_t i = 0; i < plan.size();) {
    size_t j = i;
    while (j < plan.size() && plan[j] == plan[i]) ++j;
    const std::array<int64_t, 4> k = plan[i];
    const int64_t n = static_cast<int64_t>(j - i);
    i = j;
    if (n <= 1) continue;
    crack_edges += n;
    spdlog::debug("crack: {} boundary edges at ({:.3f}, {:.3f}) - ({:.3f}, {:.3f})", n, k[0] * 1e-6,
                  k[1] * 1e-6, k[2] * 1e-6, k[3] * 1e-6);
  }
  return crack_edges;
}

}  // namespace

LiftReport CheckModel(const LiftedModel& model, const std::vector<int64_t>& sheet_features) {
  const auto start = std::chrono::steady_clock::now();
  // The cracks on a thread of their own, beside the solids.
  std::chrono::steady_clock::time_point cracks_done;
  std::future<int64_t> cracks = std::async(std::launch::async, [&] {
    const int64_t n = CountCrackEdges(model, sheet_features);
    cracks_done = std::chrono::steady_clock::now();
    return n;
  });
  LiftReport report;
  for (const FeatureMesh& mesh : model.meshes) {
    report.triangles += static_cast<int64_t>(mesh.triangles.size());
    if (!mesh.solid) continue;
    ++report.buildings;
    if (IsClosedOutwardShell(mesh.vertices, mesh.triangles)) {
      ++report.closed_solids;
    } else {
      ++report.open_solids;
      report.problems.push_back(
          fmt::format("feature {} ({}): its solid is not closed", mesh.feature_id, mesh.source_id));
    }
  }
  const auto solids_done = std::chrono::steady_clock::now();
  report.crack_edges = cracks.get();
  spdlog::debug("lift: checks in {:.3f} s (closed solids {:.3f} s, cracks {:.3f} s, side by side)",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
                std::chrono::duration<double>(solids_done - start).count(),
                std::chrono::duration<double>(cracks_done - start).count());
  return report;
}

}  // namespace geolift::lift
