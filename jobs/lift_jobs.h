// Sharded lift jobs (issue 17): `geolift jobs submit lift --tile-m M` makes one unit per tile of a
// regular grid in the project's local frame that owns a feature (lift/shard.h); `geolift worker`
// lifts a tile's owned features with their halo and replaces their meshes in the transaction that
// completes the unit, so that a killed worker leaves none of its tile stored and every stored
// mesh is the one-process lift's. `geolift lift check --job ID` checks the whole model afterwards.
#pragma once

#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "jobs/queue.h"
#include "jobs/worker.h"
#include "lift/lift_db.h"
#include "lift/shard.h"

namespace geolift::jobs {

// What every unit of a lift job shares: the rules, the tile size and what the whole map decides
// (the point grid's frame, the layers' overlay ranks, whether the cloud has unclassified points),
// taken once by `jobs submit` so that each tile lifts as the whole map would.
struct LiftJobArguments {
  double tile_m = 500;
  std::string rules_source, rules_yaml;
  std::optional<lift::PointGridFrame> point_frame;
  std::map<std::string, int> layer_rank;
  bool unclassified_points = false;
  std::vector<std::string> point_sources;  // the reconstructions read (for the lift run's record)
  int stitch_hops = 2, overlay_hops = 2;

  void Check() const;
  nlohmann::json ToJson() const;
  static LiftJobArguments FromJson(const nlohmann::json& json);
  lift::LiftRequest Request() const;  // the rules, parsed
};

struct LiftJobPlan {
  LiftJobArguments arguments;
  std::vector<UnitSpec> units;  // one per occupied tile, keyed "tile I J"
};

// Reads the map once (features and points) for what the whole map decides, and the tiles.
LiftJobPlan PlanLiftJob(sql::Connection& conn, const lift::LiftRequest& request, double tile_m);

// The runner of lift jobs; an Error for any other kind.
std::unique_ptr<UnitRunner> MakeLiftJobRunner(sql::Connection& conn, const JobRecord& job);

}  // namespace geolift::jobs
