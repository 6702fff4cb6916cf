#include "jobs/lift_jobs.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>

#include "core/error.h"
#include "lift/assign_rules.h"
#include "lift/overlay.h"
#include "lift/points.h"
#include "lift/rules.h"
#include "sql/project.h"

namespace geolift::jobs {

void LiftJobArguments::Check() const {
  // A tile narrower than a centimetre would make a unit per feature vertex; a tile index must fit.
  if (!(tile_m >= 0.01 && tile_m <= 1e7)) FailUsage("--tile-m {} is not 0.01 to 1e7 m", tile_m);
  if (stitch_hops < 2 || overlay_hops < 0 || stitch_hops > 10 || overlay_hops > 10)
    FailUsage("the halo's rings: stitching 2 to 10, overlay 0 to 10");
}

nlohmann::json LiftJobArguments::ToJson() const {
  nlohmann::json j = {{"tile_m", tile_m},
                      {"rules_source", rules_source},
                      {"rules_yaml", rules_yaml},
                      {"layer_rank", layer_rank},
                      {"unclassified_points", unclassified_points},
                      {"point_sources", point_sources},
                      {"stitch_hops", stitch_hops},
                      {"overlay_hops", overlay_hops}};
  // The frame's doubles as JSON numbers: nlohmann writes them so that they read back exactly.
  if (point_frame)
    j["point_frame"] = {{"origin", {point_frame->origin.x(), point_frame->origin.y()}},
                        {"nx", point_frame->nx},
                        {"ny", point_frame->ny}};
  return j;
}

LiftJobArguments LiftJobArguments::FromJson(const nlohmann::json& json) {
  LiftJobArguments a;
  try {
    a.tile_m = json.at("tile_m").get<double>();
    a.rules_source = json.at("rules_source").get<std::string>();
    a.rules_yaml = json.at("rules_yaml").get<std::string>();
    a.layer_rank = json.at("layer_rank").get<std::map<std::string, int>>();
    a.unclassified_points = json.at("unclassified_points").get<bool>();
    a.point_sources = json.at("point_sources").get<std::vector<std::string>>();
    a.stitch_hops = json.at("stitch_hops").get<int>();
    a.overlay_hops = json.at("overlay_hops").get<int>();
    if (json.contains("point_frame")) {
      const nlohmann::json& f = json.at("point_frame");
      lift::PointGridFrame frame;
      frame.origin = {f.at("origin").at(0).get<double>(), f.at("origin").at(1).get<double>()};
      frame.nx = f.at("nx").get<int>();
      frame.ny = f.at("ny").get<int>();
      a.point_frame = frame;
    }
  } catch (const nlohmann::json::exception& e) {
    Fail("the lift job's arguments are not what geolift wrote: {}", e.what());
  }
  a.Check();
  return a;
}

lift::LiftRequest LiftJobArguments::Request() const {
  lift::LiftRequest request;
  request.rules = lift::ParseRules(rules_yaml, rules_source);
  request.rules_yaml = rules_yaml;
  return request;
}

LiftJobPlan PlanLiftJob(sql::Connection& conn, const lift::LiftRequest& request, double tile_m) {
  LiftJobPlan plan;
  LiftJobArguments& a = plan.arguments;
  a.tile_m = tile_m;
  a.rules_source = request.rules.source;
  a.rules_yaml = request.rules_yaml;
  a.Check();
  {
    sql::Transaction tx(conn);  // LoadLiftJob locks the features while it reads them
    lift::LiftJob whole = lift::LoadLiftJob(conn, request);
    a.point_frame = lift::PointGridFrameOf(whole.input.points, lift::kPointGridCellM);
    const auto& cls = whole.input.points.classification;
    a.unclassified_points = std::any_of(cls.begin(), cls.end(), [](int16_t c) { return c < 0; });
    a.point_sources = whole.run.point_sources;
    lift::LiftReport unused;
    a.layer_rank = lift::OverlayLayerOrder(whole.input.features,
                                           lift::AssignRules(whole.input, request.rules, unused));
  }
  const auto project = sql::LoadProject(conn);
  if (!project) Fail("the project has no CRS yet; ingest a map first");
  const Eigen::Vector3d origin = project->origin.value_or(Eigen::Vector3d::Zero());
  for (const lift::TileKey& t : lift::OccupiedTiles(lift::LoadFeatureBoxes(conn, origin), tile_m))
    plan.units.push_back({fmt::format("tile {} {}", t.i, t.j), {{"i", t.i}, {"j", t.j}}});
  if (plan.units.empty()) Fail("the project has no features with a geometry to lift");
  return plan;
}

namespace {

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// Lifts one tile: its owned features with their halo (lift/shard.h), the meshes of the owned ones
// stored with the unit's completion.
class LiftTileRunner : public UnitRunner {
 public:
  LiftTileRunner(sql::Connection& conn, const JobRecord& job)
      : args_(LiftJobArguments::FromJson(job.arguments)), request_(args_.Request()) {
    const auto project = sql::LoadProject(conn);
    if (!project) Fail("the project has no CRS yet; ingest a map first");
    origin_ = project->origin.value_or(Eigen::Vector3d::Zero());
    index_ = std::make_unique<lift::FeatureBoxIndex>(lift::LoadFeatureBoxes(conn, origin_));
    halo_ = lift::HaloFor(request_.rules, args_.unclassified_points);
    halo_.stitch_hops = args_.stitch_hops;
    halo_.overlay_hops = args_.overlay_hops;
  }

  UnitOutcome Run(sql::Connection& conn, const Claim& claim) override {
    const auto t0 = std::chrono::steady_clock::now();
    lift::TileKey tile;
    try {
      tile = {claim.arguments.at("i").get<int64_t>(), claim.arguments.at("j").get<int64_t>()};
    } catch (const nlohmann::json::exception& e) {
      Fail("unit {}: its arguments {} name no tile: {}", claim.key, claim.arguments.dump(),
           e.what());
    }
    const lift::TilePlan plan = index_->PlanTile(tile, args_.tile_m, halo_);
    UnitOutcome outcome;
    if (plan.owned.empty()) return outcome;  // its features were deleted since the submit
    lift::LiftRequest request = request_;
    request.feature_ids = plan.lifted;
    request.points_box = plan.points_box;
    request.store_ids = plan.owned;
    auto job = std::make_shared<lift::LiftJob>();
    {
      sql::Transaction tx(conn);  // read only: rolled back
      *job = lift::LoadLiftJob(conn, request);
    }
    job->input.point_frame = args_.point_frame;
    job->input.layer_rank = args_.layer_rank;
    lift::ComputeLift(*job, /*checks=*/false);
    spdlog::info("lift: {}: {} owned of {} lifted features, {} points, in {:.2f} s", claim.key,
                 plan.owned.size(), plan.lifted.size(), job->input.points.xyz.size(), Since(t0));
    outcome.commit = [job](sql::Connection& c) { lift::StoreMeshes(c, *job); };
    return outcome;
  }

 private:
  LiftJobArguments args_;
  lift::LiftRequest request_;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  std::unique_ptr<lift::FeatureBoxIndex> index_;
  lift::HaloOptions halo_;
};

}  // namespace

std::unique_ptr<UnitRunner> MakeLiftJobRunner(sql::Connection& conn, const JobRecord& job) {
  if (job.kind != "lift") Fail("job {} is a {} job, not a lift job", job.id, job.kind);
  return std::make_unique<LiftTileRunner>(conn, job);
}

}  // namespace geolift::jobs
