#include "jobs/resection_jobs.h"

#include "core/error.h"

namespace fs = std::filesystem;

namespace geolift::jobs {

nlohmann::json ResectionJobArguments::ToJson() const {
  return {{"resection", run.ToJson()}, {"retry", retry}};
}

ResectionJobArguments ResectionJobArguments::FromJson(const nlohmann::json& json) {
  ResectionJobArguments a;
  try {
    a.retry = json.at("retry").get<bool>();
    a.run = resect::ResectionRunOptions::FromJson(json.at("resection"));
  } catch (const nlohmann::json::exception& e) {
    Fail("the resection job's arguments {} are not what geolift wrote: {}", json.dump(), e.what());
  }
  return a;
}

std::vector<UnitSpec> ResectionUnits(const std::vector<fs::path>& photos) {
  std::vector<UnitSpec> units;
  units.reserve(photos.size());
  for (const fs::path& p : photos)
    units.push_back({p.filename().string(), {{"path", fs::absolute(p).lexically_normal()}}});
  return units;
}

namespace {

class ResectionRunner : public UnitRunner {
 public:
  ResectionRunner(sql::Connection& conn, const JobRecord& job)
      : args_(ResectionJobArguments::FromJson(job.arguments)), run_(conn, args_.run) {}

  UnitOutcome Run(sql::Connection& conn, const Claim& claim) override {
    UnitOutcome outcome;
    if (!args_.retry && run_.Done(conn, claim.key)) {
      outcome.skipped = true;
      return outcome;
    }
    const auto path = claim.arguments.find("path");
    if (path == claim.arguments.end() || !path->is_string())
      Fail("the unit {} has no photo path (arguments {})", claim.key, claim.arguments.dump());
    auto photo =
        std::make_shared<const resect::PhotoResection>(run_.Resect(path->get<std::string>()));
    if (!photo->error.empty()) Fail("{}", photo->error);
    if (!photo->result.posed) outcome.note = "refused: " + photo->result.reason;
    outcome.commit = [this, photo](sql::Connection& c) { run_.Store(c, *photo); };
    return outcome;
  }

 private:
  ResectionJobArguments args_;
  resect::ResectionRun run_;
};

}  // namespace

std::unique_ptr<UnitRunner> MakeResectionJobRunner(sql::Connection& conn, const JobRecord& job) {
  if (job.kind != "resection")
    Fail("internal: job {} is a {} job, not a resection job", job.id, job.kind);
  return std::make_unique<ResectionRunner>(conn, job);
}

}  // namespace geolift::jobs
