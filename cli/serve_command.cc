// geolift serve [--host 127.0.0.1] [--port 8080]: the model and its images over HTTP (serve/).
#include <fmt/format.h>
#include <signal.h>

#include <iostream>
#include <thread>

#include "cli/context.h"
#include "core/error.h"
#include "serve/server.h"
#include "sql/database.h"

namespace geolift::cli {
namespace {

const char* kServeHelp =
    "\nWhat it serves (the answers are JSON unless the path names a file type):\n"
    "  GET  /                                  OGC API - Features landing page (GDAL's OAPIF\n"
    "  GET  /collections[/{id}/items?bbox=]    driver, QGIS and others read it)\n"
    "  GET  /images                            posed images; /images/{name}: its camera file\n"
    "  GET  /images/{name}/context/depth.npy   depth|range|normals|labels|feature_ids as .npy,\n"
    "                                          .png or .tif, rendered from the model in memory\n"
    "  GET  /images/{name}/features            the features it sees (pixels, share, depths)\n"
    "  POST /render?maps=depth,labels          a camera file as the body; the maps as .npz\n"
    "  GET  /surface?x=&y=[&crs=EPSG:N]        height, label and feature of the top surface\n"
    "  GET  /model.glb | /model.city.json      the lifted model, optionally "
    "?bbox=minx,miny,maxx,maxy\n"
    "Errors are JSON problem details (RFC 7807). The server reads the database as the role\n"
    "geolift_reader in read-only transactions, and picks up a new lift without a restart.\n"
    "Example:\n"
    "  geolift serve --port 8080 &\n"
    "  curl 'http://127.0.0.1:8080/collections/features/items?bbox=4.36,52.00,4.37,52.01'\n"
    "  curl 'http://127.0.0.1:8080/collections/features/items?bbox=85000,446000,85100,446100"
    "&bbox-crs=EPSG:28992'\n";

int RunServe(const Context& ctx, serve::ServeOptions o) {
  o.Check();
  sql::DatabaseOptions db;
  db.url = ctx.global.db_url;
  o.db_url = sql::ResolveDatabaseUrl(db);
  sql::OpenDatabase(db);  // brings the schema up to date before the read-only role connects
  // SIGINT and SIGTERM end the server: blocked here (and in every thread started from now on),
  // taken by one thread that stops the server, which finishes the requests in flight.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  serve::Server server(o);
  const auto scene = server.scene().CurrentOrNull();
  std::cout << fmt::format("geolift serve: listening on http://{}:{}/ ({}; database read-only{})\n",
                           o.host.find(':') != std::string::npos ? "[" + o.host + "]" : o.host,
                           server.Port(),
                           scene ? fmt::format("lift run {}, {} triangles", scene->lift_run_id,
                                               scene->triangles)
                                 : std::string("nothing lifted yet"),
                           server.pool().UsesReaderRole() ? " as geolift_reader" : "")
            << std::flush;
  std::thread stopper([&] {
    int signal = 0;
    sigwait(&stop_signals, &signal);
    if (signal != 0) server.Stop();
  });
  server.Run();
  // Run() may also end without a signal (a listen error): wake the stopper with one of ours.
  pthread_kill(stopper.native_handle(), SIGTERM);
  stopper.join();
  std::cerr << "geolift serve: stopped\n";
  return 0;
}

}  // namespace

void RegisterServeCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<serve::ServeOptions>();
  CLI::App* c = app.add_subcommand(
      "serve", "Serve the model, its images and their context over HTTP (OGC API - Features)");
  c->footer(kServeHelp);
  c->add_option("--host", o->host,
                "Address to listen on (loopback by default; 0.0.0.0 opens it to the network)")
      ->capture_default_str();
  c->add_option("--port", o->port, "TCP port (0: any free port, printed at start)")
      ->capture_default_str();
  c->add_option("--threads", o->threads, "Requests served at once")->capture_default_str();
  c->add_option("--db-connections", o->db_connections, "Database connections at most")
      ->capture_default_str();
  c->add_option("--max-body-bytes", o->max_body_bytes, "Largest request body")
      ->capture_default_str();
  c->add_option("--max-render-pixels", o->max_render_pixels,
                "Largest width x height a render may ask for")
      ->capture_default_str();
  c->add_option("--max-items", o->max_items, "Largest page of features or images")
      ->capture_default_str();
  c->add_option("--statement-timeout", o->statement_timeout_s,
                "Seconds one database query may take")
      ->capture_default_str();
  c->add_option("--poll", o->scene_poll_s,
                "Seconds between checks for a new lift (0: never reload the model)")
      ->capture_default_str();
  c->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunServe(ctx, *o); }; });
}

}  // namespace geolift::cli
