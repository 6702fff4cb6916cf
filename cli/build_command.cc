// geolift build OUT --gis FILE... [--points FILE... --points-crs CRS]: files to a 3D model in one
// command and one transaction (init, ingest of the layers and clouds, lift, export), the way
// 3dfier goes from its inputs to CityJSON.
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <set>
#include <sstream>

#include "cli/context.h"
#include "cli/reports.h"
#include "core/error.h"
#include "ingest/crs.h"
#include "ingest/gis.h"
#include "ingest/sfm_ingest.h"
#include "lift/lift_db.h"
#include "lift/writers/writers.h"
#include "sql/project.h"

namespace geolift::cli {
namespace {

namespace fs = std::filesystem;

struct BuildOptions {
  std::string out;
  std::string format = "cityjson";
  std::vector<std::string> gis_files, point_files;
  std::string crs, points_crs, rules;
  std::string label_field, label, label_map, height_field;
  bool json = false;

  void Check() const {
    if (gis_files.empty()) FailUsage("--gis: give at least one map layer source");
    lift::ModelFormatFor(format, out);
    if (!point_files.empty() && points_crs.empty()) {
      FailUsage(
          "--points-crs is required with --points: build takes point clouds that are already in "
          "map coordinates (lidar; EPSG:7415 for AHN). SfM reconstructions need an alignment "
          "first: geolift ingest sfm, then geolift align");
    }
    if (!points_crs.empty()) ingest::ParseEpsgCode(points_crs);
    if (!crs.empty()) ingest::CheckProjectEpsg(ingest::ParseEpsgCode(crs));
    for (const auto* files : {&gis_files, &point_files}) {
      std::set<fs::path> seen;
      for (const std::string& f : *files) {
        if (!seen.insert(fs::weakly_canonical(f)).second) FailUsage("{} is given twice", f);
      }
    }
    std::set<std::string> names;
    for (const std::string& f : point_files) {
      if (!names.insert(fs::path(f).stem().string()).second) {
        FailUsage(
            "--points: two files are named {} (the name of a cloud in the project is its "
            "file name without extension); ingest them with geolift ingest sfm --name",
            fs::path(f).stem().string());
      }
    }
  }
};

// Build's work folder for OUT: ".<OUT's name>.build-<pid>-<n>" beside OUT (the same file system,
// so that a rename moves a file into place).
std::string WorkFolderPrefix(const fs::path& out) {
  return fmt::format(".{}.build-", out.filename().string());
}

fs::path StagingDir(const fs::path& out) {
  const fs::path parent = out.parent_path();
  if (!fs::is_directory(parent)) Fail("{}: no such directory", parent.string());
  for (int i = 0; i < 1000; ++i) {
    const fs::path dir =
        parent / fmt::format("{}{}-{}", WorkFolderPrefix(out), static_cast<long>(getpid()), i);
    std::error_code ec;
    if (fs::create_directory(dir, ec)) return dir;
  }
  Fail("cannot make a directory for the output beside {}", out.string());
}

// The pid in a work folder's name, or nullopt when the name is not one for OUT.
std::optional<long> WorkFolderPid(const fs::path& dir, const fs::path& out) {
  const std::string name = dir.filename().string();
  const std::string prefix = WorkFolderPrefix(out);
  if (name.rfind(prefix, 0) != 0) return std::nullopt;
  const std::string rest = name.substr(prefix.size());  // "<pid>-<n>"
  const size_t dash = rest.find('-');
  if (dash == 0 || dash == std::string::npos ||
      rest.find_first_not_of("0123456789-") != std::string::npos) {
    return std::nullopt;
  }
  return std::strtol(rest.substr(0, dash).c_str(), nullptr, 10);
}

// True when no process `pid` runs any more (this process has no work folder yet: its own pid in a
// folder's name is a build before it in this pid namespace, as in a container).
bool BuildIsGone(long pid) {
  if (pid == static_cast<long>(getpid())) return true;
  return ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

// For the tests: GEOLIFT_TEST_CRASH_AT=<point> kills the process there, as a kill -9 would.
void CrashPointForTests(const char* point) {
  const char* at = std::getenv("GEOLIFT_TEST_CRASH_AT");
  if (at != nullptr && std::string_view(at) == point) std::raise(SIGKILL);
}

// Records in this transaction's lift run (lift_runs.report.build_output) where its files wait, so
// that a build killed between the commit and the move is finished by the next one.
void RecordPendingOutput(sql::Connection& conn, const fs::path& staging,
                         const std::vector<fs::path>& files) {
  nlohmann::json pending = {{"work_folder", staging.string()}, {"files", nlohmann::json::array()}};
  for (const fs::path& f : files) pending["files"].push_back(f.string());
  conn.Query(
      "UPDATE lift_runs SET report = jsonb_set(report, '{build_output}', $1::jsonb) "
      "WHERE id = currval(pg_get_serial_sequence('lift_runs', 'id'))",
      pending.dump());
}

// Moves the files of a work folder into `dir` (checked: regular files or new names only).
void MoveIntoPlace(const fs::path& staging, const fs::path& dir) {
  for (const auto& e : fs::directory_iterator(staging)) {
    const fs::path target = dir / e.path().filename();
    lift::CheckOutputFile(target);
    std::error_code ec;
    fs::rename(e.path(), target, ec);
    if (ec) {
      Fail(
          "the model is in the database, but {} could not be moved to {}: {} (geolift export "
          "writes it again)",
          e.path().string(), dir.string(), ec.message());
    }
  }
}

// A build killed after its commit and before its files were moved into place left them in its
// work folder. The database holds their model (the database wins), so when the latest lift run is
// that build's, its files are moved into place now; a later lift made them outdated, and
// RemoveStaleWorkFolders removes them.
void FinishKilledBuild(sql::Connection& conn) {
  sql::Result r = conn.Exec(
      "SELECT report->'build_output' FROM lift_runs WHERE id = (SELECT max(id) FROM lift_runs)");
  if (r.Rows() == 0 || !r.OptText(0, 0)) return;
  const nlohmann::json pending = nlohmann::json::parse(*r.OptText(0, 0), nullptr, false);
  if (!pending.is_object() || !pending.contains("work_folder") || !pending.contains("files") ||
      pending["files"].empty()) {
    return;
  }
  const fs::path staging = pending["work_folder"].get<std::string>();
  const fs::path out = pending["files"][0].get<std::string>();
  const std::optional<long> pid = WorkFolderPid(staging, out);
  std::error_code ec;
  if (!pid || !fs::is_directory(staging, ec) || !BuildIsGone(*pid)) return;
  try {
    MoveIntoPlace(staging, out.parent_path());
  } catch (const Error& e) {
    spdlog::warn("the build (pid {}) killed after its commit left its files in {}: {}", *pid,
                 staging.string(), e.what());
    return;
  }
  fs::remove_all(staging, ec);
  spdlog::warn(
      "finished the build (pid {}) that was killed after its commit: {} now holds the model in "
      "the database",
      *pid, out.string());
}

// Work folders of OUT whose builds are gone (killed before their commit, or outdated by a later
// lift): removed.
void RemoveStaleWorkFolders(const fs::path& out) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(out.parent_path(), ec)) {
    const std::optional<long> pid = WorkFolderPid(e.path(), out);
    if (!pid || !e.is_directory(ec) || e.is_symlink(ec) || !BuildIsGone(*pid)) continue;
    std::error_code removed;
    fs::remove_all(e.path(), removed);
    if (removed) {
      spdlog::warn("cannot remove {}, left by a build that was killed: {}", e.path().string(),
                   removed.message());
    } else {
      spdlog::info("removed {}, left by a build (pid {}) that was killed", e.path().string(), *pid);
    }
  }
}

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

int RunBuild(const Context& ctx, const BuildOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  o.Check();
  // Everything that can be checked before the database is touched.
  ingest::GisIngestOptions gis_base;
  if (!o.label_field.empty()) gis_base.label_field = o.label_field;
  if (!o.label.empty()) gis_base.label = o.label;
  if (!o.label_map.empty()) gis_base.label_map = o.label_map;
  if (!o.height_field.empty()) gis_base.height_field = o.height_field;
  gis_base.replace = true;  // build again from the same files: the layers are swapped, not added
  for (const std::string& f : o.gis_files) {
    gis_base.path = f;
    gis_base.Check();
  }
  std::vector<ingest::SfmIngestOptions> clouds;
  for (const std::string& f : o.point_files) {
    ingest::SfmIngestOptions c;
    c.path = f;
    c.name = fs::path(f).stem().string();
    c.crs = o.points_crs;
    c.replace = true;
    c.Check();
    clouds.push_back(c);
  }
  lift::LiftRequest request = LiftRequestFor(o.rules);
  const fs::path final_out = fs::absolute(o.out);
  const std::vector<fs::path> final_files =
      lift::FilesWritten(lift::ModelFormatFor(o.format, final_out), final_out);
  for (const fs::path& f : final_files) lift::CheckOutputFile(f);

  std::ostringstream quiet;
  std::ostream& out = o.json ? static_cast<std::ostream&>(quiet) : std::cout;
  nlohmann::json seconds = nlohmann::json::object();
  auto t = std::chrono::steady_clock::now();
  auto lap = [&](const char* step) {
    seconds[step] = SecondsSince(t);
    t = std::chrono::steady_clock::now();
  };

  sql::Connection conn = ctx.Connect();
  FinishKilledBuild(conn);
  RemoveStaleWorkFolders(final_out);
  sql::Transaction tx(conn);
  seconds["connect"] = SecondsSince(start);
  t = std::chrono::steady_clock::now();
  if (!o.crs.empty()) ingest::InitProject(conn, ingest::ParseEpsgCode(o.crs));
  lap("init");

  int64_t features = 0, layers = 0;
  std::string project_crs;
  for (const std::string& f : o.gis_files) {
    ingest::GisIngestOptions options = gis_base;
    options.path = f;
    const ingest::GisIngestReport r = ingest::IngestGis(conn, options);
    project_crs = r.project_crs;
    for (const auto& layer : r.layers) {
      ++layers;
      features += layer.features;
    }
  }
  out << fmt::format("map: {} features from {} layers of {} source(s), project {}\n", features,
                     layers, o.gis_files.size(), project_crs);
  lap("gis");

  // The lift takes the clouds' points from memory, as ingest stores them, instead of reading them
  // back: when it would read exactly these clouds (the project holds no other cloud or aligned
  // reconstruction that the rules admit) in a local frame fixed before them.
  const auto project = sql::LoadProject(conn);
  const bool keep = !clouds.empty() && project && project->origin.has_value();
  // All clouds in one cloud, in ingest order (starts[i]: where cloud i starts). Reserved once for
  // the most points LAS files can hold (a LAS point record has at least 20 bytes; only what is used
  // is ever touched), so that LAS points are never copied as they grow (PLY ones may be).
  lift::PointCloud kept;
  std::vector<size_t> starts;
  if (keep) {
    uintmax_t bytes = 0;
    for (const auto& c : clouds) bytes += fs::file_size(c.path);
    kept.xyz.reserve(static_cast<size_t>(bytes / 20 + 1));
    kept.classification.reserve(static_cast<size_t>(bytes / 20 + 1));
  }
  nlohmann::json cloud_reports = nlohmann::json::array();
  for (size_t i = 0; i < clouds.size(); ++i) {
    starts.push_back(kept.xyz.size());
    auto sink = [&](const std::vector<ingest::SfmPoint>& batch, uint64_t /*total*/) {
      for (const ingest::SfmPoint& p : batch) {
        kept.xyz.push_back(p.xyz - *project->origin);
        kept.classification.push_back(p.classification ? static_cast<int16_t>(*p.classification)
                                                       : int16_t{-1});
      }
    };
    const ingest::SfmIngestReport r =
        ingest::IngestSfm(conn, clouds[i], keep ? ingest::PointBatchSink(sink) : nullptr);
    out << fmt::format("points: {} ({}): {} points in {}\n", r.name, r.format, r.points,
                       r.crs.value_or("?"));
    cloud_reports.push_back({{"name", r.name}, {"format", r.format}, {"points", r.points}});
  }
  starts.push_back(kept.xyz.size());
  lap("points");

  bool from_memory = keep;
  std::vector<size_t> used;  // the kept clouds the lift reads, in order
  if (keep) {
    for (const lift::LiftPointSource& s : lift::LiftPointSources(conn, request.rules)) {
      const auto it = std::find_if(clouds.begin(), clouds.end(),
                                   [&](const auto& c) { return c.name == s.name; });
      const size_t k = static_cast<size_t>(it - clouds.begin());
      if (it == clouds.end() || !s.in_map ||
          s.points != static_cast<int64_t>(starts[k + 1] - starts[k]) ||
          (!used.empty() && k <= used.back())) {
        from_memory = false;
        break;
      }
      used.push_back(k);
    }
  }
  lift::LiftJob job = lift::LoadLiftJob(conn, request, /*load_points=*/!from_memory);
  if (from_memory) {
    lift::PointCloud& points = job.input.points;
    if (used.size() == clouds.size()) {
      points = std::move(kept);  // all of them, in order
    } else {
      for (size_t k : used) {
        const auto a = static_cast<std::ptrdiff_t>(starts[k]);
        const auto b = static_cast<std::ptrdiff_t>(starts[k + 1]);
        points.xyz.insert(points.xyz.end(), kept.xyz.begin() + a, kept.xyz.begin() + b);
        points.classification.insert(points.classification.end(), kept.classification.begin() + a,
                                     kept.classification.begin() + b);
      }
    }
    for (size_t k : used) job.run.point_sources.push_back(clouds[k].name);
  }
  kept = {};
  lift::BeginStore(conn, job);
  lift::ComputeLift(job);
  lift::StoreLift(conn, job);
  const lift::LiftRun& run = job.run;
  PrintLiftRun(run, out);
  lap("lift");

  const lift::LiftedModel model = lift::LoadModel(conn);
  if (model.meshes.empty()) Fail("the lift made no meshes: nothing to write to {}", o.out);
  // Written into a work folder of its own beside OUT, and moved into place only once the database
  // has committed: a failure before leaves OUT (and an OBJ's MTL) as they were. The folder is
  // recorded in the transaction, so that a build killed after the commit is finished by the next.
  const fs::path staging = StagingDir(final_out);
  struct Cleanup {
    fs::path dir;
    ~Cleanup() {
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
  } cleanup{staging};
  const nlohmann::json written = WriteModel(
      model, o.format, (staging / final_out.filename()).string(), out, final_out.string());
  lap("export");
  RecordPendingOutput(conn, staging, final_files);
  tx.Commit();
  CrashPointForTests("build-before-rename");
  MoveIntoPlace(staging, final_out.parent_path());
  lap("commit");
  seconds["total"] = SecondsSince(start);
  if (o.json) {
    PrintJson({{"crs", project_crs},
               {"layers", layers},
               {"features", features},
               {"clouds", cloud_reports},
               {"lift", LiftRunJson(run)},
               {"export", written},
               {"seconds", seconds}});
  } else {
    std::cout << fmt::format("built {} in {:.2f} s\n", final_out.string(),
                             seconds["total"].get<double>());
  }
  return 0;
}

}  // namespace

void RegisterBuildCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<BuildOptions>();
  CLI::App* b = app.add_subcommand(
      "build", "Files to a 3D model in one command: ingest map and point clouds, lift, export");
  b->add_option("OUT", o->out, "Output model file (written whole, then renamed into place)")
      ->required();
  b->add_option("--gis", o->gis_files, "Map layer source(s): Shapefile, GeoPackage, GeoJSON, ...")
      ->required()
      ->check(CLI::ExistingPath);
  b->add_option("--points", o->point_files,
                "Point cloud file(s) in map coordinates (LAS, PLY); named by their file name")
      ->check(CLI::ExistingFile);
  b->add_option("--points-crs", o->points_crs,
                "CRS of the point clouds' coordinates (EPSG:7415 for AHN: RD New + NAP)");
  b->add_option("--crs", o->crs,
                "Project CRS, projected and in metres (default: from the first layer)");
  b->add_option("--format", o->format, "cityjson (default) | obj | ply | gltf")
      ->check(CLI::IsMember({"cityjson", "obj", "ply", "gltf"}));
  b->add_option("--rules", o->rules,
                "Lifting rules (YAML; default: geolift lift --print-default-rules)")
      ->check(CLI::ExistingFile);
  b->add_option("--label-field", o->label_field, "Layer attribute that gives the label");
  b->add_option("--label", o->label, "One label for every map feature");
  b->add_option("--label-map", o->label_map, "YAML map from attribute values to labels")
      ->check(CLI::ExistingFile);
  b->add_option("--height-field", o->height_field, "Numeric attribute with feature heights (m)");
  b->add_flag("--json", o->json, "Print the whole report (every step, timings) as JSON");
  b->footer(
      "\nOne transaction: on any error nothing is kept, in the database or on disk. Running build\n"
      "again with the same files swaps their layers and clouds for the new ones (as ingest\n"
      "--replace does: a layer or cloud of the same name, or of the same content, is replaced) "
      "and\n"
      "re-lifts; other layers and clouds of the project stay, and are lifted and written with\n"
      "them. OUT is moved into place after the commit; a build killed after its commit and before\n"
      "that move is finished by the next build (the database wins), and the work folders\n"
      "(.OUT.build-PID-N) of builds that were killed are removed. OUT's extension must fit\n"
      "--format (see geolift export --help). What build does is what these commands do\n"
      "one by one:\n"
      "  geolift init --crs CRS; geolift ingest gis FILE...; geolift ingest sfm CLOUD --name NAME\n"
      "  --crs POINTS_CRS (per cloud); geolift lift; geolift export FORMAT OUT\n"
      "Example (the bundled Delft example):\n"
      "  geolift build delft.city.json --crs EPSG:28992 --gis examples/delft/bgt/*.sqlite \\\n"
      "      --points examples/delft/ahn3_thinned_*.las --points-crs EPSG:7415");
  b->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunBuild(ctx, *o); }; });
}

}  // namespace geolift::cli
