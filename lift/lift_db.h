// The lifter against the database: features, points and overrides in; meshes out (one
// transaction, the caller's); the stored model back for export and ray casting.
#pragma once

#include <array>
#include <future>
#include <memory>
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
  // Part of the map (a tile of a sharded lift, lift/shard.h): only these features (sorted ids) and
  // the points in `points_box` (local frame: min x, min y, max x, max y), and only the meshes of
  // `store_ids` (sorted) replaced and stored.
  std::optional<std::vector<int64_t>> feature_ids;
  std::optional<std::array<double, 4>> points_box;
  std::optional<std::vector<int64_t>> store_ids;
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
// selected) and stores the meshes of the selected ones, replacing their earlier meshes:
// LoadLiftJob, BeginStore, ComputeLift and StoreLift in a row.
LiftRun LiftProject(sql::Connection& conn, const LiftRequest& request);

// The steps of LiftProject, for callers that have the points already (geolift build keeps them
// from its ingest). Only LoadLiftJob, BeginStore and StoreLift use the connection.
struct MeshStore;
struct LiftJob {
  LiftRequest request;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // the project's local frame
  int srid = 0;
  LiftInput input;
  LiftRun run;
  LiftedModel model;                    // ComputeLift's
  std::vector<int64_t> sheet_features;  // for its checks
  std::shared_ptr<MeshStore> store;     // BeginStore's COPY (aborted if never finished)
  std::future<LiftReport> checks;       // CheckModel of the model, running (after `model`: it
                                        // is destroyed first, and waits for the checks)
};
// Features and overrides; the points too unless `load_points` is false (then the caller fills
// input.points, in the local frame and in the order LiftProject would read them, and
// run.point_sources).
LiftJob LoadLiftJob(sql::Connection& conn, const LiftRequest& request, bool load_points = true);
// Replaces the meshes that the job's selection replaces and begins the COPY of the new ones, so
// that ComputeLift sends each mesh as soon as it is final (the server stores the first ones while
// the lift makes the rest). Optional; the connection stays in the COPY until StoreLift.
void BeginStore(sql::Connection& conn, LiftJob& job);
// Lifts the job's input into job.model and, when `checks`, starts its checks on a thread of their
// own (they only read the model), so that they run while StoreLift stores it.
const LiftedModel& ComputeLift(LiftJob& job, bool checks = true);
// Stores job.model (what BeginStore's COPY has not had yet), then adds the checks to
// job.run.report and records the run (lift_runs).
void StoreLift(sql::Connection& conn, LiftJob& job);
// Only the meshes of StoreLift: no checks, no lift_runs row (a tile of a sharded lift).
void StoreMeshes(sql::Connection& conn, LiftJob& job);
// Records a lift run (lift_runs) with the job's rules and this report.
void RecordLiftRun(sql::Connection& conn, const LiftRequest& request, const LiftReport& report,
                   const std::vector<std::string>& point_sources);

// The reconstructions whose points the lift reads, in the order it reads them: those in map
// coordinates or aligned, that the rules' point_sources admit (by name).
struct LiftPointSource {
  int64_t recon_id = 0;
  std::string name;
  bool in_map = false;   // else aligned: the map-frame geometry is read
  bool patches = false;  // stored in point_patches (else a row per point)
  int64_t points = 0;
};
std::vector<LiftPointSource> LiftPointSources(sql::Connection& conn, const Rules& rules);

// The lift report as lift_runs.report stores it.
nlohmann::json LiftReportJson(const LiftReport& report);

// The latest lift_runs row: its rules (to lift again the same way) and the reconstructions whose
// points it read (nullopt for runs recorded before lift_runs.report had `point_sources`).
struct StoredLiftRun {
  int64_t id = 0;
  std::string rules_source, rules_yaml;
  std::optional<std::vector<std::string>> point_sources;
};
std::optional<StoredLiftRun> LastLiftRun(sql::Connection& conn);

// The stored model (optionally only some labels), in the project's local frame, with the
// project's labels (model.labels).
LiftedModel LoadModel(sql::Connection& conn, const std::vector<std::string>& labels = {});

// Which meshes LoadModel reads (model_load.cc); every one when the filter is empty.
struct ModelFilter {
  std::vector<std::string> labels;  // labels.name; empty: every label
  std::vector<std::string> layers;  // layers.name; empty: every layer
  // MINX, MINY, MAXX, MAXY in the project CRS: the features whose footprint (features.geom)
  // intersects this box.
  std::optional<std::array<double, 4>> bbox_crs;
  // Throws UsageError for an empty or non-finite box.
  void Check() const;
};
// Throws UsageError naming a label or layer the project does not have.
LiftedModel LoadModel(sql::Connection& conn, const ModelFilter& filter);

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
