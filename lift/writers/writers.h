// Exports of the lifted model: CityJSON 2.0, Wavefront OBJ (+ MTL), binary PLY and glTF 2.0 (JSON
// .gltf + .bin, or binary .glb). Every writer writes a new temporary file beside OUT and renames it
// over OUT, so an interrupted export leaves no half file, and throws geolift::Error naming the file
// when it cannot write. OUT (and a side file: .mtl, .bin) must be absent or a regular file: a
// symbolic link, FIFO, device, socket or directory is refused, never written through or replaced.
// Labels are numbered by their database id (labels.id: 0 unknown, 1 building, ...) in every
// format, with the legend in the file. The validators that check the exports are in
// lift/writers/validate.h.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "lift/model.h"

namespace geolift::lift {

// Throws Error naming `path` unless it is absent or a regular file.
void CheckOutputFile(const std::filesystem::path& path);

enum class ModelFormat { kCityJson, kObj, kPly, kGltfJson, kGlb };
// The format for FORMAT ("cityjson", "obj", "ply", "gltf") and OUT's extension (any case):
// cityjson .json (.city.json) or .cityjson, obj .obj, ply .ply, gltf .gltf (JSON glTF) or .glb
// (binary). Throws UsageError when the extension does not fit FORMAT.
ModelFormat ModelFormatFor(const std::string& format, const std::filesystem::path& out);
// What the format's writer writes for OUT: OUT, and the OBJ's .mtl or the JSON glTF's .bin.
std::vector<std::filesystem::path> FilesWritten(ModelFormat format,
                                                const std::filesystem::path& out);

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
// The legend ("# label <id> <name>") is in both files.
void WriteObj(const LiftedModel& model, const std::filesystem::path& out);

// Binary little-endian PLY: double vertices in the local frame, faces with the label id
// (labels.id), feature id, SurfaceKind and the label colour; CRS, origin, labels and colours as
// header comments.
void WritePly(const LiftedModel& model, const std::filesystem::path& out);

// glTF 2.0: JSON with its buffer in OUT with extension .bin for .gltf, binary for .glb (any other
// extension is a UsageError). One indexed primitive per label (float32 positions in the local
// frame, no normals: viewers shade triangles flat; a feature's vertices shared within it), per-
// vertex feature ids by EXT_mesh_features (_FEATURE_ID_0 = index into extras.features); the root
// node turns z-up into glTF's y-up; the CRS, origin, features and label legend are in the root
// "extras". See gltf.cc.
void WriteGltf(const LiftedModel& model, const std::filesystem::path& out);

}  // namespace geolift::lift
