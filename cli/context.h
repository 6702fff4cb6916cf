// What every command shares: the global flags and the way to reach the database.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "sql/connection.h"

namespace geolift::cli {

struct GlobalOptions {
  std::optional<std::string> db_url;  // --db; else $GEOLIFT_DB; else the embedded cluster
  bool quiet = false;
  bool verbose = false;
};

// The command chosen on the command line, run after parsing succeeds.
using Action = std::function<int()>;

struct Context {
  GlobalOptions global;
  Action action;

  // Connects (starting the embedded cluster if that is the database) and migrates the schema.
  sql::Connection Connect() const;
};

// Each file registers its subcommands on the app; the callback stores the action in `ctx`.
void RegisterDbCommands(CLI::App& app, Context& ctx);
void RegisterInitCommand(CLI::App& app, Context& ctx);
void RegisterInfoCommand(CLI::App& app, Context& ctx);
void RegisterIngestCommands(CLI::App& app, Context& ctx);
void RegisterAlignCommand(CLI::App& app, Context& ctx);
void RegisterClassifyCommand(CLI::App& app, Context& ctx);
void RegisterImageCommands(CLI::App& app, Context& ctx);
void RegisterLiftCommands(CLI::App& app, Context& ctx);
void RegisterExportCommand(CLI::App& app, Context& ctx);
void RegisterBuildCommand(CLI::App& app, Context& ctx);
void RegisterEvalCommands(CLI::App& app, Context& ctx);
void RegisterRenderCommands(CLI::App& app, Context& ctx);
void RegisterQueryCommands(CLI::App& app, Context& ctx);
void RegisterIndexCommand(CLI::App& app, Context& ctx);
void RegisterFeaturesCommand(CLI::App& app, Context& ctx);
void RegisterServeCommand(CLI::App& app, Context& ctx);
void RegisterResectionCommand(CLI::App& app, Context& ctx);
void RegisterDetectCommands(CLI::App& app, Context& ctx);
void RegisterJobsCommands(CLI::App& app, Context& ctx);
void RegisterSegmentCommands(CLI::App& app, Context& ctx);  // seg-context, segment train|apply

// Adds to every option of `app` and its subcommands that takes a value a check refusing an empty
// value (a usage error naming the option), after the commands are registered.
void RefuseEmptyValues(CLI::App& app);

// Prints JSON to stdout, pretty, with a final newline.
void PrintJson(const nlohmann::json& json);

}  // namespace geolift::cli
