#include "tests/synth/synth_score.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "core/error.h"
#include "core/npy.h"
#include "query/eval.h"

namespace geolift::synth {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Median(std::vector<float> values) {
  if (values.empty()) return 0.0;
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  double m = values[mid];
  if (values.size() % 2 == 0) {
    m = 0.5 * (m + *std::max_element(values.begin(), values.begin() + mid));
  }
  return m;
}

std::string Pass(bool ok) { return ok ? "PASS" : "FAIL"; }

}  // namespace

std::optional<Similarity3> CurrentAlignment(sql::Connection& conn, const std::string& recon) {
  sql::Result r = conn.Query(
      "SELECT a.scale, a.rotation, a.translation FROM geolift.alignments a "
      "JOIN geolift.reconstructions c ON c.id = a.recon_id WHERE c.name = $1 AND a.is_current",
      recon);
  if (r.Rows() == 0) return std::nullopt;
  Similarity3 s;
  s.scale = r.Double(0, 0);
  const std::vector<double> rot = r.DoubleArray(0, 1), t = r.DoubleArray(0, 2);
  if (rot.size() != 9 || t.size() != 3) Fail("alignment of {} is malformed", recon);
  for (int i = 0; i < 9; ++i) s.rotation(i / 3, i % 3) = rot[i];
  s.translation = Eigen::Vector3d(t[0], t[1], t[2]);
  return s;
}

AlignmentScore ScoreAlignment(const SynthScene& scene, const Similarity3& estimated) {
  AlignmentScore score;
  const Eigen::Vector2d lo = scene.site_min_map, hi = scene.site_max_map, mid = 0.5 * (lo + hi);
  const std::vector<Eigen::Vector2d> probes = {lo,
                                               {hi.x(), lo.y()},
                                               hi,
                                               {lo.x(), hi.y()},
                                               {mid.x(), lo.y()},
                                               {hi.x(), mid.y()},
                                               {mid.x(), hi.y()},
                                               {lo.x(), mid.y()}};
  double sum = 0.0;
  for (const Eigen::Vector2d& p : probes) {
    const Eigen::Vector3d x_map(p.x(), p.y(), 0.0);
    const Eigen::Vector3d back = estimated.Apply(scene.sfm_from_map.Apply(x_map));
    const double e = (back - x_map).norm();
    score.edge_max_m = std::max(score.edge_max_m, e);
    sum += e;
  }
  score.edge_mean_m = sum / probes.size();
  const Eigen::Matrix3d d = estimated.rotation * scene.map_from_sfm.rotation.transpose();
  // atan2(sin, cos) of the angle: accurate near 0, where acos of the trace is not.
  const Eigen::Vector3d axis_sin(d(2, 1) - d(1, 2), d(0, 2) - d(2, 0), d(1, 0) - d(0, 1));
  score.rotation_deg = std::atan2(0.5 * axis_sin.norm(), 0.5 * (d.trace() - 1.0)) * 180.0 / kPi;
  score.scale_ratio = estimated.scale / scene.map_from_sfm.scale;
  return score;
}

MeshScore ScoreMeshes(sql::Connection& conn, const SynthScene& scene, const std::string& layer) {
  MeshScore score;
  // One row per face: its 2D centroid, its lowest and highest z and its projected area.
  sql::Result r = conn.Query(
      "WITH faces AS ("
      "  SELECT f.attributes->>'id' AS src, m.label_id, (ST_Dump(m.geom)).geom AS g"
      "  FROM geolift.meshes m JOIN geolift.features f ON f.id = m.feature_id"
      "  JOIN geolift.layers l ON l.id = f.layer_id WHERE l.name = $1) "
      "SELECT src, label_id, ST_X(ST_Centroid(g)), ST_Y(ST_Centroid(g)), ST_ZMin(g), ST_ZMax(g),"
      " ST_Area(g) FROM faces",
      layer);
  struct MeshFaces {
    int label_id = 0;
    double z_min = std::numeric_limits<double>::infinity();
    double z_max = -std::numeric_limits<double>::infinity();
    double ground_error_m = 0.0;
    int faces = 0;
  };
  std::map<int, MeshFaces> meshes;
  for (int i = 0; i < r.Rows(); ++i) {
    const std::string src(r.Text(i, 0));
    int id = 0;
    try {
      id = std::stoi(src);
    } catch (const std::exception&) {
      continue;
    }
    if (id < 1 || id > static_cast<int>(scene.polygons.size())) continue;
    MeshFaces& m = meshes[id];
    m.label_id = static_cast<int>(r.Int(i, 1));
    const double z0 = r.Double(i, 4), z1 = r.Double(i, 5);
    m.z_min = std::min(m.z_min, z0);
    m.z_max = std::max(m.z_max, z1);
    if (scene.Polygon(id).IsBuilding() || r.Double(i, 6) < 1e-6) continue;  // walls
    const Eigen::Vector2d c(r.Double(i, 2), r.Double(i, 3));
    const std::optional<double> truth = TrueGroundHeightAt(scene, c);
    if (!truth) continue;
    m.ground_error_m = std::max({m.ground_error_m, std::abs(z0 - *truth), std::abs(z1 - *truth)});
    ++m.faces;
  }
  std::vector<float> point_rel;
  for (const MapPolygon& polygon : scene.polygons) {
    auto it = meshes.find(polygon.id);
    if (!polygon.IsBuilding()) {
      if (it == meshes.end() || it->second.faces == 0) continue;
      ++score.ground_meshes;
      score.ground_faces += it->second.faces;
      const double e = it->second.ground_error_m;
      if (e > 0.05) ++score.ground_meshes_over_5cm;
      if (e > 0.10) ++score.ground_meshes_over_10cm;
      if (e >= score.ground_max_m) {
        score.ground_max_m = e;
        score.worst_ground = fmt::format("{} ({}): {:.3f} m", polygon.id, polygon.class_name, e);
      }
      continue;
    }
    if (it == meshes.end()) {
      ++score.buildings_without_mesh;
      continue;
    }
    const double true_roof = polygon.base_height_m + *polygon.height_m;
    const double rel = std::abs(it->second.z_max - true_roof) / *polygon.height_m;
    if (polygon.height_in_map) {
      ++score.attribute_roofs;
      score.attribute_roof_max_rel = std::max(score.attribute_roof_max_rel, rel);
    } else {
      ++score.point_roofs;
      score.point_roof_max_rel = std::max(score.point_roof_max_rel, rel);
      point_rel.push_back(static_cast<float>(rel));
    }
    const double base_error = std::abs(it->second.z_min - polygon.base_height_m);
    if (base_error >= score.base_max_m) {
      score.base_max_m = base_error;
      score.worst_base =
          fmt::format("{}: base at {:.3f} m, roof at {:.3f} m (true {} .. {})", polygon.id,
                      it->second.z_min, it->second.z_max, polygon.base_height_m, true_roof);
    }
  }
  score.point_roof_median_rel = Median(point_rel);
  return score;
}

ImageScore ScoreImages(const SynthScene& scene, const std::filesystem::path& context_dir) {
  ImageScore score;
  std::vector<float> abs_rel;
  int64_t delta_ok = 0, labels_ok = 0;
  double eval_delta_sum = 0.0, eval_abs_rel_sum = 0.0;
  int64_t eval_pixels = 0;
  std::map<int, std::pair<int64_t, int64_t>> by_truth;  // pixels, agreeing
  for (const SynthCamera& camera : scene.cameras) {
    const std::filesystem::path dir = context_dir / camera.name;
    const NpyArray depth = ReadNpy(dir / "depth.npy");
    const NpyArray labels = ReadNpy(dir / "labels.npy");
    const TruthMaps truth = RenderTruth(scene, camera);
    const size_t n = truth.depth_m.size();
    if (depth.Elements() != n || labels.Elements() != n) {
      Fail("{}: the context maps have {} and {} pixels, the camera {}", dir.string(),
           depth.Elements(), labels.Elements(), n);
    }
    const std::vector<float> pred = depth.AsFloat();
    const std::vector<int64_t> pred_labels = labels.AsInt64();
    ++score.images;
    score.pixels += static_cast<int64_t>(n);
    for (size_t i = 0; i < n; ++i) {
      auto& [class_pixels, class_ok] = by_truth[truth.labels[i]];
      ++class_pixels;
      if (pred_labels[i] == truth.labels[i]) {
        ++labels_ok;
        ++class_ok;
      }
      const double g = truth.depth_m[i];
      if (!std::isfinite(g)) continue;
      ++score.truth_depth_pixels;
      const double p = pred[i];
      if (!(std::isfinite(p) && p > 0.0)) {
        ++score.missing_depth_pixels;
        abs_rel.push_back(std::numeric_limits<float>::infinity());
        continue;
      }
      if (std::max(p / g, g / p) < 1.25) ++delta_ok;
      abs_rel.push_back(static_cast<float>(std::abs(p - g) / g));
    }
    const query::DepthMetrics eval = query::EvaluateDepth(pred, truth.depth_m);
    if (eval.valid_pixels > 0) {
      eval_pixels += eval.valid_pixels;
      eval_delta_sum += *eval.delta_1_25 * eval.valid_pixels;
      eval_abs_rel_sum += *eval.abs_rel * eval.valid_pixels;
    }
  }
  if (score.truth_depth_pixels > 0) {
    score.delta_1_25 = static_cast<double>(delta_ok) / score.truth_depth_pixels;
    score.median_abs_rel = Median(std::move(abs_rel));
  }
  if (score.pixels > 0) score.label_agreement = static_cast<double>(labels_ok) / score.pixels;
  for (const auto& [id, counts] : by_truth) {
    score.label_agreement_by_truth[id] = {counts.first,
                                          static_cast<double>(counts.second) / counts.first};
  }
  if (eval_pixels > 0) {
    score.eval_delta_1_25 = eval_delta_sum / eval_pixels;
    score.eval_abs_rel = eval_abs_rel_sum / eval_pixels;
  }
  return score;
}

std::string FormatScore(const PipelineScore& s, const Targets& t) {
  std::string out;
  auto row = [&](std::string_view name, std::string value, std::string target, bool ok) {
    out += fmt::format("  {:<44} {:>14}  {:<10} {}\n", name, value, target, Pass(ok));
  };
  auto info = [&](std::string_view name, std::string value) {
    out += fmt::format("  {:<44} {:>14}\n", name, value);
  };
  if (s.after_gcp) {
    info("after GCP: site-edge error max / mean (m)",
         fmt::format("{:.3f} / {:.3f}", s.after_gcp->edge_max_m, s.after_gcp->edge_mean_m));
    info("after GCP: rotation error (deg)", fmt::format("{:.4f}", s.after_gcp->rotation_deg));
  }
  if (s.after_icp) {
    row("after ICP: site-edge error max (m)", fmt::format("{:.3f}", s.after_icp->edge_max_m),
        fmt::format("<= {}", t.edge_m), s.after_icp->edge_max_m <= t.edge_m);
    info("after ICP: site-edge error mean (m)", fmt::format("{:.3f}", s.after_icp->edge_mean_m));
    row("after ICP: rotation error (deg)", fmt::format("{:.4f}", s.after_icp->rotation_deg),
        fmt::format("<= {}", t.rotation_deg), s.after_icp->rotation_deg <= t.rotation_deg);
  }
  const MeshScore& m = s.meshes;
  row(fmt::format("ground: max |error| over {} meshes (m)", m.ground_meshes),
      fmt::format("{:.3f}", m.ground_max_m), fmt::format("<= {}", t.ground_m),
      m.ground_max_m <= t.ground_m);
  info("ground: meshes off by > 5 cm / > 10 cm",
       fmt::format("{} / {}", m.ground_meshes_over_5cm, m.ground_meshes_over_10cm));
  info("ground: worst mesh", m.worst_ground);
  info(fmt::format("roofs from attributes ({}): max rel. error", m.attribute_roofs),
       fmt::format("{:.4f}", m.attribute_roof_max_rel));
  row(fmt::format("roofs from points ({}): max rel. error", m.point_roofs),
      fmt::format("{:.4f}", m.point_roof_max_rel), fmt::format("<= {}", t.point_roof_rel),
      m.point_roof_max_rel <= t.point_roof_rel);
  info("roofs from points: median rel. error", fmt::format("{:.4f}", m.point_roof_median_rel));
  info("building bases: max |error| (m)", fmt::format("{:.3f}", m.base_max_m));
  info("building bases: worst", m.worst_base);
  if (s.images) {
    const ImageScore& i = *s.images;
    row(fmt::format("depth: delta < 1.25 ({} images)", i.images),
        fmt::format("{:.4f}", i.delta_1_25), fmt::format(">= {}", t.delta_1_25),
        i.delta_1_25 >= t.delta_1_25);
    row("depth: median |relative error|", fmt::format("{:.4f}", i.median_abs_rel),
        fmt::format("<= {}", t.median_abs_rel), i.median_abs_rel <= t.median_abs_rel);
    info("depth: true hits without a rendered depth",
         fmt::format("{} of {}", i.missing_depth_pixels, i.truth_depth_pixels));
    if (i.eval_delta_1_25 && i.eval_abs_rel) {
      info("geolift eval (pixels valid in both): d<1.25 / abs rel",
           fmt::format("{:.4f} / {:.4f}", *i.eval_delta_1_25, *i.eval_abs_rel));
    }
    row("labels: agreement share", fmt::format("{:.4f}", i.label_agreement),
        fmt::format(">= {}", t.labels), i.label_agreement >= t.labels);
    static const char* kNames[] = {"unknown", "building", "plants", "pavement", "water", "sky"};
    for (const auto& [id, share] : i.label_agreement_by_truth) {
      const std::string name = id >= 0 && id < 6 ? kNames[id] : std::to_string(id);
      info(fmt::format("labels: true {} ({} px) agreeing", name, share.first),
           fmt::format("{:.4f}", share.second));
    }
  }
  return out;
}

nlohmann::json ScoreJson(const PipelineScore& s) {
  nlohmann::json j;
  auto alignment = [](const AlignmentScore& a) {
    return nlohmann::json{{"edge_max_m", a.edge_max_m},
                          {"edge_mean_m", a.edge_mean_m},
                          {"rotation_deg", a.rotation_deg},
                          {"scale_ratio", a.scale_ratio}};
  };
  if (s.after_gcp) j["after_gcp"] = alignment(*s.after_gcp);
  if (s.after_icp) j["after_icp"] = alignment(*s.after_icp);
  const MeshScore& m = s.meshes;
  j["ground"] = {{"meshes", m.ground_meshes},
                 {"max_m", m.ground_max_m},
                 {"over_5cm", m.ground_meshes_over_5cm},
                 {"over_10cm", m.ground_meshes_over_10cm},
                 {"worst", m.worst_ground}};
  j["roofs"] = {{"attribute", m.attribute_roofs},
                {"attribute_max_rel", m.attribute_roof_max_rel},
                {"points", m.point_roofs},
                {"points_max_rel", m.point_roof_max_rel},
                {"points_median_rel", m.point_roof_median_rel},
                {"buildings_without_mesh", m.buildings_without_mesh},
                {"base_max_m", m.base_max_m},
                {"worst_base", m.worst_base}};
  if (s.images) {
    const ImageScore& i = *s.images;
    j["images"] = {{"images", i.images},
                   {"pixels", i.pixels},
                   {"truth_depth_pixels", i.truth_depth_pixels},
                   {"missing_depth_pixels", i.missing_depth_pixels},
                   {"delta_1_25", i.delta_1_25},
                   {"median_abs_rel", i.median_abs_rel},
                   {"label_agreement", i.label_agreement}};
    for (const auto& [id, share] : i.label_agreement_by_truth) {
      j["images"]["label_agreement_by_truth"][std::to_string(id)] = {{"pixels", share.first},
                                                                     {"agreement", share.second}};
    }
  }
  return j;
}

}  // namespace geolift::synth
