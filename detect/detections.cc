#include "detect/detections.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "core/colmap_text.h"
#include "core/error.h"
#include "core/input_file.h"
#include "core/json_file.h"

namespace geolift::detect {
namespace {

std::string DetectionRecord(const std::string& where, const std::string& image, size_t index) {
  return fmt::format("{}: image {}, detection {}", where, image, index);
}

double NumberAt(const nlohmann::json& j, const std::string& record, const char* field) {
  if (!j.is_number()) Fail("{}: {} must be a number, not {}", record, field, j.dump());
  const double v = j.get<double>();
  if (!std::isfinite(v)) Fail("{}: {} is not finite", record, field);
  return v;
}

Box BoxFromJson(const nlohmann::json& j, const std::string& record) {
  if (!j.is_array() || j.size() != 4)
    Fail("{}: a box is [x0, y0, x1, y1] (4 numbers), not {}", record, j.dump());
  Box b{NumberAt(j[0], record, "x0"), NumberAt(j[1], record, "y0"), NumberAt(j[2], record, "x1"),
        NumberAt(j[3], record, "y1")};
  if (!(b.x1 > b.x0) || !(b.y1 > b.y0))
    Fail("{}: the box [{}, {}, {}, {}] is empty or inverted (need x1 > x0 and y1 > y0)", record,
         b.x0, b.y0, b.x1, b.y1);
  return b;
}

int ComponentFrom(double value, const std::string& record) {
  if (value < 0 || value > 1000 || value != std::floor(value))
    Fail("{}: component must be a whole number from 0 (full body), not {}", record, value);
  return static_cast<int>(value);
}

const nlohmann::json& ImagesArray(const nlohmann::json& json, const std::string& where) {
  if (!json.is_object() || !json.contains("images") || !json["images"].is_array())
    Fail("{}: expected an object with an \"images\" array", where);
  return json["images"];
}

std::string ImageName(const nlohmann::json& entry, const std::string& where, size_t i) {
  if (!entry.is_object() || !entry.contains("image") || !entry["image"].is_string() ||
      entry["image"].get<std::string>().empty())
    Fail("{}: images[{}] needs an \"image\" name (a non-empty string)", where, i);
  return entry["image"].get<std::string>();
}

// Calls per_image(name, items) for each entry of the file's "images" array, in order: each
// image named once, each entry with an array `key` (may be empty), at most kMaxDetections items
// in the file.
template <typename PerImage>
void ForEachImageEntry(const nlohmann::json& json, const std::string& where, const char* key,
                       PerImage&& per_image) {
  const nlohmann::json& images = ImagesArray(json, where);
  std::set<std::string> seen;
  size_t total = 0;
  for (size_t i = 0; i < images.size(); ++i) {
    const std::string image = ImageName(images[i], where, i);
    if (!seen.insert(image).second)
      Fail("{}: image {} appears twice; give each image's {} in one entry", where, image, key);
    const auto it = images[i].find(key);
    if (it == images[i].end() || !it->is_array())
      Fail("{}: image {} needs a \"{}\" array (may be empty)", where, image, key);
    total += it->size();
    if (total > kMaxDetections)
      Fail("{}: more than {} {}; split the file", where, kMaxDetections, key);
    per_image(image, *it);
  }
}

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) {
    const auto b = field.find_first_not_of(" \t\r");
    const auto e = field.find_last_not_of(" \t\r");
    field = b == std::string::npos ? "" : field.substr(b, e - b + 1);
    if (field.size() >= 2 && field.front() == '"' && field.back() == '"')
      field = field.substr(1, field.size() - 2);
    fields.push_back(field);
  }
  if (!line.empty() && line.back() == ',') fields.push_back("");
  return fields;
}

double ParseCsvNumber(const std::string& text, const std::string& record, const char* field) {
  double v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || text.empty())
    Fail("{}: {} is not a number: '{}'", record, field, text);
  if (!std::isfinite(v)) Fail("{}: {} is not finite", record, field);
  return v;
}

}  // namespace

double IntersectionOverUnion(const Box& a, const Box& b) {
  const double w = std::min(a.x1, b.x1) - std::max(a.x0, b.x0);
  const double h = std::min(a.y1, b.y1) - std::max(a.y0, b.y0);
  if (w <= 0 || h <= 0) return 0;
  const double inter = w * h;
  return inter / (a.Area() + b.Area() - inter);
}

size_t DetectionSet::Count() const {
  size_t n = 0;
  for (const auto& i : images) n += i.detections.size();
  return n;
}

std::vector<double> DetectionSet::Scores() const {
  std::vector<double> out;
  out.reserve(Count());
  for (const auto& i : images)
    for (const auto& d : i.detections) out.push_back(d.score);
  return out;
}

DetectionSet ParseDetectionsJson(const nlohmann::json& json, const std::string& where) {
  DetectionSet set;
  ForEachImageEntry(
      json, where, "detections", [&](const std::string& image, const nlohmann::json& detections) {
        ImageDetections entry;
        entry.image = image;
        for (size_t k = 0; k < detections.size(); ++k) {
          const nlohmann::json& d = detections[k];
          const std::string record = DetectionRecord(where, image, k);
          if (!d.is_object()) Fail("{}: a detection is an object {{\"box\", \"score\"}}", record);
          if (!d.contains("box")) Fail("{}: no \"box\"", record);
          if (!d.contains("score")) Fail("{}: no \"score\"", record);
          Detection det;
          det.box = BoxFromJson(d["box"], record);
          det.score = NumberAt(d["score"], record, "score");
          if (d.contains("component"))
            det.component = ComponentFrom(NumberAt(d["component"], record, "component"), record);
          entry.detections.push_back(det);
        }
        set.images.push_back(std::move(entry));
      });
  return set;
}

DetectionSet ParseDetectionsCsv(const std::string& text, const std::string& where) {
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line))
    Fail("{}: empty file (expected the header {})", where, "image,x0,...");
  const std::vector<std::string> header = SplitCsvLine(line);
  const std::vector<std::string> want = {"image", "x0", "y0", "x1", "y1", "score"};
  const bool with_component = header.size() == 7 && header[6] == "component";
  if (!(header.size() == 6 || with_component) ||
      !std::equal(want.begin(), want.end(), header.begin()))
    Fail("{}: line 1: the header must be image,x0,y0,x1,y1,score[,component], not '{}'", where,
         line);
  DetectionSet set;
  std::map<std::string, size_t> index_of;
  size_t line_no = 1, total = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string record = fmt::format("{}: line {}", where, line_no);
    const std::vector<std::string> f = SplitCsvLine(line);
    if (f.size() != header.size())
      Fail("{}: {} fields where the header has {}", record, f.size(), header.size());
    if (f[0].empty()) Fail("{}: no image name", record);
    if (++total > kMaxDetections)
      Fail("{}: more than {} detections; split the file", where, kMaxDetections);
    Detection d;
    d.box = {ParseCsvNumber(f[1], record, "x0"), ParseCsvNumber(f[2], record, "y0"),
             ParseCsvNumber(f[3], record, "x1"), ParseCsvNumber(f[4], record, "y1")};
    if (!(d.box.x1 > d.box.x0) || !(d.box.y1 > d.box.y0))
      Fail("{}: the box is empty or inverted (need x1 > x0 and y1 > y0)", record);
    d.score = ParseCsvNumber(f[5], record, "score");
    if (with_component)
      d.component = ComponentFrom(ParseCsvNumber(f[6], record, "component"), record);
    auto [it, added] = index_of.emplace(f[0], set.images.size());
    if (added) set.images.push_back({f[0], {}});
    set.images[it->second].detections.push_back(d);
  }
  return set;
}

DetectionSet ReadDetections(const std::filesystem::path& path) {
  const std::string text = ReadTextFile(path);
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '{')
    return ParseDetectionsJson(ParseJsonText(text, path.string()), path.string());
  return ParseDetectionsCsv(text, path.string());
}

TruthSet ParseTruthJson(const nlohmann::json& json, const std::string& where) {
  TruthSet set;
  ForEachImageEntry(
      json, where, "boxes", [&](const std::string& image, const nlohmann::json& boxes) {
        ImageTruth entry;
        entry.image = image;
        for (size_t k = 0; k < boxes.size(); ++k)
          entry.boxes.push_back(
              BoxFromJson(boxes[k], fmt::format("{}: image {}, box {}", where, image, k)));
        set.images.push_back(std::move(entry));
      });
  return set;
}

TruthSet ReadTruth(const std::filesystem::path& path) {
  return ParseTruthJson(ReadJsonFile(path), path.string());
}

nlohmann::json DetectionsToJson(const DetectionSet& set) {
  nlohmann::json images = nlohmann::json::array();
  for (const auto& i : set.images) {
    nlohmann::json dets = nlohmann::json::array();
    for (const auto& d : i.detections)
      dets.push_back({{"box", {d.box.x0, d.box.y0, d.box.x1, d.box.y1}},
                      {"score", d.score},
                      {"component", d.component}});
    images.push_back({{"image", i.image}, {"detections", dets}});
  }
  return {{"images", images}};
}

void WriteDetections(const std::filesystem::path& path, const DetectionSet& set) {
  WriteTextFileAtomically(path, DetectionsToJson(set).dump(1) + "\n");
}

void CheckBoxInImage(const Box& box, int width, int height, const std::string& where,
                     const std::string& image, size_t index) {
  if (box.x0 < 0 || box.y0 < 0 || box.x1 > width || box.y1 > height)
    Fail("{}: the box [{}, {}, {}, {}] is outside the {} x {} image",
         DetectionRecord(where, image, index), box.x0, box.y0, box.x1, box.y1, width, height);
}

}  // namespace geolift::detect
