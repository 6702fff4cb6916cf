#include "ingest/label_map.h"

#include <yaml-cpp/yaml.h>

#include <set>

#include "core/error.h"
#include "core/input_file.h"
#include "core/labels.h"

namespace geolift::ingest {
namespace {

std::string Where(const std::filesystem::path& path, const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  if (mark.line >= 0) return path.string() + ":" + std::to_string(mark.line + 1);
  return path.string();
}

std::string ScalarOrFail(const std::filesystem::path& path, const YAML::Node& node,
                         const char* what) {
  if (!node.IsScalar()) Fail("{}: {} must be a plain value", Where(path, node), what);
  return node.as<std::string>();
}

void AddEntries(const std::filesystem::path& path, const YAML::Node& map, LabelMap& out) {
  if (!map.IsMap()) Fail("{}: expected a mapping of field values to labels", Where(path, map));
  for (const auto& entry : map) {
    const std::string value = NormalizeLabelText(ScalarOrFail(path, entry.first, "a field value"));
    const std::string label = NormalizeLabelText(ScalarOrFail(path, entry.second, "a label"));
    if (!IsValidLabelName(label)) {
      Fail(
          "{}: '{}' is not a valid label name (lower-case letters, digits, '_' or '-', starting "
          "with a letter)",
          Where(path, entry.second), label);
    }
    if (!out.value_to_label.emplace(value, label).second) {
      Fail("{}: the value '{}' is mapped twice", Where(path, entry.first), value);
    }
  }
}

}  // namespace

LabelMap LabelMap::Load(const std::filesystem::path& path) {
  const std::string text = ReadTextFile(path);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    Fail("{}:{}: not valid YAML: {}", path.string(), e.mark.line + 1, e.msg);
  }
  LabelMap out;
  if (root.IsNull()) Fail("{}: the label map is empty", path.string());
  if (!root.IsMap()) Fail("{}: the label map must be a mapping", path.string());
  if (root["map"]) {
    static const std::set<std::string> kKeys = {"field", "synonyms", "labels", "map"};
    for (const auto& entry : root) {
      const std::string key = ScalarOrFail(path, entry.first, "a key");
      if (!kKeys.count(key)) {
        Fail("{}: unknown key '{}' (the keys are field, synonyms, labels, map)",
             Where(path, entry.first), key);
      }
    }
    if (root["field"]) out.field = ScalarOrFail(path, root["field"], "field");
    if (root["synonyms"]) {
      try {
        out.use_synonyms = root["synonyms"].as<bool>();
      } catch (const YAML::Exception&) {
        Fail("{}: synonyms must be true or false", Where(path, root["synonyms"]));
      }
    }
    if (const YAML::Node labels = root["labels"]) {
      if (!labels.IsMap())
        Fail("{}: labels must map label names to [r, g, b]", Where(path, labels));
      for (const auto& entry : labels) {
        const std::string name = NormalizeLabelText(ScalarOrFail(path, entry.first, "a label"));
        if (!IsValidLabelName(name))
          Fail("{}: '{}' is not a valid label name", Where(path, entry.first), name);
        const YAML::Node rgb = entry.second;
        if (!rgb.IsSequence() || rgb.size() != 3) {
          Fail("{}: the colour of '{}' must be [r, g, b]", Where(path, rgb), name);
        }
        std::array<uint8_t, 3> colour{};
        for (size_t i = 0; i < 3; ++i) {
          int v = -1;
          try {
            v = rgb[i].as<int>();
          } catch (const YAML::Exception&) {
          }
          if (v < 0 || v > 255)
            Fail("{}: colour components are integers 0-255", Where(path, rgb[i]));
          colour[i] = static_cast<uint8_t>(v);
        }
        out.new_label_colours[name] = colour;
      }
    }
    AddEntries(path, root["map"], out);
  } else {
    for (const char* reserved : {"field", "synonyms", "labels"}) {
      if (root[reserved]) {
        Fail("{}: '{}' is a key of the structured form, which needs a 'map:' section",
             Where(path, root[reserved]), reserved);
      }
    }
    AddEntries(path, root, out);
  }
  if (out.value_to_label.empty()) Fail("{}: the label map maps no values", path.string());
  return out;
}

std::vector<std::string> LabelMap::ExtraLabels() const {
  std::set<std::string> extra;
  auto is_canonical = [](const std::string& name) {
    for (const auto& l : CanonicalLabels()) {
      if (l.name == name) return true;
    }
    return false;
  };
  for (const auto& [value, label] : value_to_label) {
    if (!is_canonical(label)) extra.insert(label);
  }
  for (const auto& [label, colour] : new_label_colours) {
    if (!is_canonical(label)) extra.insert(label);
  }
  return {extra.begin(), extra.end()};
}

}  // namespace geolift::ingest
