#include "lift/heights.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <map>
#include <set>

#include "core/parallel.h"
#include "lift/triangulate.h"

namespace geolift::lift {
namespace {

std::optional<double> NumericAttribute(const LiftFeature& f, const std::string& name) {
  auto it = f.attributes.find(name);
  if (it == f.attributes.end() || it->is_null()) return std::nullopt;
  if (it->is_number()) return it->get<double>();
  if (it->is_string()) {
    const std::string text = it->get<std::string>();
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (end != text.c_str() && *end == '\0' && std::isfinite(v)) return v;
  }
  return std::nullopt;
}

// The mean of the interpolated ground at the polygon's vertices.
std::optional<double> InterpolatedAt(const GroundModel& ground, const PolygonRings& rings) {
  double sum = 0;
  int n = 0;
  for (const Ring& r : rings) {
    for (const auto& p : r) {
      if (auto z = ground.At(p)) {
        sum += *z;
        ++n;
      }
    }
  }
  if (n == 0) return std::nullopt;
  return sum / n;
}

// Where the surface of a ground face is at (x, y) before stitching.
double SurfaceAt(const FaceHeights& face, const Eigen::Vector2d& p) {
  if (face.plane) return face.plane->x() * p.x() + face.plane->y() * p.y() + face.plane->z();
  return face.flat_m;
}

// Interior points for a terrain-following surface: the median point of each 2 m cell inside the
// polygon (of at least rule.tin_min_points points), inserted round by round where the surface so
// far departs from it by more than the tolerance (the worst per triangle each round).
std::vector<Eigen::Vector3d> TinPoints(const Face& face, const FaceHeights& heights,
                                       const Partition& partition, const PointGrid& grid,
                                       const PointFilter& filter, const Rule& rule) {
  std::vector<int> idx;
  HeightSource inside = *filter.source;
  inside.buffer_m = 0;
  HeightsIn(grid, face.original, PointFilter(inside, filter.near_buildings), &idx);
  if (idx.empty()) return {};
  const PointCloud& cloud = grid.cloud();
  std::map<std::pair<int64_t, int64_t>, std::vector<int>> cells;
  for (int i : idx) {
    cells[{static_cast<int64_t>(std::floor(cloud.xyz[i].x() / 2.0)),
           static_cast<int64_t>(std::floor(cloud.xyz[i].y() / 2.0))}]
        .push_back(i);
  }
  std::vector<Eigen::Vector3d> candidates;
  for (auto& [cell, members] : cells) {
    if (static_cast<int>(members.size()) < rule.tin_min_points) continue;
    std::sort(members.begin(), members.end(),
              [&](int a, int b) { return cloud.xyz[a].z() < cloud.xyz[b].z(); });
    const Eigen::Vector3d& median = cloud.xyz[members[members.size() / 2]];
    if (DistanceToRings(face.original, median.head<2>()) > 0.1) candidates.push_back(median);
  }
  // The boundary with its (pre-stitch) heights.
  const FacePoints boundary = FlattenFace(face, partition);
  std::vector<double> z;
  for (int v : boundary.ring_vertex) z.push_back(heights.height.at(v));
  const std::vector<int> chosen = RefineTin(boundary.pts, z, boundary.rings, candidates,
                                            rule.tin_tolerance_m, rule.max_tin_points);
  std::vector<Eigen::Vector3d> out;
  for (int c : chosen) out.push_back(candidates[c]);
  return out;
}

}  // namespace

SourceContext::SourceContext(const PointGrid& grid, const Rules& rules, const RuleOf& rule_of,
                             const std::vector<const PolygonRings*>& buildings)
    : grid_(grid) {
  const PointCloud& cloud = grid.cloud();
  const bool unclassified = std::any_of(cloud.classification.begin(), cloud.classification.end(),
                                        [](int16_t c) { return c < 0; });
  std::set<const Rule*> used(rule_of.begin(), rule_of.end());
  used.erase(nullptr);
  for (const Rule* rule : used) {
    for (const auto* list : {&rule->roof, &rule->base, &rule->height}) {
      for (const HeightSource& s : *list) {
        if (unclassified && s.away_from_buildings_m > 0 &&
            !near_buildings_.count(s.away_from_buildings_m) &&
            s.cloud != HeightSource::Cloud::kClassified) {
          near_buildings_[s.away_from_buildings_m] =
              NearFootprints(grid, buildings, s.away_from_buildings_m);
        }
        if (s.kind == HeightSource::Kind::kInterpolated) ground_[KeyOf(s)];
      }
    }
  }
}

SourceContext::GroundKey SourceContext::KeyOf(const HeightSource& s) {
  std::vector<int> classes = s.classes;  // the same ground in any order
  std::sort(classes.begin(), classes.end());
  return {s.max_distance_m, classes, static_cast<int>(s.cloud), s.away_from_buildings_m};
}

PointFilter SourceContext::Filter(const HeightSource& s) const {
  if (s.away_from_buildings_m > 0) {
    auto it = near_buildings_.find(s.away_from_buildings_m);
    if (it != near_buildings_.end()) return PointFilter(s, &it->second);
  }
  return PointFilter(s);
}

const GroundModel& SourceContext::Ground(const HeightSource& s) const {
  LazyGround& lazy = ground_.at(KeyOf(s));
  std::call_once(lazy.once, [&] { lazy.model = std::make_unique<GroundModel>(grid_, Filter(s)); });
  return *lazy.model;
}

std::optional<Height> Evaluate(const std::vector<HeightSource>& sources, const LiftFeature& f,
                               const PolygonRings& rings, const SourceContext& context,
                               std::optional<double> ground_m) {
  const PointGrid& grid = context.grid();
  for (const HeightSource& s : sources) {
    switch (s.kind) {
      case HeightSource::Kind::kHeightField:
        if (f.height_m) return Height{*f.height_m, "height field", std::nullopt, true, &s};
        break;
      case HeightSource::Kind::kAttribute:
        if (auto v = NumericAttribute(f, s.attribute)) {
          return Height{*v * s.unit_m, "attribute " + s.attribute, std::nullopt, true, &s};
        }
        break;
      case HeightSource::Kind::kLevels:
        if (auto v = NumericAttribute(f, s.attribute); v && *v > 0) {
          return Height{*v * s.level_height_m,
                        fmt::format("{} x {} m", s.attribute, s.level_height_m), std::nullopt, true,
                        &s};
        }
        break;
      case HeightSource::Kind::kPoints: {
        std::vector<double> z = HeightsIn(grid, rings, context.Filter(s), nullptr);
        if (static_cast<int>(z.size()) >= s.min_points) {
          const int64_t n = static_cast<int64_t>(z.size());
          return Height{Percentile(std::move(z), s.percentile),
                        fmt::format("points p{:g}", s.percentile), n, false, &s};
        }
        break;
      }
      case HeightSource::Kind::kRoofPoints:
        if (auto v = RoofFromPoints(grid, rings, context.Filter(s), ground_m))
          return Height{v->value_m, fmt::format("roof points p{:g}", s.percentile), v->points,
                        false, &s};
        break;
      case HeightSource::Kind::kFacadeTop:
        if (auto v = FacadeTop(grid, rings, context.Filter(s)); v && v->points >= s.min_points)
          return Height{v->value_m, "facade top", v->points, false, &s};
        break;
      case HeightSource::Kind::kGroundAround:
        if (auto v = GroundAround(grid, rings, context.Filter(s)))
          return Height{v->value_m, fmt::format("ground around p{:g}", s.percentile), v->points,
                        false, &s};
        break;
      case HeightSource::Kind::kInterpolated:
        if (auto v = InterpolatedAt(context.Ground(s), rings))
          return Height{*v, "ground interpolated", std::nullopt, false, &s};
        break;
      case HeightSource::Kind::kDefault:
        return Height{s.value_m, "default", std::nullopt, true, &s};
      case HeightSource::Kind::kTerrain:
        break;  // resolved when stitching, from the ground around the footprint
    }
  }
  return std::nullopt;
}

std::optional<Eigen::Vector3d> RobustPlane(const PointCloud& cloud, const std::vector<int>& idx,
                                           double band_m) {
  if (idx.size() < 10) return std::nullopt;
  uint64_t state = 0x9e3779b97f4a7c15ull;
  auto next = [&] {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
  };
  size_t best_count = 0;
  Eigen::Vector3d best(0, 0, 0);
  for (int it = 0; it < 200; ++it) {
    const Eigen::Vector3d& a = cloud.xyz[idx[next() % idx.size()]];
    const Eigen::Vector3d& b = cloud.xyz[idx[next() % idx.size()]];
    const Eigen::Vector3d& c = cloud.xyz[idx[next() % idx.size()]];
    Eigen::Matrix3d m;
    m << a.x(), a.y(), 1, b.x(), b.y(), 1, c.x(), c.y(), 1;
    if (std::abs(m.determinant()) < 1e-6) continue;
    const Eigen::Vector3d plane =
        m.colPivHouseholderQr().solve(Eigen::Vector3d(a.z(), b.z(), c.z()));
    size_t count = 0;
    for (int i : idx)
      count += std::abs(plane.x() * cloud.xyz[i].x() + plane.y() * cloud.xyz[i].y() + plane.z() -
                        cloud.xyz[i].z()) < band_m;
    if (count > best_count) {
      best_count = count;
      best = plane;
    }
  }
  if (best_count < 10) return std::nullopt;
  Eigen::MatrixXd a(best_count, 3);
  Eigen::VectorXd z(best_count);
  size_t row = 0;
  for (int i : idx) {
    const Eigen::Vector3d& p = cloud.xyz[i];
    if (std::abs(best.x() * p.x() + best.y() * p.y() + best.z() - p.z()) < band_m &&
        row < best_count) {
      a.row(row) << p.x(), p.y(), 1;
      z[row++] = p.z();
    }
  }
  return a.topRows(row).colPivHouseholderQr().solve(z.head(row));
}

Heights LiftHeights(const LiftInput& input, const Rules& rules, const RuleOf& rule_of,
                    const PartitionedMap& map, const PointGrid& grid, LiftReport& report) {
  const auto& features = input.features;
  const std::vector<Face>& faces = map.faces;
  const Partition& partition = map.partition;
  Heights heights;
  std::vector<FeatureHeights>& fh = heights.features;
  fh.resize(features.size());
  heights.faces.resize(faces.size());
  std::vector<PolygonRings> all_rings(features.size());
  std::vector<const PolygonRings*> buildings;
  for (const Face& face : faces) {
    for (const Ring& r : face.original) all_rings[face.feature].push_back(r);
    if (face.building) buildings.push_back(&face.original);
  }
  const SourceContext context(grid, rules, rule_of, buildings);
  // The sources' heights (the points inside each footprint: most of this step) are independent
  // per feature: evaluated on every core first, then applied in feature order.
  auto override_of = [&](const LiftFeature& f) -> const LiftOverride* {
    auto it = input.overrides.find(f.id);
    return it == input.overrides.end() ? nullptr : &it->second;
  };
  struct Evaluated {
    std::optional<Height> base, roof, height;
  };
  std::vector<Evaluated> evaluated(features.size());
  ParallelFor(
      features.size(),
      [&](size_t i) {
        const Rule* rule = rule_of[i];
        if (!rule) return;
        const LiftFeature& f = features[i];
        const LiftOverride* ov = override_of(f);
        Evaluated& e = evaluated[i];
        if (rule->kind == LiftKind::kBuilding) {
          if (!(ov && ov->base_m)) e.base = Evaluate(rule->base, f, all_rings[i], context);
          std::optional<double> ground_m;
          if (ov && ov->base_m) {
            ground_m = *ov->base_m;
          } else if (e.base && !e.base->relative) {
            ground_m = e.base->value_m;
          }
          if (!(ov && ov->height_m))
            e.roof = Evaluate(rule->roof, f, all_rings[i], context, ground_m);
        } else if (!(ov && ov->height_m)) {
          e.height = Evaluate(rule->height, f, all_rings[i], context);
        }
      },
      0, 4);
  for (size_t i = 0; i < features.size(); ++i) {
    const Rule* rule = rule_of[i];
    if (!rule) continue;
    const LiftFeature& f = features[i];
    const LiftOverride* ov = override_of(f);
    FeatureHeights& h = fh[i];
    if (rule->kind == LiftKind::kBuilding) {
      h.terrain_base = !(ov && ov->base_m) && !rule->base.empty() &&
                       rule->base.front().kind == HeightSource::Kind::kTerrain;
      if (ov && ov->base_m) {
        h.base_m = *ov->base_m;
      } else if (const auto& b = evaluated[i].base; b && !b->relative) {
        h.base_m = b->value_m;
      } else if (b) {
        h.base_m = rules.terrain_default_m + b->value_m;
      } else {
        h.base_m = rules.terrain_default_m;
      }
      if (ov && ov->height_m) {
        h.roof_m = h.base_m + *ov->height_m;
        h.relative_height_m = *ov->height_m;
        h.source = "override";
      } else if (const auto& r = evaluated[i].roof) {
        h.roof_m = r->relative ? h.base_m + r->value_m : r->value_m;
        if (r->relative) h.relative_height_m = r->value_m;
        h.source = r->source;
        h.points = r->points;
        h.from = r->from;
      } else {
        h.roof_m = h.base_m + 10.0;
        h.source = "fallback 10 m";
      }
      if (h.roof_m < h.base_m + rule->min_building_height_m) {
        report.problems.push_back(fmt::format(
            "feature {} ({}): roof {:.2f} m is less than {} m above its base {:.2f} m; raised",
            f.id, f.source_id, h.roof_m, rule->min_building_height_m, h.base_m));
        h.roof_m = h.base_m + rule->min_building_height_m;
      }
    } else {
      if (ov && ov->height_m) {
        h.base_m = *ov->height_m;
        h.source = "override";
      } else if (const auto& g = evaluated[i].height) {
        h.base_m = g->relative && g->source != "default" ? rules.terrain_default_m + g->value_m
                                                         : g->value_m;
        h.source = g->source;
        h.points = g->points;
        h.from = g->from;
      } else {
        h.base_m = rules.terrain_default_m;
        h.source = "terrain default";
      }
    }
    ++report.height_sources[h.source];
  }
  // Each face's vertex heights (planes, points near each vertex, TIN points) read the points and
  // write only the face: on every core too.
  ParallelFor(
      faces.size(),
      [&](size_t fi) {
        const Face& face = faces[fi];
        FaceHeights& fhs = heights.faces[fi];
        const FeatureHeights& h = fh[face.feature];
        fhs.flat_m = h.base_m;
        fhs.terrain_base = h.terrain_base;
        const Rule& rule = *face.rule;
        const LiftOverride* ov = override_of(features[face.feature]);
        const bool overridden = ov && ov->height_m;
        // Ground surfaces follow the points (or the interpolated ground) their height came from.
        const HeightSource* ps =
            h.from && h.from->kind == HeightSource::Kind::kPoints ? h.from : nullptr;
        const bool follows_points = !face.building && !overridden && ps && h.points;
        const bool follows_ground =
            !face.building && !overridden && h.from &&
            h.from->kind == HeightSource::Kind::kInterpolated &&
            (rule.surface == SurfaceMode::kVertices || rule.surface == SurfaceMode::kTin);
        const GroundModel* ground = follows_ground ? &context.Ground(*h.from) : nullptr;
        const std::optional<PointFilter> filter =
            ps ? std::optional<PointFilter>(context.Filter(*ps)) : std::nullopt;
        if (follows_points &&
            (rule.surface == SurfaceMode::kTilted || rule.kind == LiftKind::kStairs)) {
          std::vector<int> idx;
          HeightsIn(grid, face.original, *filter, &idx);
          fhs.plane = RobustPlane(grid.cloud(), idx, 0.15);
        }
        for (const auto& ring : face.rings) {
          for (int v : ring) {
            double z = face.building ? h.base_m : SurfaceAt(fhs, partition.vertices[v]);
            if (follows_points &&
                (rule.surface == SurfaceMode::kVertices || rule.surface == SurfaceMode::kTin)) {
              const Eigen::Vector2d p = partition.vertices[v];
              const double r = rule.vertex_radius_m;
              std::vector<double> near;
              grid.ForEachInBox(p.x() - r, p.y() - r, p.x() + r, p.y() + r, [&](int k) {
                if (filter->Accepts(grid.cloud(), k) &&
                    (grid.cloud().xyz[k].head<2>() - p).norm() <= r) {
                  near.push_back(grid.cloud().xyz[k].z());
                }
              });
              if (static_cast<int>(near.size()) >= std::max(3, ps->min_points))
                z = Percentile(std::move(near), ps->percentile);
            }
            if (ground) z = ground->At(partition.vertices[v]).value_or(z);
            fhs.height[v] = z;
          }
        }
        if (follows_points && rule.surface == SurfaceMode::kTin)
          fhs.tin_points = TinPoints(face, fhs, partition, grid, *filter, rule);
      },
      0, 4);
  return heights;
}

}  // namespace geolift::lift
