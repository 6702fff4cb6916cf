#include "query/eval.h"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <unordered_map>

#include "core/error.h"

namespace geolift::query {
namespace {

bool ValidDepth(double d) { return std::isfinite(d) && d > 0; }

nlohmann::json OrNull(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

std::string Fixed(const std::optional<double>& v) { return v ? fmt::format("{:.4f}", *v) : "-"; }

std::string Share(int64_t part, int64_t whole) {
  return whole > 0 ? fmt::format("{:.2f}%", 100.0 * static_cast<double>(part) / whole) : "-";
}

}  // namespace

void DepthEvalOptions::Check() const {
  for (const auto& [flag, value] :
       {std::pair{"--min-depth", min_depth_m}, std::pair{"--max-depth", max_depth_m}}) {
    if (value && (!std::isfinite(*value) || *value < 0))
      FailUsage("{} {} is not a depth: give a finite number >= 0", flag, *value);
  }
  if (min_depth_m && max_depth_m && *min_depth_m >= *max_depth_m)
    FailUsage("--min-depth {} must be below --max-depth {}", *min_depth_m, *max_depth_m);
}

DepthMetrics EvaluateDepth(std::span<const float> pred, std::span<const float> gt,
                           const DepthEvalOptions& options) {
  options.Check();
  if (pred.size() != gt.size())
    Fail("the depth maps differ in size: {} predicted pixels, {} ground truth", pred.size(),
         gt.size());
  const double lo = options.min_depth_m.value_or(0);
  const double hi = options.max_depth_m.value_or(std::numeric_limits<double>::infinity());
  constexpr double kT1 = 1.25, kT2 = 1.25 * 1.25, kT3 = 1.25 * 1.25 * 1.25;  // exact in binary
  DepthMetrics m;
  m.pixels = static_cast<int64_t>(gt.size());
  int64_t d1 = 0, d2 = 0, d3 = 0;
  double abs_rel = 0, sq = 0, log_sq = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    const double g = gt[i], p = pred[i];
    if (!ValidDepth(g)) {
      ++m.no_gt_pixels;
      continue;
    }
    if (g < lo || g > hi) {
      ++m.out_of_range_pixels;
      continue;
    }
    if (!ValidDepth(p)) {
      ++m.no_pred_pixels;
      continue;
    }
    ++m.valid_pixels;
    const double delta = std::max(p / g, g / p);
    d1 += delta < kT1;
    d2 += delta < kT2;
    d3 += delta < kT3;
    abs_rel += std::abs(p - g) / g;
    sq += (p - g) * (p - g);
    const double log_diff = std::log(p) - std::log(g);
    log_sq += log_diff * log_diff;
  }
  if (m.valid_pixels > 0) {
    const double n = static_cast<double>(m.valid_pixels);
    m.delta_1_25 = d1 / n;
    m.delta_1_25_2 = d2 / n;
    m.delta_1_25_3 = d3 / n;
    m.abs_rel = abs_rel / n;
    m.rmse_m = std::sqrt(sq / n);
    m.log_rmse = std::sqrt(log_sq / n);
  }
  return m;
}

nlohmann::json DepthMetricsJson(const DepthMetrics& m) {
  return {{"delta_1_25", OrNull(m.delta_1_25)},
          {"delta_1_25_2", OrNull(m.delta_1_25_2)},
          {"delta_1_25_3", OrNull(m.delta_1_25_3)},
          {"abs_rel", OrNull(m.abs_rel)},
          {"rmse_m", OrNull(m.rmse_m)},
          {"log_rmse", OrNull(m.log_rmse)},
          {"valid_pixels", m.valid_pixels},
          {"valid_share", m.ValidShare()},
          {"pixels", m.pixels}};
}

std::string FormatDepthMetrics(const DepthMetrics& m) {
  std::string out = fmt::format("  {:<16}{} of {} ({})\n", "valid pixels", m.valid_pixels, m.pixels,
                                Share(m.valid_pixels, m.pixels));
  if (m.valid_pixels < m.pixels) {
    out += fmt::format(
        "  {:<16}{} without ground truth, {} outside the depth range, {} without a "
        "prediction\n",
        "left out", m.no_gt_pixels, m.out_of_range_pixels, m.no_pred_pixels);
  }
  out += fmt::format("  {:<16}{:>10}\n", "delta < 1.25", Fixed(m.delta_1_25));
  out += fmt::format("  {:<16}{:>10}\n", "delta < 1.25^2", Fixed(m.delta_1_25_2));
  out += fmt::format("  {:<16}{:>10}\n", "delta < 1.25^3", Fixed(m.delta_1_25_3));
  out += fmt::format("  {:<16}{:>10}\n", "abs rel", Fixed(m.abs_rel));
  out += fmt::format("  {:<16}{:>10}{}\n", "rmse", Fixed(m.rmse_m), m.rmse_m ? " m" : "");
  out += fmt::format("  {:<16}{:>10}\n", "log rmse", Fixed(m.log_rmse));
  return out;
}

int64_t LabelMetrics::PresentClasses() const {
  return std::count_if(classes.begin(), classes.end(),
                       [](const ClassIou& c) { return c.iou.has_value(); });
}

namespace {

struct ClassCounts {
  int64_t gt = 0, pred = 0, both = 0;
  bool seen = false;  // the id occurs somewhere (possibly only where gt is ignored)
};

// Per-id counters: a flat table when the ids span a small range (the usual 0..255), else a hash
// map.
class CountTable {
 public:
  CountTable(std::span<const int64_t> a, std::span<const int64_t> b) {
    if (a.empty() && b.empty()) return;
    int64_t lo = std::numeric_limits<int64_t>::max(), hi = std::numeric_limits<int64_t>::min();
    for (auto s : {a, b}) {
      for (int64_t v : s) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
    const uint64_t span = static_cast<uint64_t>(hi) - static_cast<uint64_t>(lo);
    if (span < (uint64_t{1} << 20)) {
      base_ = lo;
      dense_.resize(span + 1);
      use_dense_ = true;
    }
  }

  ClassCounts& operator[](int64_t id) {
    ClassCounts& c =
        use_dense_ ? dense_[static_cast<uint64_t>(id) - static_cast<uint64_t>(base_)] : sparse_[id];
    c.seen = true;
    return c;
  }

  template <typename F>
  void ForEachSeen(F&& f) const {
    if (use_dense_) {
      for (size_t i = 0; i < dense_.size(); ++i) {
        if (dense_[i].seen) f(static_cast<int64_t>(static_cast<uint64_t>(base_) + i), dense_[i]);
      }
    } else {
      for (const auto& [id, c] : sparse_) f(id, c);
    }
  }

 private:
  bool use_dense_ = false;
  int64_t base_ = 0;
  std::vector<ClassCounts> dense_;
  std::unordered_map<int64_t, ClassCounts> sparse_;
};

}  // namespace

LabelMetrics EvaluateLabels(std::span<const int64_t> pred, std::span<const int64_t> gt,
                            const LabelEvalOptions& options) {
  if (pred.size() != gt.size())
    Fail("the label maps differ in size: {} predicted pixels, {} ground truth", pred.size(),
         gt.size());
  const std::set<int64_t> ignored(options.ignore_ids.begin(), options.ignore_ids.end());
  CountTable counts(pred, gt);
  LabelMetrics m;
  int64_t correct = 0;
  // The usual case, nothing ignored, without a set lookup per pixel.
  const bool any_ignored = !ignored.empty();
  for (size_t i = 0; i < gt.size(); ++i) {
    const int64_t g = gt[i], p = pred[i];
    if (any_ignored && ignored.count(g) > 0) {
      ++m.ignored_pixels;
      counts[p];  // seen, not counted
      continue;
    }
    ++m.pixels;
    ++counts[g].gt;
    ClassCounts& cp = counts[p];
    ++cp.pred;
    if (p == g) {
      ++cp.both;
      ++correct;
    }
  }
  std::map<int64_t, ClassIou> classes;
  for (const auto& [id, name] : options.names) {
    classes[id].id = id;
    classes[id].name = name;
  }
  counts.ForEachSeen([&](int64_t id, const ClassCounts& c) {
    ClassIou& out = classes[id];
    out.id = id;
    out.gt_pixels = c.gt;
    out.pred_pixels = c.pred;
    out.intersection = c.both;
  });
  double iou_sum = 0;
  int64_t present = 0;
  for (auto& [id, c] : classes) {
    if (ignored.count(id) > 0) continue;
    if (c.name.empty()) c.name = std::to_string(id);
    const int64_t union_pixels = c.gt_pixels + c.pred_pixels - c.intersection;
    if (union_pixels > 0) {
      c.iou = static_cast<double>(c.intersection) / static_cast<double>(union_pixels);
      iou_sum += *c.iou;
      ++present;
    }
    m.classes.push_back(std::move(c));
  }
  if (present > 0) m.mean_iou = iou_sum / static_cast<double>(present);
  if (m.pixels > 0) m.pixel_accuracy = static_cast<double>(correct) / static_cast<double>(m.pixels);
  return m;
}

nlohmann::json LabelMetricsJson(const LabelMetrics& m) {
  nlohmann::json classes = nlohmann::json::array();
  for (const ClassIou& c : m.classes) {
    classes.push_back({{"id", c.id},
                       {"name", c.name},
                       {"iou", OrNull(c.iou)},
                       {"gt_pixels", c.gt_pixels},
                       {"pred_pixels", c.pred_pixels}});
  }
  return {{"classes", std::move(classes)},
          {"mean_iou", OrNull(m.mean_iou)},
          {"pixel_accuracy", OrNull(m.pixel_accuracy)},
          {"pixels", m.pixels},
          {"ignored_pixels", m.ignored_pixels}};
}

std::string FormatLabelMetrics(const LabelMetrics& m) {
  size_t name_width = 5;
  for (const ClassIou& c : m.classes) name_width = std::max(name_width, c.name.size());
  std::string out = fmt::format("  {:>6}  {:<{}}  {:>8}  {:>12}  {:>12}\n", "id", "class",
                                name_width, "IoU", "gt pixels", "pred pixels");
  for (const ClassIou& c : m.classes) {
    out +=
        fmt::format("  {:>6}  {:<{}}  {:>8}  {:>12}  {:>12}\n", c.id, c.name, name_width,
                    c.iou ? fmt::format("{:.4f}", *c.iou) : "absent", c.gt_pixels, c.pred_pixels);
  }
  out += fmt::format("  {:<16}{} ({} of {} classes present)\n", "mean IoU", Fixed(m.mean_iou),
                     m.PresentClasses(), m.classes.size());
  out += fmt::format("  {:<16}{}\n", "pixel accuracy", Fixed(m.pixel_accuracy));
  out += fmt::format("  {:<16}{}", "pixels", m.pixels);
  if (m.ignored_pixels > 0) out += fmt::format(" ({} more ignored)", m.ignored_pixels);
  out += "\n";
  return out;
}

std::map<int64_t, std::string> ParseLabelLegend(const nlohmann::json& doc,
                                                const std::string& where) {
  std::map<int64_t, std::string> out;
  auto add = [&](int64_t id, const nlohmann::json& value, const std::string& entry) {
    const nlohmann::json* name = &value;
    if (value.is_object()) {
      auto it = value.find("name");
      if (it == value.end()) Fail("{}: entry {} has no \"name\"", where, entry);
      name = &*it;
    }
    if (!name->is_string() || name->get<std::string>().empty())
      Fail("{}: entry {}: the class name must be a non-empty string", where, entry);
    if (!out.emplace(id, name->get<std::string>()).second)
      Fail("{}: class id {} is listed twice", where, id);
  };
  if (doc.is_object()) {
    for (const auto& [key, value] : doc.items()) {
      size_t used = 0;
      int64_t id = 0;
      try {
        id = std::stoll(key, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != key.size())
        Fail("{}: key \"{}\" is not a class id (write {{\"0\": \"unknown\", \"1\": ...}})", where,
             key);
      add(id, value, fmt::format("\"{}\"", key));
    }
  } else if (doc.is_array()) {
    for (size_t i = 0; i < doc.size(); ++i) {
      const nlohmann::json& e = doc[i];
      const std::string entry = fmt::format("[{}]", i);
      if (!e.is_object() || !e.contains("id") || !e["id"].is_number_integer())
        Fail("{}: entry {} needs an integer \"id\"", where, entry);
      add(e["id"].get<int64_t>(), e, entry);
    }
  } else {
    Fail("{}: a legend is a JSON object {{\"0\": \"unknown\", \"1\": \"building\", ...}}", where);
  }
  return out;
}

std::map<int64_t, std::string> ReadLabelLegend(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot be read ({})", path.string(), std::strerror(errno));
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    Fail("{}: not valid JSON ({})", path.string(), e.what());
  }
  return ParseLabelLegend(doc, path.string());
}

}  // namespace geolift::query
