// geolift init --crs EPSG:N: create the project with its CRS (and optionally its local origin).
#include <iostream>

#include "cli/context.h"
#include "core/error.h"
#include "ingest/crs.h"
#include "ingest/gis.h"

namespace geolift::cli {
namespace {

struct InitOptions {
  std::string crs;
  std::vector<double> origin;
};

int RunInit(const Context& ctx, const InitOptions& options) {
  const int epsg = ingest::ParseEpsgCode(options.crs);
  ingest::CheckProjectEpsg(epsg);
  std::optional<std::array<double, 3>> origin;
  if (!options.origin.empty()) {
    if (options.origin.size() != 2 && options.origin.size() != 3) {
      FailUsage("--origin takes X,Y or X,Y,Z (metres in the project CRS)");
    }
    origin = std::array<double, 3>{options.origin[0], options.origin[1],
                                   options.origin.size() == 3 ? options.origin[2] : 0.0};
    for (double v : *origin) {
      if (!std::isfinite(v)) FailUsage("--origin: coordinates must be finite");
    }
  }
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const bool created = ingest::InitProject(conn, epsg, origin);
  tx.Commit();
  std::cout << (created ? "project created: EPSG:" : "project exists: EPSG:") << epsg << "\n";
  return 0;
}

}  // namespace

void RegisterInitCommand(CLI::App& app, Context& ctx) {
  auto options = std::make_shared<InitOptions>();
  CLI::App* init = app.add_subcommand("init", "Create the project: its CRS and local origin");
  init->add_option("--crs", options->crs,
                   "Project CRS, projected and in metres (EPSG:28992 for the Netherlands, "
                   "EPSG:326zz for a UTM zone)")
      ->required();
  init->add_option("--origin", options->origin,
                   "Local origin X,Y[,Z] near the site (default: the centre of the first data, "
                   "rounded to 100 m)")
      ->delimiter(',')
      ->expected(2, 3);
  init->footer(
      "\nWithout init, the first ingested layer sets the project CRS (a geographic layer picks "
      "its\n"
      "UTM zone). Running init again with the same CRS is harmless; another CRS is refused.");
  init->callback(
      [&ctx, options] { ctx.action = [&ctx, options] { return RunInit(ctx, *options); }; });
}

}  // namespace geolift::cli
