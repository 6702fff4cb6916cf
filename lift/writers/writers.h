// Exports of the lifted model: CityJSON 2.0, Wavefront OBJ (+ MTL), binary PLY and glTF 2.0 (GLB).
// Every writer writes OUT.tmp and renames it over OUT, so an interrupted export leaves no half
// file, and throws geolift::Error naming the file when it cannot write. The validators that check
// the exports are in lift/writers/validate.h.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "lift/model.h"

namespace geolift::lift {

// What WriteCityJson wrote.
struct CityJsonReport {
  std::map<std::string, int64_t> objects_by_type;  // "Building" -> 12, "Road" -> 3, ...
  // Vertices after quantisation to the 1 mm grid and deduplication.
  int64_t vertices = 0;
  // Surfaces written (one triangle each).
  int64_t triangles = 0;
  // Triangles with a repeated vertex or zero area after quantisation: not written.
  int64_t dropped_degenerate_triangles = 0;
  // Ids of the Solids whose written shell is not closed and outward-oriented (CheckShell), e.g.
  // because quantisation collapsed a sliver; empty when every solid survived.
  std::vector<std::string> broken_solids;
};

// CityJSON 2.0: one CityObject per feature, id "<layer>.<source_id>" (made unique with
// "-<feature_id>"); integer vertices on a 1 mm grid (transform.translate = the minimum corner, in
// CRS coordinates), shared by all objects. Solids (buildings) become LoD1 "Solid" geometry, the
// rest "MultiSurface"; see cityjson.cc for the label -> type and kind -> semantics mapping.
CityJsonReport WriteCityJson(const LiftedModel& model, const std::filesystem::path& out);

// Wavefront OBJ in the local frame (the origin and CRS are in a "# origin" comment), vertices
// deduplicated, one "o <id>" per feature, "usemtl <label>"; materials in OUT with extension .mtl.
void WriteObj(const LiftedModel& model, const std::filesystem::path& out);

// Binary little-endian PLY: double vertices in the local frame, faces with label index, feature
// id, SurfaceKind and the label colour; CRS, origin, labels and colours as header comments.
void WritePly(const LiftedModel& model, const std::filesystem::path& out);

// glTF 2.0 binary: one primitive per label (flat normals, float32 positions in the local frame,
// "_FEATURE_ID" = index into extras.features), the root node turns z-up into glTF's y-up; the CRS
// and origin are in the root "extras".
void WriteGltf(const LiftedModel& model, const std::filesystem::path& out);

}  // namespace geolift::lift
