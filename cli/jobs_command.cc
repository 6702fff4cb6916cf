// geolift jobs submit|status|retry, geolift worker and geolift slurm submit (issue 17): work in
// units claimed from the database by any number of workers, on this machine or on a Slurm
// cluster, against one shared database.
#include <fmt/format.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <optional>

#include "cli/context.h"
#include "cli/photo_files.h"
#include "cli/render_options.h"
#include "cli/reports.h"
#include "cli/resection_options.h"
#include "core/error.h"
#include "jobs/image_jobs.h"
#include "jobs/lift_jobs.h"
#include "jobs/queue.h"
#include "jobs/resection_jobs.h"
#include "jobs/slurm.h"
#include "jobs/worker.h"
#include "segment/detections_file.h"
#include "sql/database.h"
#include "sql/posed_images.h"

namespace fs = std::filesystem;

namespace geolift::cli {
namespace {

// What a job over posed images is made of: the images and, for context, the command's settings.
struct ImageJobOptions {
  std::vector<std::string> images;
  bool all = false;
  std::string out;
  bool force = false;
  query::ContextSettings settings;
  std::string detections;  // DETS.json for the seg_features output
  std::string seg_dtype = "float16";
  bool json = false;
};

void AddImageJobOptions(CLI::App* c, ImageJobOptions& o, bool context) {
  c->add_option("--images", o.images, "Posed images by name (NAME or SOURCE/NAME)");
  c->add_flag("--all", o.all, "Every posed image");
  if (context) {
    c->add_option("--out", o.out, "The shared output folder; each image gets DIR/NAME/");
    c->add_flag("--force", o.force, "Re-render images whose folder is already complete");
    AddContextSettingsOptions(c, o.settings);
    c->add_option("--detections", o.detections,
                  "DETS.json: detections for the seg_features output's detection channel (each "
                  "unit keeps its image's: the workers do not read the file)")
        ->check(CLI::ExistingFile);
    c->add_option("--seg-dtype", o.seg_dtype, "Element type of seg_features.npy")
        ->check(CLI::IsMember({"float16", "float32"}))
        ->capture_default_str();
  } else {
    c->add_option("--range", o.settings.range_m,
                  "Only meshes within this distance of a camera (m; 0: all)")
        ->capture_default_str();
  }
  c->add_flag("--json", o.json, "Print the job as JSON");
}

struct SubmittedJob {
  int64_t id = 0;
  size_t units = 0;
};

// Makes the job and its units (one per image).
SubmittedJob SubmitImageJob(sql::Connection& conn, const std::string& kind,
                            const ImageJobOptions& o) {
  if (o.all == !o.images.empty()) FailUsage("give --all or --images NAME...");
  const std::vector<sql::PosedImageRecord> records = sql::SelectPosedImages(conn, o.all, o.images);
  if (kind == "context") {
    if (o.out.empty()) FailUsage("give the shared output folder: --out DIR");
    o.settings.Check();
    const bool seg_features = query::OutputSelection::Parse(o.settings.outputs).seg_features;
    if (!o.detections.empty() && !seg_features)
      FailUsage("--detections feeds the seg_features output: add it to --outputs");
    std::optional<segment::DetectionsByImage> detections;
    if (!o.detections.empty()) detections = segment::ReadDetectionsFile(o.detections);
    jobs::ContextJobArguments args;
    args.out = fs::absolute(o.out).lexically_normal();
    args.force = o.force;
    args.settings = o.settings;
    args.detections = detections.has_value();
    args.seg_dtype = o.seg_dtype;
    return {jobs::SubmitJob(conn, kind, args.ToJson(),
                            jobs::ContextUnits(records, detections ? &*detections : nullptr)),
            records.size()};
  }
  if (!(o.settings.range_m >= 0)) FailUsage("--range must be 0 or more metres");
  return {jobs::SubmitJob(conn, kind, {{"range_m", o.settings.range_m}}, jobs::IndexUnits(records)),
          records.size()};
}

// A sharded lift: a unit per tile of --tile-m that owns a feature (lift/shard.h).
struct LiftJobOptions {
  double tile_m = 500;
  std::string rules;
  int overlay_hops = 2;
  bool json = false;
};

void AddLiftJobOptions(CLI::App* c, LiftJobOptions& o) {
  c->add_option("--tile-m", o.tile_m,
                "Tile size (m, project frame): a unit per tile that owns a feature (the tile "
                "holding its bounding box's centre)")
      ->capture_default_str();
  c->add_option("--rules", o.rules, "YAML rule file (default: the built-in rules)")
      ->check(CLI::ExistingFile);
  c->add_option("--overlay-rings", o.overlay_hops,
                "Rings of neighbours lifted beyond those whose heights a tile needs, for the "
                "overlay's snapping and cutting (more: exact for longer snapping chains)")
      ->capture_default_str();
  c->add_flag("--json", o.json, "Print the job as JSON");
}

SubmittedJob SubmitLiftJob(sql::Connection& conn, const LiftJobOptions& o) {
  lift::LiftRequest request = LiftRequestFor(o.rules);
  jobs::LiftJobPlan plan = jobs::PlanLiftJob(conn, request, o.tile_m);
  plan.arguments.overlay_hops = o.overlay_hops;
  plan.arguments.Check();
  return {jobs::SubmitJob(conn, "lift", plan.arguments.ToJson(), plan.units), plan.units.size()};
}

const char* kResectionJobHelp =
    "\nA unit per photo, keyed by its file name; a worker resections it as geolift resection does\n"
    "(the reconstruction's points and the model loaded once per worker) and stores the posed\n"
    "image, or the refusal with its reason (resections), with the unit's completion. A refused\n"
    "photo's unit is done (the worker says \"done: refused: REASON\"); a photo that cannot be\n"
    "read fails its unit with the reason (geolift jobs status). Photos done before are skipped\n"
    "(--retry redoes them). The photos' paths are made absolute: the workers must see them "
    "there.\n";

// A resection job: a unit per photo, with the options of geolift resection.
struct ResectionJobOptions {
  std::vector<std::string> photos;
  ResectionFlags flags;
  bool retry = false;
  bool json = false;
};

void AddResectionJobOptions(CLI::App* c, ResectionJobOptions& o) {
  c->add_option("PHOTO", o.photos, "Photos (JPEG, PNG, TIFF) or folders of them")->required();
  AddResectionFlags(c, o.flags);
  c->add_flag("--retry", o.retry, "Resection photos done before again");
  c->add_flag("--json", o.json, "Print the job as JSON");
}

SubmittedJob SubmitResectionJob(sql::Connection& conn, const ResectionJobOptions& o) {
  jobs::ResectionJobArguments args;
  args.run = o.flags.Resolved();
  args.retry = o.retry;
  const std::vector<fs::path> photos = ExpandPhotos(o.photos);
  // What the workers would each refuse is refused here, once: the reconstruction and the camera.
  resect::CheckResectionRun(conn, args.run);
  return {jobs::SubmitJob(conn, "resection", args.ToJson(), jobs::ResectionUnits(photos)),
          photos.size()};
}

void PrintSubmitted(int64_t job_id, const std::string& kind, size_t units, bool json) {
  if (json) {
    PrintJson({{"job", job_id}, {"kind", kind}, {"units", units}});
    return;
  }
  std::cout << fmt::format(
      "job {}: {} over {} unit(s), queued; run workers with: geolift worker --job {}\n", job_id,
      kind, units, job_id);
}

int RunSubmitLift(const Context& ctx, const LiftJobOptions& o) {
  sql::Connection conn = ctx.Connect();
  const SubmittedJob job = SubmitLiftJob(conn, o);
  PrintSubmitted(job.id, "lift", job.units, o.json);
  return 0;
}

int RunSubmit(const Context& ctx, const std::string& kind, const ImageJobOptions& o) {
  sql::Connection conn = ctx.Connect();
  const SubmittedJob job = SubmitImageJob(conn, kind, o);
  PrintSubmitted(job.id, kind, job.units, o.json);
  return 0;
}

struct StatusOptions {
  int64_t job_id = 0;
  bool json = false;
};

int RunStatus(const Context& ctx, const StatusOptions& o) {
  sql::Connection conn = ctx.Connect();
  const auto statuses =
      jobs::LoadJobStatus(conn, o.job_id > 0 ? std::optional<int64_t>(o.job_id) : std::nullopt);
  if (o.json) {
    nlohmann::json all = nlohmann::json::array();
    for (const auto& s : statuses) all.push_back(s.ToJson());
    PrintJson(o.job_id > 0 ? all.at(0) : all);
    return 0;
  }
  if (statuses.empty()) std::cout << "no jobs (geolift jobs submit makes one)\n";
  for (const auto& s : statuses) {
    std::cout << fmt::format("job {} ({}, {}): {} queued, {} running, {} done, {} failed\n",
                             s.job.id, s.job.kind, s.created_at, s.queued, s.running, s.done,
                             s.failed);
    for (const auto& f : s.failures)
      std::cout << fmt::format("  failed {} (attempt {}, {}): {}\n", f.key, f.attempts, f.worker,
                               f.error);
  }
  return 0;
}

int RunRetry(const Context& ctx, int64_t job_id) {
  sql::Connection conn = ctx.Connect();
  const int64_t n = jobs::RetryFailed(conn, job_id);
  std::cout << fmt::format("job {}: {} failed unit(s) queued again\n", job_id, n);
  return 0;
}

// The runner of a job's kind.
std::unique_ptr<jobs::UnitRunner> MakeRunner(sql::Connection& conn, const jobs::JobRecord& job) {
  if (job.kind == "resection") return jobs::MakeResectionJobRunner(conn, job);
  if (job.kind == "lift") return jobs::MakeLiftJobRunner(conn, job);
  return jobs::MakeImageJobRunner(conn, job);
}

struct WorkerCommandOptions {
  int64_t job_id = 0;
  double lease_s = 60;
  double grace_s = 20;
  int64_t max_units = 0;
  int threads = 0;
  bool json = false;
};

int RunWorkerCommand(const Context& ctx, const WorkerCommandOptions& o) {
  CommonRenderOptions threads_only;
  threads_only.jobs = o.threads;
  const auto threads = threads_only.Threads();
  jobs::WorkerOptions w;
  if (o.job_id != 0) w.job_id = o.job_id;
  w.lease_s = o.lease_s;
  w.max_units = o.max_units;
  w.grace_s = o.grace_s;
  w.worker = jobs::DefaultWorkerName();
  w.Check();
  const jobs::StopSignals stop;
  w.stop_requests = stop.requests();
  const bool progress = !ctx.global.quiet && !o.json;
  const jobs::WorkerReport r = jobs::RunWorker(
      [&ctx] { return ctx.Connect(); }, w, MakeRunner,
      [&](const jobs::Claim& c, const std::string& outcome) {
        if (progress)
          std::cerr << fmt::format("worker: job {} unit {}: {}\n", c.job_id, c.key, outcome);
      });
  if (o.json) {
    PrintJson({{"worker", w.worker},
               {"done", r.done},
               {"skipped", r.skipped},
               {"failed", r.failed},
               {"lost", r.lost},
               {"handed_back", r.handed_back},
               {"stopped_by", r.stopped ? strsignal(stop.last_signal()) : ""},
               {"seconds", r.seconds}});
  } else {
    std::cout << fmt::format(
        "worker {}: {} unit(s) done ({} already complete), {} failed, {} lost, in {:.2f} s{}\n",
        w.worker, r.done, r.skipped, r.failed, r.lost, r.seconds,
        r.stopped ? fmt::format("; stopped by {}, {} unit(s) handed back",
                                strsignal(stop.last_signal()), r.handed_back)
                  : "");
  }
  const int exit_code = r.failed == 0 ? 0 : 1;
  if (r.work_left_running) {
    // The handed-back unit's work still runs on its thread and cannot be interrupted: end here,
    // without unwinding under it.
    std::cout.flush();
    std::cerr.flush();
    std::_Exit(exit_code);
  }
  return exit_code;
}

// What `slurm submit` does whatever the kind: where the logs go (OUT/.geolift-slurm, or the current
// folder's for a job without --out), the sbatch options, and the submit of the job itself.
struct SlurmSubmission {
  jobs::SlurmOptions slurm;
  bool dry_run = false;
};

struct SlurmCommandOptions {
  ImageJobOptions job;
  SlurmSubmission submission;
};

struct SlurmLiftOptions {
  LiftJobOptions job;
  SlurmSubmission submission;
};

struct SlurmResectionOptions {
  ResectionJobOptions job;
  SlurmSubmission submission;
};

fs::path ThisBinary() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) Fail("cannot find the geolift binary (/proc/self/exe: {})", ec.message());
  // geolift-full runs the command; the tasks run the front binary beside it, which execs it.
  return self.parent_path() / "geolift";
}

int RunSlurm(const Context& ctx, SlurmSubmission o, const std::string& out, bool json,
             const std::function<int64_t(sql::Connection&)>& submit_job) {
  o.slurm.geolift = ThisBinary();
  const fs::path base = out.empty() ? fs::current_path() : fs::absolute(out);
  o.slurm.log_dir = (base / ".geolift-slurm").lexically_normal();
  o.slurm.Check();
  if (o.dry_run) {
    // Nothing is made: the job and its units exist only once submitted.
    std::string script = jobs::SbatchScript(o.slurm, "JOB_ID");
    script.insert(script.find('\n') + 1,
                  "# --dry-run: no job was made; geolift slurm submit makes it and puts its id "
                  "in place of JOB_ID\n");
    std::cout << script;
    return 0;
  }
  sql::DatabaseOptions db;
  db.url = ctx.global.db_url;
  const std::string url = sql::ResolveDatabaseUrl(db);
  sql::Connection conn = ctx.Connect();
  const int64_t job_id = submit_job(conn);
  fs::create_directories(o.slurm.log_dir);
  const fs::path script = o.slurm.log_dir / fmt::format("job-{}.sbatch", job_id);
  std::ofstream(script) << jobs::SbatchScript(o.slurm, std::to_string(job_id));
  if (!fs::exists(script)) Fail("cannot write {}", script.string());
  const std::string slurm_id = jobs::SubmitSbatch(script, url);
  if (json) {
    PrintJson({{"job", job_id},
               {"slurm_job", slurm_id},
               {"script", script.string()},
               {"workers", o.slurm.workers}});
  } else {
    std::cout << fmt::format(
        "job {}: submitted to Slurm as {} ({} array tasks; script {}); geolift jobs status {}\n",
        job_id, slurm_id, o.slurm.workers, script.string(), job_id);
  }
  return 0;
}

int RunSlurmSubmit(const Context& ctx, const std::string& kind, const SlurmCommandOptions& o) {
  if (kind == "context" && o.job.out.empty()) FailUsage("give the shared output folder: --out DIR");
  return RunSlurm(ctx, o.submission, o.job.out, o.job.json,
                  [&](sql::Connection& conn) { return SubmitImageJob(conn, kind, o.job).id; });
}

void RegisterSubmit(CLI::App* parent, Context& ctx) {
  CLI::App* submit = parent->add_subcommand("submit", "Make a job of units for workers");
  submit->require_subcommand(1);
  for (const std::string kind : {"context", "index"}) {
    auto o = std::make_shared<ImageJobOptions>();
    CLI::App* c = submit->add_subcommand(
        kind, kind == "context" ? "A unit per posed image: its context files in the shared --out"
                                : "A unit per posed image: what it sees (image_visibility)");
    AddImageJobOptions(c, *o, kind == "context");
    c->callback(
        [&ctx, o, kind] { ctx.action = [&ctx, o, kind] { return RunSubmit(ctx, kind, *o); }; });
  }
  auto l = std::make_shared<LiftJobOptions>();
  CLI::App* lc = submit->add_subcommand(
      "lift", "A unit per tile: its features lifted as a one-process geolift lift lifts them");
  AddLiftJobOptions(lc, *l);
  lc->footer(
      "\nEach tile lifts the features it owns with the neighbours and points their meshes depend "
      "on,\nand replaces their meshes when its unit completes; after the last unit,\n"
      "geolift lift check --job ID checks the whole model (closed solids, no cracks).\n");
  lc->callback([&ctx, l] { ctx.action = [&ctx, l] { return RunSubmitLift(ctx, *l); }; });
  auto r = std::make_shared<ResectionJobOptions>();
  CLI::App* c = submit->add_subcommand(
      "resection", "A unit per photo: its pose (or refusal) against the reconstruction");
  AddResectionJobOptions(c, *r);
  c->footer(kResectionJobHelp);
  c->callback([&ctx, r] {
    ctx.action = [&ctx, r] {
      sql::Connection conn = ctx.Connect();
      const SubmittedJob job = SubmitResectionJob(conn, *r);
      PrintSubmitted(job.id, "resection", job.units, r->json);
      return 0;
    };
  });
}

// --workers, --partition, --time, --cpus-per-task, --lease-s, --dry-run.
void AddSlurmOptions(CLI::App* c, SlurmSubmission& o) {
  c->add_option("--workers", o.slurm.workers, "Array tasks, each one worker")
      ->capture_default_str();
  c->add_option("--partition", o.slurm.partition, "Slurm partition (default: the cluster's)");
  c->add_option("--time", o.slurm.time, "Time limit per task (sbatch --time)");
  c->add_option("--cpus-per-task", o.slurm.cpus_per_task, "sbatch --cpus-per-task (0: default)");
  c->add_option("--lease-s", o.slurm.lease_s, "The workers' lease (s)")->capture_default_str();
  c->add_option("--grace-s", o.slurm.grace_s,
                "The workers' grace on SIGTERM (s): keep it below the cluster's KillWait")
      ->capture_default_str();
  c->add_flag("--dry-run", o.dry_run, "Print the sbatch script; make and submit nothing");
  c->footer(
      "\nThe tasks reach the database through GEOLIFT_DB, passed on by sbatch (never written\n"
      "into the script). The script and the tasks' logs go to DIR/.geolift-slurm/ (the current\n"
      "folder's for a job without --out). At the time limit or on scancel, Slurm's SIGTERM makes\n"
      "each worker hand its unit back at once for the others (geolift worker --help).\n"
      "  geolift --db postgresql://db.cluster/city slurm submit context --all --out /scratch/ctx "
      "--workers 64 --partition cpu --time 2:00:00\n");
}

void RegisterSlurm(CLI::App& app, Context& ctx) {
  CLI::App* slurm = app.add_subcommand("slurm", "Run a job's workers as a Slurm job array");
  slurm->require_subcommand(1);
  CLI::App* submit = slurm->add_subcommand(
      "submit", "Make a job and submit an sbatch array whose tasks run geolift worker");
  submit->require_subcommand(1);
  for (const std::string kind : {"context", "index"}) {
    auto o = std::make_shared<SlurmCommandOptions>();
    CLI::App* c = submit->add_subcommand(kind, "A " + kind + " job, run by --workers array tasks");
    AddImageJobOptions(c, o->job, kind == "context");
    AddSlurmOptions(c, o->submission);
    c->callback([&ctx, o, kind] {
      ctx.action = [&ctx, o, kind] { return RunSlurmSubmit(ctx, kind, *o); };
    });
  }
  auto l = std::make_shared<SlurmLiftOptions>();
  CLI::App* lc = submit->add_subcommand("lift", "A sharded lift job, run by --workers array tasks");
  AddLiftJobOptions(lc, l->job);
  AddSlurmOptions(lc, l->submission);
  lc->callback([&ctx, l] {
    ctx.action = [&ctx, l] {
      return RunSlurm(ctx, l->submission, "", l->job.json,
                      [&](sql::Connection& conn) { return SubmitLiftJob(conn, l->job).id; });
    };
  });
  auto r = std::make_shared<SlurmResectionOptions>();
  CLI::App* c =
      submit->add_subcommand("resection", "A resection job, run by --workers array tasks");
  AddResectionJobOptions(c, r->job);
  AddSlurmOptions(c, r->submission);
  c->callback([&ctx, r] {
    ctx.action = [&ctx, r] {
      return RunSlurm(ctx, r->submission, "", r->job.json,
                      [&](sql::Connection& conn) { return SubmitResectionJob(conn, r->job).id; });
    };
  });
}

}  // namespace

void RegisterJobsCommands(CLI::App& app, Context& ctx) {
  CLI::App* jobs_app = app.add_subcommand(
      "jobs", "Work in units claimed from the database by geolift worker (any number, any host)");
  jobs_app->require_subcommand(1);
  RegisterSubmit(jobs_app, ctx);

  auto status = std::make_shared<StatusOptions>();
  CLI::App* s = jobs_app->add_subcommand("status", "Queued, running, done, failed units per job");
  s->add_option("ID", status->job_id, "One job (default: every job)");
  s->add_flag("--json", status->json, "As JSON");
  s->callback([&ctx, status] { ctx.action = [&ctx, status] { return RunStatus(ctx, *status); }; });

  auto retry_id = std::make_shared<int64_t>(0);
  CLI::App* r = jobs_app->add_subcommand("retry", "Queue a job's failed units again");
  r->add_option("ID", *retry_id, "The job")->required();
  r->callback(
      [&ctx, retry_id] { ctx.action = [&ctx, retry_id] { return RunRetry(ctx, *retry_id); }; });

  auto w = std::make_shared<WorkerCommandOptions>();
  CLI::App* worker = app.add_subcommand(
      "worker",
      "Claim units of the jobs and run them until none is left (run as many as you like)");
  worker->add_option("--job", w->job_id, "Only this job's units (default: any job's)");
  worker
      ->add_option("--lease-s", w->lease_s,
                   "Lease of a claimed unit, renewed every third of it; a unit whose worker "
                   "dies is claimed again after it")
      ->capture_default_str();
  worker->add_option("--max-units", w->max_units, "Stop after this many units (0: no limit)")
      ->capture_default_str();
  worker
      ->add_option("--grace-s", w->grace_s,
                   "On SIGTERM or SIGINT: claim no more, give the unit in hand this long to "
                   "finish, then hand it back (a second signal: at once)")
      ->capture_default_str();
  worker->add_option("--jobs", w->threads, "Threads (0: one per core)")->capture_default_str();
  worker->add_flag("--json", w->json, "Print a JSON summary");
  worker->footer(
      "\nA worker stops when no unit is queued and none is running under a lease that could still\n"
      "expire. Each unit's result (its folder in the job's --out, its rows) is committed with\n"
      "the unit's completion, only while the worker still holds the unit. SIGTERM (Slurm's time\n"
      "limit, scancel) or SIGINT stops it: the unit in hand finishes within --grace-s or is\n"
      "handed back, queued again at once for the other workers; the exit status is then 0 (1 if\n"
      "a unit it ran failed).\n");
  worker->callback([&ctx, w] { ctx.action = [&ctx, w] { return RunWorkerCommand(ctx, *w); }; });

  RegisterSlurm(app, ctx);
}

}  // namespace geolift::cli
