// geolift resection PHOTO... --reconstruction NAME: pose new photos against an aligned
// reconstruction, with the lifted model vetoing poses that cannot be right (resect/).
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>

#include "cli/context.h"
#include "cli/photo_files.h"
#include "cli/resection_options.h"
#include "core/error.h"
#include "core/progress.h"
#include "resect/resection_run.h"

namespace geolift::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct ResectionCommandOptions {
  std::vector<std::string> photos;
  ResectionFlags flags;
  int jobs = 0;
  bool retry = false;
  bool json = false;

  void Check() const {
    if (photos.empty()) FailUsage("give photos (files or folders)");
    if (jobs < 0) FailUsage("--jobs must be 0 (one per core) or more");
  }
};

void PrintOutcome(const resect::PhotoResection& o) {
  const std::string name = o.path.filename().string();
  if (!o.error.empty()) {
    std::cout << fmt::format("{}: not resectioned: {}\n", name, o.error);
  } else if (o.result.posed) {
    std::cout << fmt::format("{}: posed, {} inliers, {:.2f} px, cluster {} ({:.2f} s)\n", name,
                             o.result.inliers, o.result.mean_error_px, o.result.cluster, o.seconds);
  } else {
    std::cout << fmt::format("{}: refused: {}\n", name, o.result.reason);
    for (const auto& c : o.result.candidates) {
      if (c.pose_found)
        std::cout << fmt::format("  cluster {}: {}: {}\n", c.cluster, c.verdict, c.reason);
    }
  }
}

int RunResection(const Context& ctx, ResectionCommandOptions& o) {
  o.Check();
  const resect::ResectionRunOptions options = o.flags.Resolved();
  const std::vector<fs::path> photos = ExpandPhotos(o.photos);
  sql::Connection conn = ctx.Connect();
  const resect::ResectionRun run(conn, options);
  const std::map<std::string, std::string> done =
      o.retry ? std::map<std::string, std::string>{} : run.Stored(conn);
  std::vector<fs::path> todo;
  for (const auto& p : photos)
    if (!done.count(p.filename().string())) todo.push_back(p);
  spdlog::info(
      "{} photo(s): {} to resection, {} done before ({} points with descriptors in {} "
      "clusters)",
      photos.size(), todo.size(), photos.size() - todo.size(), run.points(), run.clusters());

  std::unique_ptr<tbb::global_control> threads;
  if (o.jobs > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<size_t>(o.jobs));
  Progress progress("resection", todo.size(), "photos");
  json report = json::array();
  int posed = 0, refused = 0, errors = 0;
  double seconds = 0;
  // In chunks: the photos of a chunk in parallel, then each stored in its own transaction, so an
  // interrupted run keeps what it finished and a rerun carries on from there.
  constexpr size_t kChunk = 16;
  for (size_t begin = 0; begin < todo.size(); begin += kChunk) {
    const size_t end = std::min(todo.size(), begin + kChunk);
    std::vector<resect::PhotoResection> outcomes(end - begin);
    tbb::parallel_for(begin, end, [&](size_t i) { outcomes[i - begin] = run.Resect(todo[i]); });
    for (const resect::PhotoResection& out : outcomes) {
      seconds += out.seconds;
      const json j = run.Report(out);
      if (out.error.empty()) {
        sql::Transaction tx(conn);
        run.Store(conn, out);
        tx.Commit();
        (out.result.posed ? posed : refused)++;
      } else {
        ++errors;
      }
      if (!o.json) PrintOutcome(out);
      report.push_back(j);
      progress.Add(1);
    }
  }
  progress.Finish();
  if (o.json) {
    PrintJson({{"reconstruction", options.reconstruction},
               {"photos", photos.size()},
               {"skipped", photos.size() - todo.size()},
               {"posed", posed},
               {"refused", refused},
               {"errors", errors},
               {"seconds_per_photo", todo.empty() ? 0.0 : seconds / todo.size()},
               {"results", report}});
  } else {
    std::cout << fmt::format("{} posed, {} refused, {} unreadable, {} done before\n", posed,
                             refused, errors, photos.size() - todo.size());
  }
  return errors > 0 ? 1 : 0;
}

}  // namespace

void RegisterResectionCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<ResectionCommandOptions>();
  CLI::App* c = app.add_subcommand(
      "resection", "Pose new photos against an aligned reconstruction, the map vetoing bad poses");
  c->footer(
      "\nEach photo's SIFT is matched to the reconstruction's points cluster by cluster (k-means "
      "of\nthe camera centres); a pose per cluster by RANSAC P3P; a pose below the ground, inside "
      "a\nbuilding, too high or too tilted, or whose inliers the rendered model hides, is "
      "refused.\nEach plausible pose is then matched again against the points the model lets it "
      "see\n(guided, near their projections: repeated facades no longer decide by which twin a "
      "cluster\nsees alone); the one with most such matches becomes a posed image (source "
      "resection) named by\nthe file name, ready for geolift render and context. Photos done "
      "before are "
      "skipped\n(--retry redoes them). Intrinsics: --camera FILE, --same-camera NAME or the "
      "photo's EXIF.\nExample:\n  geolift resection photos/ --reconstruction campus --json > "
      "resection.json\n");
  c->add_option("PHOTO", o->photos, "Photos (JPEG, PNG, TIFF) or folders of them")->required();
  AddResectionFlags(c, o->flags);
  c->add_flag("--retry", o->retry, "Resection photos done before again");
  c->add_option("--jobs", o->jobs, "Threads (0: one per core)")->capture_default_str();
  c->add_flag("--json", o->json, "Print a JSON report");
  c->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunResection(ctx, *o); }; });
}

}  // namespace geolift::cli
