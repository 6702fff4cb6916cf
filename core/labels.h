// The semantic label set: the canonical labels of the paper, their legend colours, and the synonyms
// that map map-attribute values and layer names onto them.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace geolift {

struct LabelInfo {
  int id = 0;
  std::string name;
  std::array<uint8_t, 3> rgb{};  // legend colour (the paper's: building maroon, plants green, ...)
};

// unknown (0), building (1), plants (2), pavement (3), water (4), sky (5).
const std::vector<LabelInfo>& CanonicalLabels();
inline constexpr int kUnknownLabelId = 0;

// Lower-case, trimmed, inner runs of white space folded to one space.
std::string NormalizeLabelText(std::string_view text);

// The canonical label a free-text value stands for ("Lawn" -> plants, "rijbaan lokale weg" ->
// pavement, "bgt_pand" -> building), or nullopt when no synonym matches. The whole value is tried
// first, then its words (split on anything not a letter or digit) in order.
std::optional<std::string> LabelFromSynonyms(std::string_view value);

// A deterministic, distinct-enough colour for a label that a label map adds.
std::array<uint8_t, 3> ColourForExtraLabel(int id);

// Label names are lower-case identifiers: letters, digits, '_' and '-', starting with a letter.
bool IsValidLabelName(std::string_view name);

}  // namespace geolift
