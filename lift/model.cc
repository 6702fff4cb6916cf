#include "lift/model.h"

#include <functional>

#include "core/labels.h"

namespace geolift::lift {

const char* SurfaceKindName(SurfaceKind kind) {
  switch (kind) {
    case SurfaceKind::kGround:
      return "ground";
    case SurfaceKind::kRoof:
      return "roof";
    case SurfaceKind::kWall:
      return "wall";
    case SurfaceKind::kFloor:
      return "floor";
    case SurfaceKind::kRiser:
      return "riser";
    case SurfaceKind::kTread:
      return "tread";
  }
  return "?";
}

std::array<uint8_t, 3> LabelColour(const std::string& label) {
  for (const auto& l : CanonicalLabels()) {
    if (l.name == label) return l.rgb;
  }
  // A stable colour for a label outside the canonical set.
  return ColourForExtraLabel(16 + static_cast<int>(std::hash<std::string>{}(label) % 200));
}

}  // namespace geolift::lift
