// geolift init --crs EPSG:N: create the project with its CRS (and optionally its local origin).
#include <array>
#include <charconv>
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include "cli/context.h"
#include "core/error.h"
#include "ingest/crs.h"
#include "ingest/gis.h"

namespace geolift::cli {
namespace {

struct InitOptions {
  std::string crs;
  std::string origin;  // "X,Y" or "X,Y,Z"; empty: none given
};

// --origin's "X,Y" or "X,Y,Z" (Z 0 when left out), finite numbers.
std::array<double, 3> ParseOrigin(const std::string& text) {
  std::vector<std::string> parts(1);
  for (char c : text) {
    if (c == ',') {
      parts.emplace_back();
    } else {
      parts.back() += c;
    }
  }
  std::array<double, 3> xyz = {0, 0, 0};
  bool ok = parts.size() == 2 || parts.size() == 3;
  for (size_t i = 0; ok && i < parts.size(); ++i) {
    const char* end = parts[i].data() + parts[i].size();
    const auto [stop, ec] = std::from_chars(parts[i].data(), end, xyz[i]);
    ok = ec == std::errc() && stop == end && std::isfinite(xyz[i]);
  }
  if (!ok) {
    FailUsage("--origin: expected X,Y or X,Y,Z (finite metres in the project CRS), got '{}'", text);
  }
  return xyz;
}

int RunInit(const Context& ctx, const InitOptions& options) {
  const int epsg = ingest::ParseEpsgCode(options.crs);
  ingest::CheckProjectEpsg(epsg);
  std::optional<std::array<double, 3>> origin;
  if (!options.origin.empty()) origin = ParseOrigin(options.origin);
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
                   "Local origin near the site, in metres of the project CRS: X,Y or X,Y,Z (Z "
                   "0 when left out). Default: the centre of the first data, X and Y rounded to "
                   "100 m")
      ->type_name("X,Y[,Z]");
  init->footer(
      "\nWithout init, the first ingested layer sets the project CRS (a geographic layer picks "
      "its\n"
      "UTM zone). Running init again with the same CRS is harmless; another CRS is refused.");
  init->callback(
      [&ctx, options] { ctx.action = [&ctx, options] { return RunInit(ctx, *options); }; });
}

}  // namespace geolift::cli
