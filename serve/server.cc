#include "serve/server.h"

#include <libpq-fe.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <charconv>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "serve/context_routes.h"
#include "serve/ogc_features.h"

// After Eigen: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace geolift::serve {

void ServeOptions::Check() const {
  if (host.empty()) FailUsage("--host: give an address to listen on, e.g. 127.0.0.1");
  if (port < 0 || port > 65535) FailUsage("--port {}: give 0..65535 (0: any free port)", port);
  if (threads < 2 || threads > 1024) FailUsage("--threads {}: give 2..1024", threads);
  if (db_connections < 1 || db_connections > 256)
    FailUsage("--db-connections {}: give 1..256", db_connections);
  if (max_body_bytes < 1024) FailUsage("--max-body-bytes {}: give at least 1024", max_body_bytes);
  if (max_render_pixels < 1) FailUsage("--max-render-pixels must be positive");
  if (max_items < 1) FailUsage("--max-items must be positive");
  if (!(statement_timeout_s > 0) || !std::isfinite(statement_timeout_s))
    FailUsage("--statement-timeout must be a positive number of seconds");
  if (!(read_timeout_s > 0) || !std::isfinite(read_timeout_s))
    FailUsage("--read-timeout must be a positive number of seconds");
  if (!(scene_poll_s >= 0) || !std::isfinite(scene_poll_s))
    FailUsage("--poll must be 0 (never) or a positive number of seconds");
}

void WriteProblem(httplib::Response& res, int status, const std::string& title,
                  const std::string& detail, const std::string& instance) {
  res.status = status;
  const nlohmann::json body = {{"type", "about:blank"},
                               {"title", title},
                               {"status", status},
                               {"detail", detail},
                               {"instance", instance}};
  res.set_content(body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace),
                  "application/problem+json");
}

namespace {

// Title and detail of the errors httplib itself answers (before any handler runs).
std::pair<const char*, const char*> HttpLibProblem(int status) {
  switch (status) {
    case 404:
      return {"Not Found", "no such resource; GET / lists what this server offers"};
    case 405:
      return {"Method Not Allowed", "this resource does not take that method"};
    case 413:
      return {"Payload Too Large",
              "the request body is larger than the server accepts (--max-body-bytes)"};
    case 414:
      return {"URI Too Long", "the request line is longer than 8192 bytes"};
    case 415:
      return {"Unsupported Media Type", "the body's Content-Encoding is not one this server reads"};
    case 416:
      return {"Range Not Satisfiable", "the Range header asks for bytes the answer does not have"};
    case 417:
      return {"Expectation Failed", "the Expect header asks for what this server does not do"};
    case 431:
      return {"Request Header Fields Too Large", "a header line is longer than 8192 bytes"};
    default:
      return {"Bad Request", "the request could not be read"};
  }
}

// The connections served at once; past it a new connection waits for a thread (and the process
// is near its default limit of 1024 open files anyway).
constexpr size_t kMaxConnectionThreads = 1024;

// httplib's task queue, one job per connection, served on one thread from its first byte to its
// close. A fixed pool of --threads threads let as many clients that send a byte a second (each
// read arriving within the read timeout) hold every thread, and the server answered nobody. This
// queue starts a thread for a connection that finds none idle, up to kMaxConnectionThreads; the
// threads stay for later connections. The requests served at once are bounded by RequestSlots.
class ConnectionThreads : public httplib::TaskQueue {
 public:
  ~ConnectionThreads() override { shutdown(); }
  void enqueue(std::function<void()> job) override {
    std::lock_guard lock(mutex_);
    jobs_.push_back(std::move(job));
    if (jobs_.size() > idle_ && threads_.size() < kMaxConnectionThreads && !stop_)
      threads_.emplace_back([this] { Work(); });
    ready_.notify_one();
  }
  void shutdown() override {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    ready_.notify_all();
    for (std::thread& t : threads_) {
      if (t.joinable()) t.join();
    }
  }

 private:
  void Work() {
    std::unique_lock lock(mutex_);
    for (;;) {
      ++idle_;
      ready_.wait(lock, [&] { return stop_ || !jobs_.empty(); });
      --idle_;
      if (jobs_.empty()) return;  // stopping, and nothing is left to serve
      std::function<void()> job = std::move(jobs_.front());
      jobs_.pop_front();
      lock.unlock();
      job();
      lock.lock();
    }
  }

  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::function<void()>> jobs_;
  std::vector<std::thread> threads_;
  size_t idle_ = 0;
  bool stop_ = false;
};

// --threads: the requests whose handlers run at once (what bounds their memory and CPU, now that a
// connection that is still sending its request holds a thread but no slot). One per server
// process, set while a Server lives.
class RequestSlots {
 public:
  explicit RequestSlots(int slots) : free_(slots), slots_(slots) {}
  // Waits up to 10 s for a slot; HttpError 503 after that.
  void Acquire() {
    std::unique_lock lock(mutex_);
    if (!freed_.wait_for(lock, std::chrono::seconds(10), [&] { return free_ > 0; }))
      FailUnavailable("all {} request slots stayed busy for 10 s (--threads); try again", slots_);
    --free_;
  }
  void Release() {
    {
      std::lock_guard lock(mutex_);
      ++free_;
    }
    freed_.notify_one();
  }
  static std::atomic<RequestSlots*>& Current() {
    static std::atomic<RequestSlots*> current{nullptr};
    return current;
  }

 private:
  std::mutex mutex_;
  std::condition_variable freed_;
  int free_;
  int slots_;
};

// Holds a request slot for a handler's run (none while no Server lives).
class SlotLease {
 public:
  SlotLease() : slots_(RequestSlots::Current().load()) {
    if (slots_) slots_->Acquire();
  }
  ~SlotLease() {
    if (slots_) slots_->Release();
  }
  SlotLease(const SlotLease&) = delete;
  SlotLease& operator=(const SlotLease&) = delete;

 private:
  RequestSlots* slots_;
};

}  // namespace

Handler Guarded(Handler handler) {
  return [handler = std::move(handler)](const httplib::Request& req, httplib::Response& res) {
    try {
      SlotLease slot;
      handler(req, res);
    } catch (const HttpError& e) {
      WriteProblem(res, e.status(), e.title(), e.what(), req.path);
    } catch (const UsageError& e) {
      WriteProblem(res, 400, "Bad Request", e.what(), req.path);
    } catch (const Error& e) {
      WriteProblem(res, 400, "Bad Request", e.what(), req.path);
    } catch (const std::bad_alloc&) {
      WriteProblem(res, 503, "Service Unavailable", "out of memory for this request", req.path);
    } catch (const std::exception& e) {
      spdlog::error("{} {}: {}", req.method, req.path, e.what());
      WriteProblem(res, 500, "Internal Server Error", e.what(), req.path);
    }
  };
}

std::string BaseUrl(const httplib::Request& req) {
  std::string host = req.get_header_value("Host");
  // Only what a host[:port] may hold: a forged Host header must not write markup into links.
  const bool plain = !host.empty() && host.size() < 256 &&
                     host.find_first_not_of(
                         "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                         "0123456789.-:[]") == std::string::npos;
  if (!plain) host = req.local_addr + ":" + std::to_string(req.local_port);
  return "http://" + host;
}

void ServeContext::RethrowIfDisconnected(sql::Connection& conn, const Error& e) {
  if (PQstatus(conn.raw()) != CONNECTION_OK) {
    FailUnavailable("the database connection was lost: {}", e.what());
  }
  const std::string what = e.what();
  if (what.find("canceling statement due to statement timeout") != std::string::npos) {
    FailUnavailable("the query took longer than the server's statement timeout");
  }
}

Server::Server(ServeOptions options) : options_(std::move(options)) {
  options_.Check();
  pool_ = std::make_unique<ConnectionPool>(
      options_.db_url, options_.db_connections,
      std::chrono::milliseconds(static_cast<int64_t>(options_.statement_timeout_s * 1000)));
  scene_ = std::make_unique<SceneCache>(*pool_, options_.scene_poll_s);
  context_ = std::make_unique<ServeContext>(options_, *pool_, *scene_);
  http_ = std::make_unique<httplib::Server>();
  auto slots = std::make_shared<RequestSlots>(options_.threads);
  RequestSlots::Current() = slots.get();
  routes_.push_back(slots);  // lives as long as the server
  http_->new_task_queue = [] { return new ConnectionThreads; };
  http_->set_payload_max_length(static_cast<size_t>(options_.max_body_bytes));
  const auto read_timeout = std::chrono::duration<double>(options_.read_timeout_s);
  http_->set_read_timeout(std::chrono::duration_cast<std::chrono::microseconds>(read_timeout));
  http_->set_write_timeout(std::chrono::seconds(10));
  // Headers and body go out in separate writes: without TCP_NODELAY, Nagle's algorithm holds
  // the body until the client's delayed ACK, 40 ms per keep-alive request.
  http_->set_tcp_nodelay(true);
  http_->set_keep_alive_max_count(10000);
  http_->set_keep_alive_timeout(5);
  // An answer is written as headers, then body: with Nagle's algorithm the body waits for the
  // client's delayed ACK of the headers (40 ms on Linux) on every keep-alive request.
  http_->set_tcp_nodelay(true);
  http_->set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a handler's own problem details
    const auto [title, detail] = HttpLibProblem(res.status);
    WriteProblem(res, res.status, title, detail, req.path);
  });
  // Bodies are checked before they are read. A chunked body is refused (httplib reads one whole,
  // whatever its size: --max-body-bytes holds only for a Content-Length), and so is a body
  // declared larger than --max-body-bytes (httplib would read and discard all of it first, or
  // wait for the read timeout when a client declares more than it sends). The answer says
  // "Connection: close"; what the client sends after it is read as requests of its own.
  http_->set_pre_routing_handler([max_bytes = options_.max_body_bytes](const httplib::Request& req,
                                                                       httplib::Response& res) {
    using Outcome = httplib::Server::HandlerResponse;
    if (req.has_header("Transfer-Encoding")) {
      WriteProblem(res, 411, "Length Required",
                   "send the body with a Content-Length: this server takes no chunked bodies",
                   req.path);
      res.set_header("Connection", "close");
      return Outcome::Handled;
    }
    if (!req.has_header("Content-Length")) return Outcome::Unhandled;
    const std::string text = req.get_header_value("Content-Length");
    uint64_t length = 0;
    const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), length);
    const bool number = !text.empty() && error == std::errc() && end == text.data() + text.size();
    if (number && length <= static_cast<uint64_t>(max_bytes)) return Outcome::Unhandled;
    if (number || error == std::errc::result_out_of_range) {
      WriteProblem(res, 413, "Payload Too Large",
                   fmt::format("the request body is {} bytes; this server accepts at most {} "
                               "(--max-body-bytes)",
                               text.substr(0, 32), max_bytes),
                   req.path);
    } else {
      WriteProblem(res, 400, "Bad Request",
                   fmt::format("Content-Length: {}: not a byte count", text.substr(0, 32)),
                   req.path);
    }
    res.set_header("Connection", "close");
    return Outcome::Handled;
  });
  // httplib answers a Range past the end of a handler's answer with an empty 416 in the handler's
  // content type. This runs after it applied the range (and set Content-Length): the 416 gets
  // problem details like every other error, with its headers made to fit.
  http_->set_post_routing_handler([](const httplib::Request& req, httplib::Response& res) {
    if (res.status != 416 || res.get_header_value("Content-Type") == "application/problem+json")
      return;
    const std::string range = res.get_header_value("Content-Range");  // "bytes F-L/TOTAL"
    const size_t slash = range.find('/');
    const std::string total = slash == std::string::npos ? "" : range.substr(slash + 1);
    for (const char* header :
         {"Content-Range", "Content-Length", "Content-Type", "Content-Disposition"})
      res.headers.erase(header);
    WriteProblem(res, 416, "Range Not Satisfiable",
                 total.empty() ? "the Range header asks for bytes past the answer's end"
                               : "the Range header asks for bytes past the answer's " + total,
                 req.path);
    res.set_header("Content-Length", std::to_string(res.body.size()));
    if (!total.empty()) res.set_header("Content-Range", "bytes */" + total);
  });
  http_->set_exception_handler(
      [](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
        std::string what = "unknown error";
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          what = e.what();
        } catch (...) {
        }
        spdlog::error("{} {}: {}", req.method, req.path, what);
        WriteProblem(res, 500, "Internal Server Error", what, req.path);
      });
  http_->Get("/health", Guarded([this](const httplib::Request&, httplib::Response& res) {
               const auto scene = scene_->CurrentOrNull();
               const nlohmann::json body = {
                   {"status", "ok"},
                   {"lift_run", scene ? nlohmann::json(scene->lift_run_id) : nlohmann::json()},
                   {"triangles", scene ? scene->triangles : 0},
                   {"bvh_builds", scene_->Builds()},
                   {"read_only_role", pool_->UsesReaderRole()}};
               res.set_content(body.dump(), "application/json");
             }));
  routes_.push_back(AddContextRoutes(*http_, *context_));
  routes_.push_back(AddOgcRoutes(*http_, *context_));
  if (options_.port == 0) {
    port_ = http_->bind_to_any_port(options_.host);
  } else {
    port_ = http_->bind_to_port(options_.host, options_.port) ? options_.port : -1;
  }
  if (port_ <= 0) {
    Fail("cannot listen on {}:{}: the address is not this machine's or the port is taken",
         options_.host, options_.port);
  }
}

Server::~Server() {
  Stop();
  RequestSlots::Current() = nullptr;
}

void Server::Run() {
  if (!http_->listen_after_bind()) Fail("the server on port {} stopped with an error", port_);
}

void Server::Stop() {
  if (http_) http_->stop();
}

}  // namespace geolift::serve
