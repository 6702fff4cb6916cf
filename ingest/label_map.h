// How a feature gets its semantic label: a fixed label, a field through a label map and the default
// synonyms, or the layer name through the synonyms.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace geolift::ingest {

// A --label-map YAML file. Two forms:
//   flat:        "lawn: plants"  lines, one per value
//   structured:  field: class          # the attribute to read (instead of --label-field)
//                synonyms: true        # fall back on the default synonyms (default true)
//                labels: {bridge: [200, 200, 0]}   # new labels with colours (optional)
//                map: {groenvoorziening: plants, erf: pavement}
// Values are matched case-insensitively after trimming. Target labels that are not canonical are
// added to the project's label set.
struct LabelMap {
  std::optional<std::string> field;
  bool use_synonyms = true;
  std::map<std::string, std::string> value_to_label;  // normalised value -> label name
  std::map<std::string, std::array<uint8_t, 3>> new_label_colours;

  // Throws Error naming the file, the line and the reason (unknown key, bad label name, ...).
  static LabelMap Load(const std::filesystem::path& path);
  // The label names the map refers to that are not canonical, in sorted order.
  std::vector<std::string> ExtraLabels() const;
};

}  // namespace geolift::ingest
