#include "detect/context_report.h"

#include <algorithm>

#include "core/error.h"

namespace geolift::detect {
namespace {

nlohmann::json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

std::string LabelName(int id, const std::map<int, std::string>& names) {
  const auto it = names.find(id);
  return it == names.end() ? std::to_string(id) : it->second;
}

nlohmann::json HitJson(const SurfaceHit& h, const Eigen::Vector3d& origin_map,
                       const std::map<int, std::string>& names) {
  return {{"range_m", h.range_m},
          {"depth_m", h.depth_m},
          {"point_map", Vec(h.point_local + origin_map)},
          {"normal", Vec(h.normal_local)},
          {"label", LabelName(h.label_id, names)},
          {"feature_id", h.feature_id}};
}

nlohmann::json Estimate(bool valid, double height_m, const SurfaceHit* hit,
                        const ContextOptions& o) {
  if (!valid) return {{"valid", false}};
  const bool w = IsWalkableLabel(hit->label_id), n = IsHorizontal(hit->normal_local, o);
  return {{"valid", true},
          {"height_m", height_m},
          {"height_error_m", height_m - o.prior_height_m},
          {"walkable_label", w},
          {"horizontal", n},
          {"walkable", w && n}};
}

}  // namespace

std::vector<DetectionContext> ComputeImageContexts(
    const query::RayScene& scene, const Eigen::Vector3d& origin_map, const PosedCamera& camera,
    const ImageDetections& detections, const ContextOptions& options, const std::string& where) {
  options.Check();
  for (size_t k = 0; k < detections.detections.size(); ++k) {
    const Detection& d = detections.detections[k];
    CheckBoxInImage(d.box, camera.camera.width, camera.camera.height, where, detections.image, k);
    if (d.component >= options.Components())
      Fail("{}: image {}, detection {}: component {} but only {} component height factors", where,
           detections.image, k, d.component, options.Components());
  }
  std::vector<DetectionContext> out;
  if (detections.detections.empty()) return out;
  LocalView view{camera.camera, query::CamFromLocal(camera.cam_from_map, origin_map)};
  query::RenderOptions render;
  render.depth = render.range = render.feature_ids = false;
  query::ContextMaps maps;
  scene.Render(query::PixelRays(camera.camera), view.cam_from_local, maps, render);
  for (const Detection& d : detections.detections)
    out.push_back(ComputeDetectionContext(scene, view, maps, d, options));
  return out;
}

nlohmann::json ContextToJson(const DetectionContext& c, const ContextOptions& o,
                             const Eigen::Vector3d& origin_map,
                             const std::map<int, std::string>& names) {
  const Box& b = c.detection.box;
  const Box& fb = c.full_body;
  nlohmann::json hits = nlohmann::json::array();
  for (size_t k = 0; k < c.foot.hits.size(); ++k) {
    nlohmann::json h = HitJson(c.foot.hits[k], origin_map, names);
    h["height_m"] = c.foot.heights_m[k];
    hits.push_back(h);
  }
  nlohmann::json foot = Estimate(c.foot.Valid(), c.foot.Valid() ? c.foot.HeightM() : 0,
                                 c.foot.Valid() ? &c.foot.Contact() : nullptr, o);
  foot["pixel"] = {c.foot.pixel.x(), c.foot.pixel.y()};
  foot["hits"] = hits;
  foot["chosen"] = c.foot.Valid() ? nlohmann::json(c.foot.chosen) : nlohmann::json(nullptr);
  if (c.foot.Valid()) foot["contact"] = HitJson(c.foot.Contact(), origin_map, names);
  const PriorEstimate& p = c.prior;
  nlohmann::json prior =
      Estimate(p.Valid(), p.HeightM(), p.below_head ? &*p.below_head : nullptr, o);
  prior["depth_m"] = p.depth_m;
  prior["depth_near_m"] = p.depth_near_m;
  prior["depth_far_m"] = p.depth_far_m;
  prior["top_ray_hit"] =
      p.top_ray_hit ? HitJson(*p.top_ray_hit, origin_map, names) : nlohmann::json(nullptr);
  prior["behind_model"] = p.behind_model;
  prior["head_map"] = Vec(p.head_local + origin_map);
  prior["below_head"] =
      p.below_head ? HitJson(*p.below_head, origin_map, names) : nlohmann::json(nullptr);
  nlohmann::json regions;
  const char* region_names[] = {"top", "centre", "bottom"};
  const char* label_names[] = {"building", "plants", "pavement", "water", "sky"};
  const char* normal_names[] = {"up", "wall_left", "wall_facing", "wall_right"};
  for (int r = 0; r < 3; ++r) {
    nlohmann::json labels, normals;
    for (int k = 0; k < ContextOptions::kLabelBins; ++k)
      labels[label_names[k]] = c.regions[r].labels[k];
    for (int k = 0; k < ContextOptions::kNormalBins; ++k)
      normals[normal_names[k]] = c.regions[r].normals[k];
    regions[region_names[r]] = {
        {"pixels", c.regions[r].pixels}, {"labels", labels}, {"normals", normals}};
  }
  return {{"box", {b.x0, b.y0, b.x1, b.y1}},
          {"score", c.detection.score},
          {"component", c.detection.component},
          {"image_height_px", c.image_height_px},
          {"full_body_box", {fb.x0, fb.y0, fb.x1, fb.y1}},
          {"foot", foot},
          {"prior", prior},
          {"regions", regions},
          {"features", AssembleFeatures(c, o)}};
}

nlohmann::json ContextOptionsToJson(const ContextOptions& o) {
  return {{"prior_height_m", o.prior_height_m},
          {"prior_height_sd_m", o.prior_height_sd_m},
          {"prior_sds", o.prior_sds},
          {"component_height_factors", o.component_height_factors},
          {"horizontal_max_tilt_deg", o.horizontal_max_tilt_deg},
          {"wall_max_tilt_deg", o.wall_max_tilt_deg},
          {"frontal_half_angle_deg", o.frontal_half_angle_deg},
          {"max_height_error_m", o.max_height_error_m},
          {"max_foot_hits", o.max_foot_hits}};
}

nlohmann::json FeatureLegend(const ContextOptions& o, const std::string& detections_file,
                             const std::vector<LegendImage>& images,
                             const std::vector<std::string>& skipped_images) {
  nlohmann::json columns = nlohmann::json::array();
  const std::vector<std::string> names = FeatureNames(o);
  for (size_t k = 0; k < names.size(); ++k) columns.push_back({{"index", k}, {"name", names[k]}});
  nlohmann::json rows = nlohmann::json::array();
  size_t total = 0;
  for (const auto& i : images) {
    rows.push_back({{"image", i.image}, {"first_row", i.first_row}, {"rows", i.rows}});
    total += i.rows;
  }
  return {{"layout", "F = [s, F_i, F_o, F_b] (docs/detection_context.md)"},
          {"dtype", "float32"},
          {"rows", total},
          {"dimensions", o.Dimensions()},
          {"components", o.Components()},
          {"columns", columns},
          {"options", ContextOptionsToJson(o)},
          {"detections", detections_file},
          {"images", rows},
          {"skipped_images", skipped_images}};
}

std::vector<size_t> GroupColumns(const std::string& group, size_t dimensions) {
  if (dimensions < 9 || (dimensions - 9) % (3 * ContextOptions::kRegionBins) != 0)
    Fail("{} columns is not the layout 9 + 27 K of geolift detect-context's features", dimensions);
  ContextOptions o;
  o.component_height_factors.assign((dimensions - 9) / (3 * ContextOptions::kRegionBins), 1.0);
  const std::vector<std::string> names = FeatureNames(o);
  std::vector<size_t> out;
  auto has = [](const std::string& s, const char* part) {
    return s.find(part) != std::string::npos;
  };
  for (size_t k = 0; k < names.size(); ++k) {
    const std::string& n = names[k];
    const bool in = group == "score"     ? n == "score"
                    : group == "foot"    ? n.rfind("foot.", 0) == 0
                    : group == "prior"   ? n.rfind("prior.", 0) == 0
                    : group == "boxes"   ? n[0] == 'c'
                    : group == "labels"  ? has(n, ".label.")
                    : group == "normals" ? has(n, ".normal.")
                                         : false;
    if (in) out.push_back(k);
  }
  if (out.empty())
    Fail("unknown feature group '{}': the groups are score, foot, prior, boxes, labels, normals",
         group);
  return out;
}

}  // namespace geolift::detect
