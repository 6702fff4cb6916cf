#include "lift/rules.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <fstream>
#include <set>
#include <sstream>
#include <string_view>

#include "core/error.h"
#include "core/input_file.h"
#include "core/labels.h"

namespace geolift::lift {

extern const char* const kDefaultRulesYaml;  // generated from default_rules.yaml

namespace {

class Parser {
 public:
  explicit Parser(std::string where) : where_(std::move(where)) {}

  std::string At(const YAML::Node& node) const {
    const YAML::Mark mark = node.Mark();
    return mark.line >= 0 ? fmt::format("{}:{}", where_, mark.line + 1) : where_;
  }

  void Keys(const YAML::Node& map, std::initializer_list<const char*> allowed,
            const char* what) const {
    Keys(map, std::vector<const char*>(allowed), what);
  }
  void Keys(const YAML::Node& map, const std::vector<const char*>& allowed,
            const char* what) const {
    if (!map.IsMap()) Fail("{}: {} must be a mapping", At(map), what);
    for (const auto& entry : map) {
      const std::string key = entry.first.as<std::string>();
      if (std::none_of(allowed.begin(), allowed.end(), [&](const char* k) { return key == k; })) {
        std::string list;
        for (const char* k : allowed) list += (list.empty() ? "" : ", ") + std::string(k);
        Fail("{}: unknown key '{}' in {} (allowed: {})", At(entry.first), key, what, list);
      }
    }
  }

  double Number(const YAML::Node& node, const char* what) const {
    try {
      const double v = node.as<double>();
      if (!std::isfinite(v)) throw YAML::Exception(node.Mark(), "");
      return v;
    } catch (const YAML::Exception&) {
      Fail("{}: {} must be a number", At(node), what);
    }
  }

  int Integer(const YAML::Node& node, const char* what) const {
    try {
      return node.as<int>();
    } catch (const YAML::Exception&) {
      Fail("{}: {} must be a whole number", At(node), what);
    }
  }

  bool Bool(const YAML::Node& node, const char* what) const {
    try {
      return node.as<bool>();
    } catch (const YAML::Exception&) {
      Fail("{}: {} must be true or false", At(node), what);
    }
  }

  std::string Text(const YAML::Node& node, const char* what) const {
    if (!node.IsScalar()) Fail("{}: {} must be a plain value", At(node), what);
    return node.as<std::string>();
  }

  std::vector<std::string> TextList(const YAML::Node& node, const char* what) const {
    std::vector<std::string> out;
    if (node.IsScalar()) return {NormalizeLabelText(Text(node, what))};
    if (!node.IsSequence()) Fail("{}: {} must be a list", At(node), what);
    for (const auto& item : node) out.push_back(NormalizeLabelText(Text(item, what)));
    return out;
  }

  // The options of the point sources: those all share, and `extra` ones of the kind.
  void PointOptions(const YAML::Node& p, HeightSource& s, std::vector<const char*> extra,
                    const char* what) const {
    std::vector<const char*> allowed = {"percentile", "min_points", "classes", "cloud",
                                        "away_from_buildings_m"};
    allowed.insert(allowed.end(), extra.begin(), extra.end());
    Keys(p, allowed, what);
    auto has = [&](const char* key) {
      return std::find(extra.begin(), extra.end(), std::string_view(key)) != extra.end() && p[key];
    };
    if (p["percentile"]) s.percentile = Number(p["percentile"], "percentile");
    if (!(s.percentile >= 0 && s.percentile <= 100))
      Fail("{}: percentile must be within 0..100", At(p));
    if (has("buffer_m")) s.buffer_m = Number(p["buffer_m"], "buffer_m");
    if (s.buffer_m < 0) Fail("{}: buffer_m must not be negative", At(p));
    if (p["min_points"]) s.min_points = Integer(p["min_points"], "min_points");
    if (s.min_points < 1) Fail("{}: min_points must be at least 1", At(p));
    if (p["classes"]) {
      if (!p["classes"].IsSequence())
        Fail("{}: classes must be a list of LAS classes", At(p["classes"]));
      for (const auto& c : p["classes"]) {
        const int v = Integer(c, "a LAS class");
        if (v < 0 || v > 255) Fail("{}: LAS classes are 0..255", At(c));
        s.classes.push_back(v);
      }
    }
    if (p["cloud"]) {
      const std::string cloud = Text(p["cloud"], "cloud");
      if (cloud == "any")
        s.cloud = HeightSource::Cloud::kAny;
      else if (cloud == "classified")
        s.cloud = HeightSource::Cloud::kClassified;
      else if (cloud == "unclassified")
        s.cloud = HeightSource::Cloud::kUnclassified;
      else
        Fail("{}: cloud must be any, classified or unclassified", At(p["cloud"]));
    }
    auto positive = [&](const char* key, double& value) {
      if (!has(key)) return;
      value = Number(p[key], key);
      if (!(value > 0)) Fail("{}: {} must be positive", At(p[key]), key);
    };
    if (p["away_from_buildings_m"]) {
      s.away_from_buildings_m = Number(p["away_from_buildings_m"], "away_from_buildings_m");
      if (s.away_from_buildings_m < 0)
        Fail("{}: away_from_buildings_m must not be negative", At(p["away_from_buildings_m"]));
    }
    positive("cell_m", s.cell_m);
    positive("max_cell_range_m", s.max_cell_range_m);
    positive("edge_m", s.edge_m);
    positive("bin_m", s.bin_m);
    positive("max_distance_m", s.max_distance_m);
    if (has("min_coverage")) {
      s.min_coverage = Number(p["min_coverage"], "min_coverage");
      if (!(s.min_coverage >= 0 && s.min_coverage <= 1))
        Fail("{}: min_coverage must be within 0..1", At(p["min_coverage"]));
    }
    if (has("min_height_m")) {
      s.min_height_m = Number(p["min_height_m"], "min_height_m");
      if (s.min_height_m < 0) Fail("{}: min_height_m must not be negative", At(p["min_height_m"]));
    }
    if (has("min_bin_points")) s.min_bin_points = Integer(p["min_bin_points"], "min_bin_points");
    if (s.min_bin_points < 2) Fail("{}: min_bin_points must be at least 2", At(p));
    if (has("min_bins")) s.min_bins = Integer(p["min_bins"], "min_bins");
    if (s.min_bins < 1) Fail("{}: min_bins must be at least 1", At(p));
  }

  HeightSource Source(const YAML::Node& node) const {
    if (!node.IsMap() || node.size() == 0)
      Fail("{}: a height source is a mapping such as {{default_m: 0}}", At(node));
    HeightSource s;
    if (node["height_field"]) {
      Keys(node, {"height_field"}, "a height_field source");
      s.kind = HeightSource::Kind::kHeightField;
    } else if (node["attribute"]) {
      Keys(node, {"attribute", "unit"}, "an attribute source");
      s.kind = HeightSource::Kind::kAttribute;
      s.attribute = Text(node["attribute"], "attribute");
      if (node["unit"]) {
        const std::string unit = Text(node["unit"], "unit");
        static const std::map<std::string, double> kUnits = {
            {"m", 1.0}, {"dm", 0.1}, {"cm", 0.01}, {"mm", 0.001}, {"ft", 0.3048}};
        auto it = kUnits.find(unit);
        if (it == kUnits.end())
          Fail("{}: unit '{}' is not one of m, dm, cm, mm, ft", At(node["unit"]), unit);
        s.unit_m = it->second;
      }
    } else if (node["levels"]) {
      Keys(node, {"levels", "level_height_m"}, "a levels source");
      s.kind = HeightSource::Kind::kLevels;
      s.attribute = Text(node["levels"], "levels");
      if (node["level_height_m"])
        s.level_height_m = Number(node["level_height_m"], "level_height_m");
      if (!(s.level_height_m > 0)) Fail("{}: level_height_m must be positive", At(node));
    } else if (node["points"]) {
      Keys(node, {"points"}, "a points source");
      s.kind = HeightSource::Kind::kPoints;
      PointOptions(node["points"], s, {"buffer_m"}, "points");
    } else if (node["roof_points"]) {
      Keys(node, {"roof_points"}, "a roof_points source");
      s.kind = HeightSource::Kind::kRoofPoints;
      s.min_points = 10;
      PointOptions(node["roof_points"], s,
                   {"cell_m", "min_coverage", "max_cell_range_m", "min_height_m"}, "roof_points");
    } else if (node["facade_top"]) {
      Keys(node, {"facade_top"}, "a facade_top source");
      s.kind = HeightSource::Kind::kFacadeTop;
      s.percentile = 90;
      s.min_points = 20;
      PointOptions(node["facade_top"], s, {"edge_m", "bin_m", "min_bin_points", "min_bins"},
                   "facade_top");
    } else if (node["ground_around"]) {
      Keys(node, {"ground_around"}, "a ground_around source");
      s.kind = HeightSource::Kind::kGroundAround;
      s.buffer_m = 3.0;
      PointOptions(node["ground_around"], s, {"buffer_m"}, "ground_around");
      if (!(s.buffer_m > 0)) Fail("{}: buffer_m must be positive", At(node["ground_around"]));
    } else if (node["interpolated"]) {
      Keys(node, {"interpolated"}, "an interpolated source");
      s.kind = HeightSource::Kind::kInterpolated;
      s.min_points = 1;
      PointOptions(node["interpolated"], s, {"max_distance_m"}, "interpolated");
    } else if (node["terrain"]) {
      Keys(node, {"terrain"}, "a terrain source");
      s.kind = HeightSource::Kind::kTerrain;
    } else if (node["default_m"]) {
      Keys(node, {"default_m"}, "a default source");
      s.kind = HeightSource::Kind::kDefault;
      s.value_m = Number(node["default_m"], "default_m");
    } else {
      Fail(
          "{}: unknown height source (use height_field, attribute, levels, points, roof_points, "
          "facade_top, ground_around, interpolated, terrain or default_m)",
          At(node));
    }
    return s;
  }

  std::vector<HeightSource> Sources(const YAML::Node& node, const char* what) const {
    if (!node.IsSequence()) Fail("{}: {} must be a list of height sources", At(node), what);
    std::vector<HeightSource> out;
    for (const auto& item : node) out.push_back(Source(item));
    return out;
  }

  Rule ParseRule(const YAML::Node& node) const {
    Keys(node,
         {"name", "match", "lift", "roof", "base", "height", "surface", "vertex_radius_m",
          "tin_tolerance_m", "max_tin_points", "tin_min_points", "stitch", "rise_m",
          "min_building_height_m"},
         "a rule");
    Rule r;
    if (!node["name"]) Fail("{}: a rule needs a name", At(node));
    r.name = Text(node["name"], "name");
    if (node["match"]) {
      const YAML::Node m = node["match"];
      if (!m.IsNull()) {
        Keys(m, {"labels", "layers", "attributes"}, "match");
        if (m["labels"]) r.match.labels = TextList(m["labels"], "labels");
        if (m["layers"]) r.match.layers = TextList(m["layers"], "layers");
        if (m["attributes"]) {
          if (!m["attributes"].IsMap())
            Fail("{}: attributes must map names to values", At(m["attributes"]));
          for (const auto& entry : m["attributes"]) {
            r.match.attributes[entry.first.as<std::string>()] =
                TextList(entry.second, "attribute values");
          }
        }
      }
    }
    if (!node["lift"])
      Fail("{}: rule '{}' needs `lift: building|ground|stairs|skip`", At(node), r.name);
    const std::string kind = Text(node["lift"], "lift");
    if (kind == "building")
      r.kind = LiftKind::kBuilding;
    else if (kind == "ground")
      r.kind = LiftKind::kGround;
    else if (kind == "stairs")
      r.kind = LiftKind::kStairs;
    else if (kind == "skip")
      r.kind = LiftKind::kSkip;
    else
      Fail("{}: lift must be building, ground, stairs or skip, not '{}'", At(node["lift"]), kind);
    auto only_for = [&](const char* key, std::initializer_list<LiftKind> kinds) {
      if (node[key] && std::find(kinds.begin(), kinds.end(), r.kind) == kinds.end()) {
        Fail("{}: '{}' does not apply to a rule with lift: {}", At(node[key]), key, kind);
      }
    };
    only_for("roof", {LiftKind::kBuilding});
    only_for("base", {LiftKind::kBuilding});
    only_for("min_building_height_m", {LiftKind::kBuilding});
    only_for("height", {LiftKind::kGround, LiftKind::kStairs});
    only_for("surface", {LiftKind::kGround});
    only_for("rise_m", {LiftKind::kStairs});
    if (node["roof"]) r.roof = Sources(node["roof"], "roof");
    if (node["base"]) r.base = Sources(node["base"], "base");
    for (const auto& list : {std::cref(r.roof), std::cref(r.height)}) {
      for (const HeightSource& src : list.get()) {
        if (src.kind == HeightSource::Kind::kTerrain)
          Fail("{}: `terrain` is a source for a building's base only", At(node));
      }
    }
    if (node["height"]) r.height = Sources(node["height"], "height");
    if (node["surface"]) {
      const std::string mode = Text(node["surface"], "surface");
      if (mode == "flat")
        r.surface = SurfaceMode::kFlat;
      else if (mode == "tilted")
        r.surface = SurfaceMode::kTilted;
      else if (mode == "vertices")
        r.surface = SurfaceMode::kVertices;
      else if (mode == "tin")
        r.surface = SurfaceMode::kTin;
      else
        Fail("{}: surface must be flat, tilted, vertices or tin, not '{}'", At(node["surface"]),
             mode);
    }
    if (node["vertex_radius_m"])
      r.vertex_radius_m = Number(node["vertex_radius_m"], "vertex_radius_m");
    if (node["tin_tolerance_m"])
      r.tin_tolerance_m = Number(node["tin_tolerance_m"], "tin_tolerance_m");
    if (node["max_tin_points"])
      r.max_tin_points = Integer(node["max_tin_points"], "max_tin_points");
    if (node["tin_min_points"])
      r.tin_min_points = Integer(node["tin_min_points"], "tin_min_points");
    if (node["stitch"]) r.stitch = Bool(node["stitch"], "stitch");
    if (node["rise_m"]) r.rise_m = Number(node["rise_m"], "rise_m");
    if (node["min_building_height_m"])
      r.min_building_height_m = Number(node["min_building_height_m"], "min_building_height_m");
    if (!(r.vertex_radius_m > 0) || !(r.tin_tolerance_m > 0) || r.max_tin_points < 0 ||
        r.tin_min_points < 1 || !(r.rise_m > 0) || !(r.min_building_height_m >= 0)) {
      Fail("{}: rule '{}': radii, tolerances and the step rise must be positive", At(node), r.name);
    }
    return r;
  }

 private:
  std::string where_;
};

bool Contains(const std::vector<std::string>& list, const std::string& value) {
  return std::find(list.begin(), list.end(), value) != list.end();
}

}  // namespace

std::set<std::string> Rules::AttributeNames() const {
  std::set<std::string> names;
  for (const Rule& rule : rules) {
    for (const auto& [name, values] : rule.match.attributes) names.insert(name);
    for (const auto* sources : {&rule.roof, &rule.base, &rule.height}) {
      for (const HeightSource& h : *sources) {
        if (h.kind == HeightSource::Kind::kAttribute || h.kind == HeightSource::Kind::kLevels)
          names.insert(h.attribute);
      }
    }
  }
  return names;
}

const Rule* Rules::Find(const std::string& label, const std::string& layer,
                        const std::map<std::string, std::string>& attributes) const {
  const std::string label_n = NormalizeLabelText(label), layer_n = NormalizeLabelText(layer);
  for (const Rule& rule : rules) {
    if (!rule.match.labels.empty() && !Contains(rule.match.labels, label_n)) continue;
    if (!rule.match.layers.empty() && !Contains(rule.match.layers, layer_n)) continue;
    bool ok = true;
    for (const auto& [name, values] : rule.match.attributes) {
      auto it = attributes.find(name);
      if (it == attributes.end() || !Contains(values, NormalizeLabelText(it->second))) {
        ok = false;
        break;
      }
    }
    if (ok) return &rule;
  }
  return nullptr;
}

Rules ParseRules(const std::string& yaml, const std::string& where) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    Fail("{}:{}: not valid YAML: {}", where, e.mark.line + 1, e.msg);
  }
  Parser p(where);
  if (!root.IsMap()) Fail("{}: the rules file must be a mapping with a `rules:` list", where);
  p.Keys(root, {"stitch_threshold_m", "terrain_default_m", "point_sources", "overlaps", "rules"},
         "the rules file");
  Rules out;
  out.source = where;
  if (root["stitch_threshold_m"])
    out.stitch_threshold_m = p.Number(root["stitch_threshold_m"], "stitch_threshold_m");
  if (!(out.stitch_threshold_m >= 0)) Fail("{}: stitch_threshold_m must not be negative", where);
  if (root["terrain_default_m"])
    out.terrain_default_m = p.Number(root["terrain_default_m"], "terrain_default_m");
  if (root["point_sources"]) {
    const YAML::Node ps = root["point_sources"];
    if (!(ps.IsScalar() && ps.as<std::string>() == "all")) {
      if (!ps.IsSequence())
        Fail("{}: point_sources is `all` or a list of reconstruction names", p.At(ps));
      for (const auto& item : ps)
        out.point_sources.push_back(p.Text(item, "a reconstruction name"));
    }
  }
  if (const YAML::Node ov = root["overlaps"]) {
    p.Keys(ov, {"resolve", "priority", "tolerance_m"}, "overlaps");
    if (ov["resolve"]) out.resolve_overlaps = p.Bool(ov["resolve"], "overlaps: resolve");
    if (ov["priority"]) {
      out.overlap_priority = p.TextList(ov["priority"], "overlaps: priority");
      std::set<std::string> seen;
      for (const std::string& label : out.overlap_priority) {
        if (!seen.insert(label).second)
          Fail("{}: overlaps: priority names '{}' twice", p.At(ov["priority"]), label);
      }
    }
    if (ov["tolerance_m"]) {
      out.overlap_tolerance_m = p.Number(ov["tolerance_m"], "overlaps: tolerance_m");
      if (!(out.overlap_tolerance_m >= 0 && out.overlap_tolerance_m <= 1))
        Fail("{}: overlaps: tolerance_m must be between 0 and 1 m", p.At(ov["tolerance_m"]));
    }
  }
  if (!root["rules"] || !root["rules"].IsSequence())
    Fail("{}: the rules file needs a `rules:` list", where);
  std::set<std::string> names;
  for (const auto& node : root["rules"]) {
    Rule r = p.ParseRule(node);
    if (!names.insert(r.name).second) Fail("{}: two rules are named '{}'", p.At(node), r.name);
    out.rules.push_back(std::move(r));
  }
  return out;
}

Rules LoadRules(const std::string& path) { return ParseRules(ReadTextFile(path), path); }

const std::string& DefaultRulesYaml() {
  static const std::string kText = kDefaultRulesYaml;
  return kText;
}

Rules DefaultRules() { return ParseRules(DefaultRulesYaml(), "default rules"); }

const char* LiftKindName(LiftKind kind) {
  switch (kind) {
    case LiftKind::kBuilding:
      return "building";
    case LiftKind::kGround:
      return "ground";
    case LiftKind::kStairs:
      return "stairs";
    case LiftKind::kSkip:
      return "skip";
  }
  return "?";
}

const char* SurfaceModeName(SurfaceMode mode) {
  switch (mode) {
    case SurfaceMode::kFlat:
      return "flat";
    case SurfaceMode::kTilted:
      return "tilted";
    case SurfaceMode::kVertices:
      return "vertices";
    case SurfaceMode::kTin:
      return "tin";
  }
  return "?";
}

}  // namespace geolift::lift
