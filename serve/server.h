// geolift serve: an HTTP server over the lifted model and its images. Loopback by default,
// read-only on the database (serve/pool.h), the model's BVH in memory (serve/scene_cache.h).
//   OGC API - Features (Part 1 core, GeoJSON; Part 2 CRS): /, /conformance, /collections, ...
//   context:  /images, /images/{name}, /images/{name}/context/{map}.{npy|png|tif},
//             POST /render, /images/{name}/features, /surface?x=&y=, /model.{gltf|glb|json}
// Every error is a JSON problem-details body (RFC 7807) with its status.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "serve/http_error.h"
#include "serve/pool.h"
#include "serve/scene_cache.h"

namespace httplib {
class Server;
struct Request;
struct Response;
}  // namespace httplib

namespace geolift::serve {

struct ServeOptions {
  std::string host = "127.0.0.1";
  int port = 8080;  // 0: any free port (Server::Port() tells which)
  std::string db_url;
  int threads = 32;        // requests served at once (a keep-alive client holds one)
  int db_connections = 8;  // at most this many database connections
  int64_t max_body_bytes = 1 << 20;
  int64_t max_render_pixels = 4096 * 4096;  // width x height of one POST /render
  int max_items = 10000;                    // the largest `limit` of an items request
  double statement_timeout_s = 10;
  double read_timeout_s = 5;  // a client that sends nothing for this long is dropped
  double scene_poll_s = 2;    // how often to look for a new lift (0: never)

  // Throws UsageError naming the option that is out of range.
  void Check() const;
};

// What the route handlers share.
class ServeContext {
 public:
  ServeContext(const ServeOptions& options, ConnectionPool& pool, SceneCache& scene)
      : options_(options), pool_(pool), scene_(scene) {}
  const ServeOptions& options() const { return options_; }
  SceneCache& scene() const { return scene_; }
  ConnectionPool& pool() const { return pool_; }

  // Runs `work` with a leased connection; a failure of the connection itself (the database went
  // away) becomes HttpError 503, other errors pass through.
  template <typename F>
  auto WithDb(F&& work) const {
    auto conn = pool_.Acquire();
    try {
      return work(*conn);
    } catch (const HttpError&) {
      throw;
    } catch (const Error& e) {
      RethrowIfDisconnected(*conn, e);
      throw;
    }
  }

 private:
  static void RethrowIfDisconnected(sql::Connection& conn, const Error& e);

  const ServeOptions& options_;
  ConnectionPool& pool_;
  SceneCache& scene_;
};

using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;
// Wraps a handler: HttpError -> its status, geolift::Error -> 400, anything else -> 500, each as
// problem details; nothing escapes into the server's threads.
Handler Guarded(Handler handler);

// The base URL the client used (scheme, Host header): "http://127.0.0.1:8080".
std::string BaseUrl(const httplib::Request& req);

class Server {
 public:
  // Connects to the database, loads the model and binds the port; throws Error when one fails.
  explicit Server(ServeOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  int Port() const { return port_; }
  const ServeOptions& options() const { return options_; }
  SceneCache& scene() { return *scene_; }
  ConnectionPool& pool() { return *pool_; }

  // Serves until Stop() (from another thread or a signal handler's thread).
  void Run();
  void Stop();

 private:
  ServeOptions options_;
  std::unique_ptr<ConnectionPool> pool_;
  std::unique_ptr<SceneCache> scene_;
  std::unique_ptr<ServeContext> context_;
  std::vector<std::shared_ptr<void>> routes_;  // the route handlers' state (outlives http_)
  std::unique_ptr<httplib::Server> http_;
  int port_ = 0;
};

}  // namespace geolift::serve
