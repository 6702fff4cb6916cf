// Lift pass 4, stitching: at every shared vertex of the partition, the heights of the stitched
// ground faces that differ by less than the stitch threshold become one (their mean; stairs take
// their neighbours' height); buildings' floors take the ground's height there (the lowest ground
// surface for a terrain base); buildings meeting at a vertex share one floor height. Then each
// building's reported base is the median of its floor, and no roof sinks into its floor.
#pragma once

#include <unordered_map>
#include <vector>

#include "lift/heights.h"
#include "lift/partition.h"

namespace geolift::lift {

// The stitched faces at each partition vertex, by vertex id; vertices made later (stairs) get
// theirs through At().
struct FacesAtVertex {
  std::vector<std::vector<int>> faces;
  std::vector<int>& At(int v) {
    if (static_cast<size_t>(v) >= faces.size()) faces.resize(static_cast<size_t>(v) + 1);
    return faces[static_cast<size_t>(v)];
  }
};

struct Stitched {
  std::vector<std::unordered_map<int, double>> final_height;  // by face: per partition vertex
  FacesAtVertex faces_at;
};

// The final heights of every face; updates `heights.features` (a terrain base's median, roofs
// above it or raised above the floor) and reports the roofs raised.
Stitched Stitch(const LiftInput& input, const Rules& rules, const RuleOf& rule_of,
                const PartitionedMap& map, Heights& heights, LiftReport& report);

}  // namespace geolift::lift
