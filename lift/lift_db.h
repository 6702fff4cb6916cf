// The lifter against the database: features, points and overrides in; meshes out (one
// transaction, the caller's); the stored model back for export and ray casting.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "lift/lifter.h"
#include "lift/model.h"
#include "lift/rules.h"
#include "sql/connection.h"

namespace geolift::lift {

struct LiftRequest {
  Rules rules;
  std::string rules_yaml;           // the text of the rules, recorded with the run
  std::vector<std::string> layers;  // store meshes only for these layers (empty: all)
  std::vector<std::string> labels;  // ... and these labels (empty: all)
};

struct LiftRun {
  LiftReport report;
  int64_t stored = 0;    // meshes written
  int64_t replaced = 0;  // meshes they replaced
  int64_t points = 0;    // points the lift used
  std::vector<std::string> point_sources;
  double load_s = 0, lift_s = 0, store_s = 0;
};

// Lifts the project's features (all of them, so that neighbours stitch the same way whatever is
// selected) and stores the meshes of the selected ones, replacing their earlier meshes.
LiftRun LiftProject(sql::Connection& conn, const LiftRequest& request);

// The lift report as lift_runs.report stores it.
nlohmann::json LiftReportJson(const LiftReport& report);

// The stored model (optionally only some labels), in the project's local frame.
LiftedModel LoadModel(sql::Connection& conn, const std::vector<std::string>& labels = {});

// Manual corrections. FEATURE is a feature id, or LAYER/SOURCE_ID.
struct OverrideRow {
  int64_t feature_id = 0;
  std::string layer, source_path, source_id;
  std::optional<double> height_m, base_m;
  std::optional<std::string> rule;
};
OverrideRow SetOverride(sql::Connection& conn, const std::string& feature,
                        const LiftOverride& value, bool clear);
std::vector<OverrideRow> ListOverrides(sql::Connection& conn);

}  // namespace geolift::lift
