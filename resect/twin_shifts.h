// The model's repeat offsets, for twin-shifted pose hypotheses. Where facades repeat, a pose moved
// by a whole facade period sees the same photo: when every cluster's RANSAC stands at the same twin
// spot (the twin's facade is better known from the photo's side than the true building's), the
// photo alone cannot choose, and the true pose is not even among the candidates. The map can
// choose, so each candidate is also tried moved by each of the model's repeat offsets, either way:
// the offsets between points whose descriptors are as near as the same feature's (each point
// against its nearest other descriptors in the whole model), that many point pairs agree on.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "resect/descriptor_match.h"

namespace geolift::resect {

struct TwinShiftOptions {
  // Other points per point, nearest first: the same feature may be several points of one facade
  // (split tracks), which take places before the twins'.
  int max_alternatives = 8;
  double max_distance = 250;  // descriptor L2 (as MatchOptions::repeat_max_distance)
  // Offsets shorter than this are a facade's own repeats (window bays, floors; a bay or two of
  // windows), not a twin's: a pose moved by them would be RANSAC's own to find.
  double min_shift_m = 10.0;
  // Twins stand side by side: offsets that climb more than this are floors of one facade.
  double max_rise_m = 1.0;
  double shift_tolerance_m = 0.5;  // point pairs agree on an offset within this
  int min_support = 20;            // point pairs that must agree on an offset
  int max_shifts = 12;             // the best supported first

  void Check() const;
};

// The offsets (each once, pointing east, or north when due north-south) that at least min_support
// pairs of points agree on, the best supported first. `descriptors` holds kSiftDims bytes per
// point, `index` the same descriptors.
std::vector<Eigen::Vector3d> RepeatOffsets(const std::vector<Eigen::Vector3d>& points,
                                           const std::vector<uint8_t>& descriptors,
                                           const DescriptorIndex& index,
                                           const TwinShiftOptions& options = {});

}  // namespace geolift::resect
