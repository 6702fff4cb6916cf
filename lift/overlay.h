// Overlaps resolved before lifting: the ground-level features of a map (every feature whose rule
// stitches it into the ground: buildings, roads, lawns, water, stairs) become one planar
// partition, so that each place is lifted once. Campus and city maps (OpenStreetMap landuse,
// university GIS exports) have lawns and landuse that run under building footprints and paths
// that overlap lawns; lifted as they are, a lawn under a building takes the building's facade
// points for its height and two surfaces z-fight at one place.
//
// Where features overlap, the place goes to the one with the highest priority: its label's rank in
// Rules::overlap_priority (labels not listed after those listed), then the layer ingested first,
// then the lower feature id. Lower features are cut by the higher ones they meet. Slivers and gaps
// narrower than Rules::overlap_tolerance_m are closed: a lower feature's boundary is snapped onto
// the higher ones' boundaries within the tolerance before it is cut, and the pieces of it thinner
// than the tolerance are dropped. Features lifted on their own (rules with `stitch: false`, such
// as bridges) neither cut nor are cut. Pure computation (GEOS); the database keeps the source
// geometry.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "lift/lifter.h"
#include "lift/rules.h"

namespace geolift::lift {

struct OverlayResult {
  // By feature index: the new parts of the features whose geometry changed (possibly none left);
  // nullopt where the feature is lifted as it is.
  std::vector<std::optional<std::vector<PolygonRings>>> parts;
  OverlayReport report;
};

// The priority rank of a label: its index in rules.overlap_priority, or the list's size when not
// listed. Lower ranks win.
int OverlapRank(const Rules& rules, const std::string& label);

// Whether a feature takes part in the overlay: its rule stitches it, and it has polygons.
bool TakesPartInOverlay(const LiftFeature& f, const Rule* rule);
// The rank of each layer in the overlay's priority (after the label's): the order in which the
// features that take part (in id order) first name the layers.
std::map<std::string, int> OverlayLayerOrder(const std::vector<LiftFeature>& features,
                                             const std::vector<const Rule*>& rule_of);

// Resolves the overlaps among the features whose rule (rule_of[i], nullptr: not lifted) stitches
// them. Rings are in the local frame (small coordinates), as LiftFeature::parts. `layer_rank`: the
// layers' order (LiftInput::layer_rank); empty: the order in which the features first name them.
OverlayResult ResolveOverlaps(const std::vector<LiftFeature>& features,
                              const std::vector<const Rule*>& rule_of, const Rules& rules,
                              const std::map<std::string, int>& layer_rank = {});

}  // namespace geolift::lift
