// `geolift classify` (and the end of `geolift align`): a reconstruction's points classified
// against the map (classify.h) and the classes stored where the points are (sfm_point_rows or
// point_patches, column classification), with the source's own classes kept in
// source_classification and a record of the run in point_classifications (migration 0006).
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "ingest/classify.h"
#include "sql/connection.h"

namespace geolift::ingest {

struct ClassifyOptions {
  // Classify a cloud that came with classes of its own (lidar) too; the source's classes are kept
  // in source_classification, and the report compares the two.
  bool reclassify = false;
  // Classify again when the classes are geolift's own from an earlier run (align sets it: the map
  // frame moved). Without it (and without reclassify) classes already there are kept.
  bool refresh = false;
  GroundFilterOptions filter;

  void Check() const { filter.Check(); }
};

struct ClassifyReport {
  std::string name;
  int64_t recon_id = 0;
  int64_t points = 0;
  // False when the classes already there were kept (`kept` says whose they are: "source" or
  // "geolift").
  bool classified = false;
  std::optional<std::string> kept;
  std::map<int, int64_t> classes;         // ASPRS code -> points, as now stored
  std::map<int, int64_t> source_classes;  // the source's own classes, where there are any
  std::optional<GroundAgreement> agreement_with_source;
  bool source_saved = false;  // this run copied the source's classes to source_classification
  int64_t buildings = 0, water = 0, vegetation = 0;  // map polygons used
  int64_t ground_cells = 0, object_cells = 0, cells = 0;
  int64_t ground_cameras = 0;                // cameras taken as standing on the ground
  int64_t band_points = 0;                   // facade band points low enough to seed the ground
  std::optional<int64_t> classification_id;  // the point_classifications row
  double load_s = 0, filter_s = 0, store_s = 0;
  std::vector<std::string> warnings;
};

// Classifies the points of reconstruction `name` in the caller's transaction (on error it throws
// and the caller's rollback leaves everything as it was). Throws Error when there is no such
// reconstruction or its points are not in the map frame (SfM before `geolift align`).
ClassifyReport ClassifyReconstruction(sql::Connection& conn, const std::string& name,
                                      const ClassifyOptions& options);

// The report as {"points", "classes": {"ground": N, "building": N, "unclassified": N, ...}, ...}.
nlohmann::json ClassifyReportJson(const ClassifyReport& report);

// ASPRS class names as the report uses them ("ground", "building", "class_26" for codes without
// one).
std::string AsprsClassName(int code);

}  // namespace geolift::ingest
