// Ingest of GIS vector layers (any OGR source) into the features table.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "sql/connection.h"

namespace geolift::ingest {

struct GisIngestOptions {
  std::filesystem::path path;
  // Layers to ingest; empty: every layer of the source.
  std::vector<std::string> layers;
  // The attribute whose values give the label (through the label map and the default synonyms).
  std::optional<std::string> label_field;
  // One label for every feature.
  std::optional<std::string> label;
  std::optional<std::filesystem::path> label_map;
  // A numeric attribute giving the feature's height in metres.
  std::optional<std::string> height_field;
  // An attribute giving the feature's source id (default: the OGR feature id). Must be unique.
  std::optional<std::string> id_field;
  // The CRS of a source that declares none (or overrides a wrong one): "EPSG:N".
  std::optional<std::string> crs;
  // Swap a layer ingested before (same content, or same path and layer name) for this one.
  bool replace = false;

  // Throws UsageError on contradictory options.
  void Check() const;
};

struct LayerIngestReport {
  std::string source;
  std::string layer;
  int64_t layer_id = 0;
  int64_t features = 0;
  std::map<std::string, int64_t> skipped;          // reason ("LineString", "no geometry") -> count
  std::vector<std::string> repaired_ids;           // source ids of polygons made valid
  std::map<std::string, int64_t> labels;           // label -> features
  std::map<std::string, int64_t> unmapped_values;  // label-field value -> features (unknown)
  std::string label_rule;                          // how labels were chosen, for the report
  std::optional<std::string> reprojected_from;
  std::optional<int64_t> replaced_layer_id;
};

struct GisIngestReport {
  std::vector<LayerIngestReport> layers;
  std::string project_crs;
  bool project_created = false;
};

// Reads every selected layer of options.path and stores its polygons in the project CRS (setting
// the project CRS and origin from it when the project has none). Runs inside the caller's
// transaction: on any error it throws and the caller rolls back, so nothing of the source remains.
GisIngestReport IngestGis(sql::Connection& conn, const GisIngestOptions& options);

// Sets the project CRS (geolift init). Throws when a project exists with another CRS; returns false
// when it exists with the same one.
bool InitProject(sql::Connection& conn, int epsg,
                 const std::optional<std::array<double, 3>>& origin = std::nullopt);

}  // namespace geolift::ingest
