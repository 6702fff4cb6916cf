// geolift: lifts 2D GIS maps into 3D geometric context for photos. One command table; each command
// lives in a *_command.cc file; exceptions are caught here, once.
//
// Built twice. geolift-full has every command. geolift (GEOLIFT_FRONT) has the commands that need
// neither GDAL nor OpenCV nor Embree (lift, export, classify, query, db), links only what they use,
// and starts in a fifth of the time (the dynamic loader's work for GDAL's hundred libraries is 0.1
// s of every command); for any other command, and for the overall --help and --version, it becomes
// geolift-full (exec, same arguments), which lies beside it.
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "cli/context.h"
#include "core/error.h"
#include "core/heap.h"
#include "core/log.h"
#include "sql/database.h"

namespace geolift::cli {

sql::Connection Context::Connect() const {
  sql::DatabaseOptions options;
  options.url = global.db_url;
  return sql::OpenDatabase(options);
}

void PrintJson(const nlohmann::json& json) {
  std::cout << json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
}

namespace {

#ifdef GEOLIFT_FRONT
// Whether the command line names one of this binary's commands: the first argument that is not a
// global option (--db takes a value) or an option's value. --help and --version before the command
// are the full binary's (its help lists every command).
bool RunsHere(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (a == "--db") {
      ++i;
      continue;
    }
    if (!a.empty() && a[0] == '-') {
      if (a == "-h" || a == "--help" || a == "--version") return false;
      continue;
    }
    return a == "lift" || a == "export" || a == "db" || a == "classify" || a == "query";
  }
  return false;
}

[[noreturn]] void ExecFull(char** argv) {
  std::error_code ec;
  std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) self = argv[0];
  const std::string full = (self.parent_path() / "geolift-full").string();
  execv(full.c_str(), argv);
  std::fprintf(stderr, "geolift: internal error: cannot run %s: %s\n", full.c_str(),
               std::strerror(errno));
  std::exit(3);
}
#endif

// The command line's unknown command, as the message to print: the first word that is neither an
// option nor a command of the group it follows, where that group needs a command (`geolift
// frobnicate`, `geolift ingest frob`). CLI11 would only say "A subcommand is required". The scan
// stops at a command's first option: what follows may be the option's value.
std::optional<std::string> UnknownCommand(const CLI::App& app, int argc, char** argv) {
  const CLI::App* group = &app;
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (!a.empty() && a[0] == '-') {
      if (group != &app) return std::nullopt;
      if (a == "--db") ++i;
      continue;
    }
    if (group->get_require_subcommand_min() == 0) return std::nullopt;
    const auto commands = group->get_subcommands([](const CLI::App*) { return true; });
    const auto named = std::find_if(commands.begin(), commands.end(), [&](const CLI::App* c) {
      return c->check_name(std::string(a));
    });
    if (named == commands.end()) {
      std::vector<std::string> names;
      for (const CLI::App* c : commands) names.push_back(c->get_name());
      const std::string where = group == &app ? "" : " " + group->get_name();
      return fmt::format("unknown command '{}'; the{} commands are: {} (geolift{} --help)", a,
                         where, fmt::join(names, ", "), where);
    }
    group = *named;
  }
  return std::nullopt;
}

int Main(int argc, char** argv) {
  UseHugePageHeap();
#ifdef GEOLIFT_FRONT
  if (!RunsHere(argc, argv)) ExecFull(argv);
#endif
  CLI::App app{
      "geolift lifts 2D GIS maps (building footprints, roads, lawns, water) into a 3D model and\n"
      "aligns Structure-from-Motion reconstructions to it, in a PostGIS database.\n\n"
      "The database is geolift's own PostgreSQL + PostGIS cluster under $GEOLIFT_HOME (default\n"
      "~/.geolift), started on demand, unless --db URL or $GEOLIFT_DB names another one.",
      "geolift"};
  app.require_subcommand(1);
  app.footer(
      "\nA first session:\n"
      "  geolift init --crs EPSG:28992\n"
      "  geolift ingest gis examples/delft/bgt/*.sqlite\n"
      "  geolift ingest sfm examples/delft/ahn3_thinned_1.las --name ahn3 --crs EPSG:7415\n"
      "  geolift info\n"
      "  psql \"$(geolift db url)\" -c 'SELECT label_id, count(*) FROM features GROUP BY 1'\n\n"
      "Run 'geolift COMMAND --help' for a command's flags.");
  Context ctx;
  app.add_option("--db", ctx.global.db_url,
                 "PostgreSQL/PostGIS connection URL (postgresql://user@host/db); overrides "
                 "$GEOLIFT_DB and the embedded database. Waits 10 s for an answer unless the URL "
                 "gives connect_timeout; the databases postgres, template0, template1 are refused");
  app.add_flag("-q,--quiet", ctx.global.quiet, "Only warnings and errors; no progress bars");
  app.add_flag("-v,--verbose", ctx.global.verbose, "Debug messages");
  app.set_version_flag("--version", "geolift 0.1.0");

#ifdef GEOLIFT_FRONT
  RegisterLiftCommands(app, ctx);
  RegisterExportCommand(app, ctx);
  RegisterClassifyCommand(app, ctx);
  RegisterQueryCommands(app, ctx);
  RegisterDbCommands(app, ctx);
#else
  RegisterInitCommand(app, ctx);
  RegisterIngestCommands(app, ctx);
  RegisterAlignCommand(app, ctx);
  RegisterClassifyCommand(app, ctx);
  RegisterImageCommands(app, ctx);
  RegisterLiftCommands(app, ctx);
  RegisterExportCommand(app, ctx);
  RegisterBuildCommand(app, ctx);
  RegisterRenderCommands(app, ctx);
  RegisterIndexCommand(app, ctx);
  RegisterFeaturesCommand(app, ctx);
  RegisterServeCommand(app, ctx);
  RegisterResectionCommand(app, ctx);
  RegisterJobsCommands(app, ctx);
  RegisterSegmentCommands(app, ctx);
  RegisterEvalCommands(app, ctx);
  RegisterDetectCommands(app, ctx);
  RegisterInfoCommand(app, ctx);
  RegisterQueryCommands(app, ctx);
  RegisterDbCommands(app, ctx);
#endif
  RefuseEmptyValues(app);

  if (const auto unknown = UnknownCommand(app, argc, argv)) {
    std::fprintf(stderr, "geolift: %s\n", unknown->c_str());
    return 2;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every other command-line problem is a usage error: 2.
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  InitLogging(ctx.global.quiet     ? Verbosity::kQuiet
              : ctx.global.verbose ? Verbosity::kVerbose
                                   : Verbosity::kNormal);
  if (!ctx.action) {
    std::cerr << app.help();
    return 2;
  }
  try {
    return ctx.action();
  } catch (const UsageError& e) {
    std::fprintf(stderr, "geolift: %s\n", e.what());
    return 2;
  } catch (const Error& e) {
    std::fprintf(stderr, "geolift: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geolift: internal error: %s\n", e.what());
    return 3;
  }
}

}  // namespace
}  // namespace geolift::cli

int main(int argc, char** argv) { return geolift::cli::Main(argc, argv); }
