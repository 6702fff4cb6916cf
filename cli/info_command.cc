// geolift info [--json]: what the project holds.
#include <iostream>

#include "cli/context.h"
#include "query/info.h"

namespace geolift::cli {

void RegisterInfoCommand(CLI::App& app, Context& ctx) {
  auto json = std::make_shared<bool>(false);
  CLI::App* info = app.add_subcommand(
      "info", "Show the project: CRS, layers, features per label, reconstructions");
  info->add_flag(
      "--json", *json,
      "Stable JSON for scripts: {crs, origin, features, labels, layers, reconstructions}");
  info->callback([&ctx, json] {
    ctx.action = [&ctx, json] {
      sql::Connection conn = ctx.Connect();
      const nlohmann::json doc = query::ProjectInfo(conn);
      if (*json) {
        PrintJson(doc);
      } else {
        std::cout << query::FormatProjectInfo(doc);
      }
      return 0;
    };
  });
}

}  // namespace geolift::cli
