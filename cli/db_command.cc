// geolift db start|stop|status|url: the embedded PostgreSQL + PostGIS cluster.
#include <cstdlib>
#include <iostream>

#include "cli/context.h"
#include "core/error.h"
#include "sql/connection.h"
#include "sql/embedded.h"

namespace geolift::cli {
namespace {

struct DbOptions {
  bool tcp = false;
  int port = 5432;
  bool json = false;
};

bool ExternalDatabase(const Context& ctx) {
  const char* env = std::getenv("GEOLIFT_DB");
  return (ctx.global.db_url && !ctx.global.db_url->empty()) || (env && *env);
}

int RunStart(const Context& ctx, const DbOptions& options) {
  if (ExternalDatabase(ctx)) {
    FailUsage(
        "--db or GEOLIFT_DB names an external database; 'geolift db start' manages only the "
        "embedded one");
  }
  sql::EmbeddedCluster cluster(sql::DefaultGeoliftHome());
  const bool was_running = cluster.Status().running;
  sql::ClusterStartOptions start;
  start.tcp = options.tcp;
  start.port = options.port;
  const std::string url = cluster.EnsureRunning(start);
  // Bring the schema up to date now rather than on the first command.
  sql::Connection conn = ctx.Connect();
  std::cout << (was_running ? "already running: " : "started: ") << url << "\n";
  if (options.tcp) std::cout << "tcp: " << cluster.Url(true) << "\n";
  return 0;
}

int RunStop(const Context& ctx) {
  sql::EmbeddedCluster cluster(sql::DefaultGeoliftHome());
  const bool stopped = cluster.Stop();
  std::cout << (stopped ? "stopped" : "not running") << " (" << cluster.home().string() << ")\n";
  return 0;
}

int RunStatus(const Context& ctx, const DbOptions& options) {
  sql::EmbeddedCluster cluster(sql::DefaultGeoliftHome());
  const sql::ClusterStatus s = cluster.Status();
  if (options.json) {
    nlohmann::json j = {{"home", cluster.home().string()},
                        {"data_dir", cluster.data_dir().string()},
                        {"initialised", s.initialised},
                        {"running", s.running},
                        {"pid", s.pid ? nlohmann::json(*s.pid) : nlohmann::json()},
                        {"server_user", s.server_user},
                        {"postgres_version", s.version},
                        {"port", s.port},
                        {"tcp", s.tcp},
                        {"url", cluster.Url()},
                        {"external_db", ExternalDatabase(ctx)}};
    PrintJson(j);
    return s.running ? 0 : 1;
  }
  std::cout << "home:      " << cluster.home().string() << "\n";
  if (!s.initialised) {
    std::cout << "state:     not created yet (any command that needs the database creates it)\n";
    return 1;
  }
  std::cout << "state:     " << (s.running ? "running" : "stopped");
  if (s.pid) std::cout << " (pid " << *s.pid << ")";
  std::cout << "\nserver:    PostgreSQL " << s.version << ", OS user " << s.server_user << "\n"
            << "socket:    " << cluster.socket_dir().string() << " port " << s.port
            << (s.tcp ? " (and TCP on localhost)" : " (no TCP)") << "\n"
            << "url:       " << cluster.Url() << "\n"
            << "log:       " << cluster.log_file().string() << "\n";
  if (ExternalDatabase(ctx))
    std::cout << "note:      --db/GEOLIFT_DB is set; commands use that database\n";
  return s.running ? 0 : 1;
}

int RunUrl(const Context& ctx, const DbOptions& options) {
  if (ExternalDatabase(ctx)) {
    const char* env = std::getenv("GEOLIFT_DB");
    std::cout << (ctx.global.db_url ? *ctx.global.db_url : std::string(env)) << "\n";
    return 0;
  }
  sql::EmbeddedCluster cluster(sql::DefaultGeoliftHome());
  cluster.EnsureRunning();
  std::cout << cluster.Url(options.tcp) << "\n";
  return 0;
}

}  // namespace

void RegisterDbCommands(CLI::App& app, Context& ctx) {
  CLI::App* db = app.add_subcommand(
      "db", "Manage geolift's embedded PostgreSQL + PostGIS cluster (under $GEOLIFT_HOME)");
  db->require_subcommand(1);
  db->footer(
      "\nThe cluster lives in $GEOLIFT_HOME (default ~/.geolift): pgdata/ (data), run/ (unix "
      "socket),\n"
      "log/postgres.log. It listens on the socket only; 'db start --tcp' adds localhost:PORT with\n"
      "the password kept in $GEOLIFT_HOME/password. The socket (run/, mode 0700) takes only the "
      "OS\n"
      "user who made the cluster. As root, the server runs as the OS user 'postgres' (or\n"
      "$GEOLIFT_SERVER_USER), given search permission on the directories above GEOLIFT_HOME by an\n"
      "ACL entry for that user alone (setfacl; refused without it). Commands start it on "
      "demand.\n\n"
      "  psql \"$(geolift db url)\"        open a SQL shell on the project database");
  auto options = std::make_shared<DbOptions>();

  CLI::App* start = db->add_subcommand("start", "Create (first time) and start the cluster");
  start->add_flag("--tcp", options->tcp, "Also listen on localhost:PORT (password authentication)");
  start->add_option("--port", options->port, "Port for the socket name and TCP")
      ->capture_default_str();
  start->callback(
      [&ctx, options] { ctx.action = [&ctx, options] { return RunStart(ctx, *options); }; });

  CLI::App* stop = db->add_subcommand("stop", "Stop the cluster (open transactions roll back)");
  stop->callback([&ctx] { ctx.action = [&ctx] { return RunStop(ctx); }; });

  CLI::App* status = db->add_subcommand(
      "status", "Say whether the cluster runs, where, as whom (exit 1 if not running)");
  status->add_flag("--json", options->json, "Machine-readable output");
  status->callback(
      [&ctx, options] { ctx.action = [&ctx, options] { return RunStatus(ctx, *options); }; });

  CLI::App* url = db->add_subcommand(
      "url", "Print a connection URL for psql, QGIS or libpq (starts the cluster)");
  url->add_flag("--tcp", options->tcp, "The TCP URL with the password (after 'db start --tcp')");
  url->callback(
      [&ctx, options] { ctx.action = [&ctx, options] { return RunUrl(ctx, *options); }; });
}

}  // namespace geolift::cli
