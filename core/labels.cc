#include "core/labels.h"

#include <cctype>
#include <cmath>
#include <unordered_map>

namespace geolift {

const std::vector<LabelInfo>& CanonicalLabels() {
  static const std::vector<LabelInfo> kLabels = {
      {0, "unknown", {0, 0, 0}},       {1, "building", {128, 0, 0}}, {2, "plants", {0, 128, 0}},
      {3, "pavement", {128, 64, 128}}, {4, "water", {0, 0, 255}},    {5, "sky", {0, 255, 255}},
  };
  return kLabels;
}

std::string NormalizeLabelText(std::string_view text) {
  std::string out;
  bool pending_space = false;
  for (char c : text) {
    if (std::isspace(static_cast<unsigned char>(c))) {
      pending_space = !out.empty();
      continue;
    }
    if (pending_space) out.push_back(' ');
    pending_space = false;
    out.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  }
  return out;
}

namespace {

const std::unordered_map<std::string, std::string>& SynonymTable() {
  static const std::unordered_map<std::string, std::string> kTable = [] {
    std::unordered_map<std::string, std::string> t;
    auto add = [&t](const char* label, std::initializer_list<const char*> words) {
      for (const char* w : words) t.emplace(w, label);
    };
    add("building",
        {"building", "buildings", "bldg", "buildingpart", "building_part", "house", "houses",
         "roof", "pand", "panden", "gebouw", "overigbouwwerk", "bouwwerk", "hall", "dormitory"});
    add("plants", {"plants",
                   "plant",
                   "lawn",
                   "lawns",
                   "grass",
                   "grassland",
                   "park",
                   "parks",
                   "vegetation",
                   "tree",
                   "trees",
                   "forest",
                   "wood",
                   "woods",
                   "garden",
                   "gardens",
                   "shrub",
                   "shrubs",
                   "bush",
                   "bushes",
                   "hedge",
                   "green",
                   "greenery",
                   "meadow",
                   "landscaping",
                   "flowerbed",
                   "planter",
                   "plantcover",
                   "begroeidterreindeel",
                   "groenvoorziening",
                   "gras",
                   "grasland",
                   "struiken",
                   "bos",
                   "houtwal"});
    add("pavement", {"pavement",
                     "paved",
                     "road",
                     "roads",
                     "roadway",
                     "street",
                     "streets",
                     "sidewalk",
                     "sidewalks",
                     "footway",
                     "footpath",
                     "path",
                     "paths",
                     "pathway",
                     "walkway",
                     "parking",
                     "parkinglot",
                     "parking_lot",
                     "plaza",
                     "square",
                     "firelane",
                     "fire_lane",
                     "driveway",
                     "cycleway",
                     "bikeway",
                     "highway",
                     "lane",
                     "asphalt",
                     "concrete",
                     "courtyard",
                     "stairs",
                     "steps",
                     "ramp",
                     "bridge",
                     "trafficarea",
                     "auxiliarytrafficarea",
                     "bridgeconstructionelement",
                     "wegdeel",
                     "ondersteunendwegdeel",
                     "onbegroeidterreindeel",
                     "overbruggingsdeel",
                     "verharding",
                     "rijbaan",
                     "voetpad",
                     "fietspad",
                     "parkeervlak",
                     "voetgangersgebied",
                     "erf",
                     "trap"});
    add("water", {"water", "waterbody", "water_body", "river", "lake", "pond", "canal", "stream",
                  "sea", "pool", "fountain", "waterway", "watercourse", "waterdeel",
                  "ondersteunendwaterdeel", "watervlakte", "sloot", "gracht"});
    add("sky", {"sky"});
    add("unknown", {"unknown"});
    return t;
  }();
  return kTable;
}

}  // namespace

std::optional<std::string> LabelFromSynonyms(std::string_view value) {
  const std::string text = NormalizeLabelText(value);
  const auto& table = SynonymTable();
  if (auto it = table.find(text); it != table.end()) return it->second;
  std::string word;
  auto flush = [&]() -> std::optional<std::string> {
    std::optional<std::string> hit;
    if (!word.empty()) {
      if (auto it = table.find(word); it != table.end()) hit = it->second;
    }
    word.clear();
    return hit;
  };
  for (char c : text) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      word.push_back(c);
    } else if (auto hit = flush()) {
      return hit;
    }
  }
  return flush();
}

std::array<uint8_t, 3> ColourForExtraLabel(int id) {
  // Golden-angle hue steps give well separated colours for the first few dozen labels.
  const double hue = std::fmod(id * 137.50776405, 360.0) / 60.0;
  const double s = 0.65, v = 0.85;
  const int sector = static_cast<int>(hue) % 6;
  const double f = hue - std::floor(hue);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r = v, g = t, b = p;
  switch (sector) {
    case 1:
      r = q, g = v, b = p;
      break;
    case 2:
      r = p, g = v, b = t;
      break;
    case 3:
      r = p, g = q, b = v;
      break;
    case 4:
      r = t, g = p, b = v;
      break;
    case 5:
      r = v, g = p, b = q;
      break;
    default:
      break;
  }
  auto to8 = [](double x) { return static_cast<uint8_t>(std::lround(x * 255)); };
  return {to8(r), to8(g), to8(b)};
}

bool IsValidLabelName(std::string_view name) {
  if (name.empty() || name.size() > 63 || !std::islower(static_cast<unsigned char>(name[0])))
    return false;
  for (char c : name) {
    if (!(std::islower(static_cast<unsigned char>(c)) ||
          std::isdigit(static_cast<unsigned char>(c)) || c == '_' || c == '-'))
      return false;
  }
  return true;
}

}  // namespace geolift
