#include "lift/stitching.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace geolift::lift {

namespace {

// A ground face whose height came from the interpolated ground (no points of its own).
bool IsInferred(const Heights& heights, const Face& face) {
  const HeightSource* from = heights.features[static_cast<size_t>(face.feature)].from;
  return from && from->kind == HeightSource::Kind::kInterpolated;
}

}  // namespace

Stitched Stitch(const LiftInput& input, const Rules& rules, const RuleOf& rule_of,
                const PartitionedMap& map, Heights& heights, LiftReport& report) {
  const auto& features = input.features;
  const std::vector<Face>& faces = map.faces;
  const std::vector<FaceHeights>& face_heights = heights.faces;
  Stitched out;
  // The stitched faces at each partition vertex, by vertex id (a hash map of 2.3 million vectors
  // was most of this step for the campus x100).
  std::vector<std::vector<int>>& faces_at = out.faces_at.faces;
  faces_at.resize(map.partition.vertices.size());
  for (size_t k = 0; k < faces.size(); ++k) {
    if (!faces[k].stitched) continue;
    for (const auto& ring : faces[k].rings) {
      for (int v : ring) out.faces_at.At(v).push_back(static_cast<int>(k));
    }
  }
  std::vector<std::unordered_map<int, double>>& final_height = out.final_height;
  final_height.resize(faces.size());
  for (size_t k = 0; k < faces.size(); ++k) final_height[k] = face_heights[k].height;
  for (int v = 0; v < static_cast<int>(faces_at.size()); ++v) {
    std::vector<int>& incident = faces_at[static_cast<size_t>(v)];
    std::sort(incident.begin(), incident.end());
    incident.erase(std::unique(incident.begin(), incident.end()), incident.end());
    if (incident.size() < 2) continue;
    // Ground faces whose height the lift inferred (interpolated from the ground around them: no
    // points of their own) have no say where a surface with its own evidence meets them: they take
    // the lowest such surface there, as a terrain-based floor does, or their own guess where that
    // is lower (a footway between a lawn and a raised plaza is at the lawn's height, a lawn next to
    // the plaza alone stays on the terrain, each with a wall up to the plaza), instead of pulling
    // the surfaces that have evidence towards their guess.
    std::vector<std::pair<double, int>> ground;
    std::vector<int> inferred;
    for (int k : incident) {
      if (faces[k].building) continue;
      if (IsInferred(heights, faces[k])) {
        inferred.push_back(k);
      } else {
        ground.emplace_back(face_heights[k].height.at(v), k);
      }
    }
    if (ground.empty()) {
      for (int k : inferred) ground.emplace_back(face_heights[k].height.at(v), k);
      inferred.clear();
    }
    std::sort(ground.begin(), ground.end());
    std::vector<std::pair<double, std::vector<int>>> clusters;  // (mean, members)
    for (size_t i = 0; i < ground.size(); ++i) {
      if (i == 0 || ground[i].first - ground[i - 1].first > rules.stitch_threshold_m)
        clusters.push_back({0.0, {}});
      clusters.back().second.push_back(ground[i].second);
      clusters.back().first += ground[i].first;
    }
    // Stairs connect their neighbours: where a stairs face meets another surface, it takes that
    // surface's height rather than pulling it towards its own.
    for (auto& [mean, members] : clusters) {
      double sum = 0;
      int count = 0;
      for (int k : members) {
        if (faces[k].rule->kind == LiftKind::kStairs) continue;
        sum += face_heights[k].height.at(v);
        ++count;
      }
      mean = count > 0 ? sum / count : mean / static_cast<double>(members.size());
      for (int k : members) final_height[k][v] = mean;
    }
    for (int k : inferred) {
      if (!clusters.empty())
        final_height[k][v] = std::min(face_heights[k].height.at(v), clusters.front().first);
    }
    // Buildings whose base follows the terrain stand on the lowest ground surface meeting them
    // here; the others on their own base, snapped to a ground surface within the threshold.
    std::vector<int> buildings;
    for (int k : incident) {
      if (faces[k].building) buildings.push_back(k);
    }
    for (int k : buildings) {
      if (clusters.empty()) continue;
      if (face_heights[k].terrain_base) {
        final_height[k][v] = clusters.front().first;
        continue;
      }
      const double base = face_heights[k].height.at(v);
      double best = std::numeric_limits<double>::infinity();
      for (const auto& [mean, members] : clusters) {
        if (std::abs(mean - base) < best && std::abs(mean - base) < rules.stitch_threshold_m) {
          best = std::abs(mean - base);
          final_height[k][v] = mean;
        }
      }
    }
  }
  // A terrain-based floor's vertices that meet no ground take the median of those that do.
  for (size_t fi = 0; fi < faces.size(); ++fi) {
    const Face& face = faces[fi];
    if (!face.building || !face_heights[fi].terrain_base) continue;
    std::vector<double> known;
    std::vector<int> unknown;
    for (const auto& ring : face.rings) {
      for (int v : ring) {
        bool has_ground = false;
        for (int k : out.faces_at.At(v)) has_ground |= !faces[k].building;
        if (has_ground) {
          known.push_back(final_height[fi][v]);
        } else {
          unknown.push_back(v);
        }
      }
    }
    if (known.empty()) continue;
    const double median = Percentile(known, 50);
    for (int v : unknown) final_height[fi][v] = median;
  }
  // Buildings meeting at a vertex share one floor height there (their floors close the ground sheet
  // under them): the ground's where a ground surface meets them, else the mean of theirs.
  for (int v = 0; v < static_cast<int>(faces_at.size()); ++v) {
    const std::vector<int>& incident = faces_at[static_cast<size_t>(v)];
    std::vector<int> buildings;
    bool has_ground = false;
    for (int k : incident) {
      if (faces[k].building) {
        buildings.push_back(k);
      } else {
        has_ground = true;
      }
    }
    if (buildings.size() < 2) continue;
    double value = 0;
    if (has_ground) {
      value = final_height[buildings[0]][v];
      for (int k : buildings) value = std::min(value, final_height[k][v]);
    } else {
      for (int k : buildings) value += final_height[k][v] / static_cast<double>(buildings.size());
    }
    for (int k : buildings) final_height[k][v] = value;
  }
  // The base each building reports is the median of its floor; a roof given above the base stands
  // that far above it; and no roof may sink into its floor.
  std::vector<std::vector<double>> floors(features.size());
  for (size_t fi = 0; fi < faces.size(); ++fi) {
    const Face& face = faces[fi];
    if (!face.building) continue;
    for (const auto& ring : face.rings) {
      for (int v : ring) floors[face.feature].push_back(final_height[fi].at(v));
    }
  }
  for (size_t i = 0; i < features.size(); ++i) {
    if (floors[i].empty()) continue;
    FeatureHeights& h = heights.features[i];
    if (h.terrain_base) {
      h.base_m = Percentile(floors[i], 50);
      if (h.relative_height_m) h.roof_m = h.base_m + *h.relative_height_m;
    }
    const double top_of_floor = *std::max_element(floors[i].begin(), floors[i].end());
    if (h.roof_m < top_of_floor + rule_of[i]->min_building_height_m) {
      report.problems.push_back(
          fmt::format("feature {} ({}): roof {:.2f} m is less than {} m above its floor (up to "
                      "{:.2f} m); raised",
                      features[i].id, features[i].source_id, h.roof_m,
                      rule_of[i]->min_building_height_m, top_of_floor));
      h.roof_m = top_of_floor + rule_of[i]->min_building_height_m;
    }
  }
  return out;
}

}  // namespace geolift::lift
