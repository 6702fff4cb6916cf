// Lift pass 6, meshes: each face triangulated (its ring vertices at their stitched heights and its
// TIN points) into its feature's mesh: a building face as a prism (roof, floor, walls), a ground
// face as a surface, a stairs face as steps; then vertical walls closing the height jumps between
// stitched neighbours, in the ground face's mesh (the higher of two ground faces; the ground face
// next to a building). All meshes are then welded together (lift/weld.h) and go to the sink.
#pragma once

#include <optional>
#include <vector>

#include "lift/heights.h"
#include "lift/lifter.h"
#include "lift/partition.h"
#include "lift/stairs.h"
#include "lift/stitching.h"

namespace geolift::lift {

// The model, one mesh per feature with a face, in the order of their first faces; `sheet_features`
// gets the sorted ids of the features stitched into the ground sheet.
LiftedModel BuildMeshes(const LiftInput& input, const RuleOf& rule_of, const PartitionedMap& map,
                        const Heights& heights, const Stitched& stitched,
                        const std::vector<std::optional<StairPlan>>& stair_plans,
                        LiftReport& report, std::vector<int64_t>& sheet_features,
                        const MeshSink& sink);

}  // namespace geolift::lift
