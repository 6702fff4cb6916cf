// geolift: lifts 2D GIS maps into 3D geometric context for photos. One command table; each command
// lives in a *_command.cc file; exceptions are caught here, once.
#include <cstdio>
#include <iostream>

#include "cli/context.h"
#include "core/error.h"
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

int Main(int argc, char** argv) {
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
                 "$GEOLIFT_DB and the embedded database");
  app.add_flag("-q,--quiet", ctx.global.quiet, "Only warnings and errors; no progress bars");
  app.add_flag("-v,--verbose", ctx.global.verbose, "Debug messages");
  app.set_version_flag("--version", "geolift 0.1.0");

  RegisterInitCommand(app, ctx);
  RegisterIngestCommands(app, ctx);
  RegisterAlignCommand(app, ctx);
  RegisterImageCommands(app, ctx);
  RegisterLiftCommands(app, ctx);
  RegisterExportCommand(app, ctx);
  RegisterBuildCommand(app, ctx);
  RegisterRenderCommands(app, ctx);
  RegisterEvalCommands(app, ctx);
  RegisterInfoCommand(app, ctx);
  RegisterDbCommands(app, ctx);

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
