// geolift serve under a storm of malformed requests, over loopback with httplib's client and raw
// sockets: camera bodies that are not JSON, truncated, nested 1000 deep, with numbers past double
// (1e400), NaN and Infinity literals, members of the wrong type or length, image sizes of zero,
// below zero, past --max-render-pixels (413) and past any image, rays that are not finite, bodies
// past --max-body-bytes (413) or chunked (411); garbage request lines, absurd headers,
// Content-Length lies, random bytes; and 40 slow clients that send a byte a second. Every answer is
// a proper HTTP response, 4xx with problem details (never a 5xx, never a crash), the good requests
// among them keep returning the right maps, a good client keeps getting answers in time while the
// slow ones hang, and the server is alive at the end.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "core/npy.h"
#include "tests/support/serve_test.h"

namespace geolift {
namespace {

using nlohmann::json;
using testing::ClientOf;
using testing::ExpectSameArray;
using testing::NpzOf;
using testing::PostCamera;
using testing::ReadFile;
using testing::ServeScene;

constexpr int64_t kMaxRenderPixels = 400000;  // 640 x 480 fits, 1000 x 480 does not
constexpr int64_t kMaxBodyBytes = 8192;

// One request body and what the server must answer: a status, or 0 for "200 with the maps or any
// 4xx" (random mutations of a good body may still be good).
struct BodyCase {
  std::string name;
  std::string body;
  int status = 400;
};

std::string WithMember(json camera, const std::string& key, const json& value) {
  camera[key] = value;
  return camera.dump();
}

// A camera file's text with `from` replaced by `to` (literals JSON cannot hold, such as NaN).
std::string Replaced(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

std::vector<BodyCase> MalformedBodies(const std::string& good) {
  const json camera = json::parse(good);
  const std::string compact = camera.dump();
  std::vector<BodyCase> out;
  // Every truncation of the body.
  for (size_t n = 0; n < compact.size(); ++n)
    out.push_back({"truncated to " + std::to_string(n), compact.substr(0, n)});
  for (const char* text : {"{",
                           "}",
                           "[",
                           "]",
                           "nul",
                           "tru",
                           "{\"width\":}",
                           "{\"a\" 1}",
                           "{'width': 640}",
                           "/* comment */ {}",
                           "{} {}",
                           "[1, 2,]",
                           "\"\\u12\"",
                           "{\"a\":\"\\ud800\"}",
                           "\xff\xfe{}",
                           "[]",
                           "5",
                           "\"camera\"",
                           "null",
                           "true",
                           "{}"})
    out.push_back({std::string("not a camera: ") + text, text});
  out.push_back({"after the object", compact + " garbage"});
  // Deep nesting: refused before it is parsed, even unclosed or far past any stack.
  out.push_back({"1000 arrays deep", std::string(1000, '[') + std::string(1000, ']')});
  std::string objects;
  for (int i = 0; i < 1000; ++i) objects += "{\"a\":";
  out.push_back({"1000 objects deep", objects + "1" + std::string(1000, '}')});
  out.push_back({"8000 unclosed", std::string(8000, '[')});
  out.push_back({"deep member", WithMember(camera, "extra", json::parse("[[[[[[[[[[1]]]]]]]]]]"))});
  // Numbers past double, and literals JSON does not have.
  for (const char* number : {"1e400", "-1e400", "NaN", "nan", "Infinity", "-Infinity", "0x10", "1e",
                             "--1", "+1", "01"}) {
    out.push_back({std::string("width ") + number, Replaced(compact, "640", number)});
    out.push_back({std::string("tvec ") + number, Replaced(compact, "-85030", number)});
  }
  // Members of the wrong type.
  for (const char* key : {"width", "height", "model", "params", "qvec", "tvec", "crs", "name"}) {
    for (const json& value : {json(640), json("640"), json(nullptr), json(true), json::array(),
                              json::object(), json::array({1, 2}), json("")}) {
      const std::string k = key;
      if ((k == "width" || k == "height") && value == json(640)) continue;  // that is a size
      if (k == "name" && value.is_string() && !value.get<std::string>().empty()) continue;
      out.push_back({std::string(key) + " = " + value.dump(), WithMember(camera, key, value)});
    }
    json without = camera;
    without.erase(key);
    if (std::string(key) != "crs" && std::string(key) != "name")  // those two have defaults
      out.push_back({std::string("no ") + key, without.dump()});
  }
  // Vectors of the wrong length, a quaternion that is not a rotation, parameters out of range.
  for (int n : {0, 1, 3, 5, 40}) {
    out.push_back(
        {"qvec of " + std::to_string(n), WithMember(camera, "qvec", std::vector<double>(n, 0.5))});
    if (n != 3)
      out.push_back({"tvec of " + std::to_string(n),
                     WithMember(camera, "tvec", std::vector<double>(n, 1.0))});
    out.push_back({"params of " + std::to_string(n),
                   WithMember(camera, "params", std::vector<double>(n, 300.0))});
  }
  out.push_back({"qvec not unit", WithMember(camera, "qvec", {2, 0, 0, 0})});
  out.push_back({"qvec zero", WithMember(camera, "qvec", {0, 0, 0, 0})});
  out.push_back({"model unknown", WithMember(camera, "model", "FISHEYE_9000")});
  out.push_back({"focal zero", WithMember(camera, "params", {0, 500, 320, 240})});
  out.push_back({"focal negative", WithMember(camera, "params", {-500, -500, 320, 240})});
  out.push_back({"crs of another model", WithMember(camera, "crs", "EPSG:4326")});
  out.push_back({"crs not a crs", WithMember(camera, "crs", "EPSG:-1; DROP TABLE features")});
  // Rays that are not finite: Embree asserts on them, so they must never reach it.
  out.push_back({"principal point 1e300", WithMember(camera, "params", {500, 500, 1e300, 1e300})});
  out.push_back({"focal 1e-300", WithMember(camera, "params", {1e-300, 1e-300, 320, 240})});
  out.push_back({"tvec 1e308", WithMember(camera, "tvec", {1e308, 1.5, -446950})});
  json radial = camera;
  radial["model"] = "SIMPLE_RADIAL";
  out.push_back({"diverging distortion", WithMember(radial, "params", {500, 320, 240, 1e300})});
  // Image sizes: not a size (400), or more pixels than the server renders (413).
  for (const auto& [w, h] : std::vector<std::pair<json, json>>{{0, 480},
                                                               {640, 0},
                                                               {-640, 480},
                                                               {640, -1},
                                                               {640.5, 480},
                                                               {70000, 1},
                                                               {1e9, 1e9},
                                                               {9223372036854775807LL, 1},
                                                               {65535, 65535}}) {
    json c = camera;
    c["width"] = w;
    c["height"] = h;
    out.push_back({"size " + w.dump() + " x " + h.dump(), c.dump()});
  }
  for (const auto& [w, h] :
       std::vector<std::pair<int, int>>{{1000, 480}, {633, 632}, {16384, 16384}, {4000, 3000}}) {
    json c = camera;
    c["width"] = w;
    c["height"] = h;
    out.push_back({"size " + std::to_string(w) + " x " + std::to_string(h), c.dump(), 413});
  }
  // Bodies past --max-body-bytes.
  out.push_back(
      {"one byte too many", compact + std::string(kMaxBodyBytes + 1 - compact.size(), ' '), 413});
  out.push_back({"a megabyte", WithMember(camera, "name", std::string(1 << 20, 'x')), 413});
  return out;
}

// Random bytes, and the good body with a few bytes changed, dropped or added.
std::vector<BodyCase> RandomBodies(const std::string& good, int count, std::mt19937& rng) {
  std::vector<BodyCase> out;
  std::uniform_int_distribution<int> byte(0, 255);
  for (int i = 0; i < count; ++i) {
    std::string bytes(std::uniform_int_distribution<size_t>(1, 2000)(rng), '\0');
    for (char& c : bytes) c = static_cast<char>(byte(rng));
    out.push_back({"random bytes " + std::to_string(i), bytes});
  }
  const std::string text = json::parse(good).dump();
  for (int i = 0; i < count; ++i) {
    std::string body = text;
    const int edits = std::uniform_int_distribution<int>(1, 3)(rng);
    for (int e = 0; e < edits && !body.empty(); ++e) {
      const size_t at = std::uniform_int_distribution<size_t>(0, body.size() - 1)(rng);
      switch (std::uniform_int_distribution<int>(0, 2)(rng)) {
        case 0:
          body[at] = static_cast<char>(byte(rng));
          break;
        case 1:
          body.erase(at, 1);
          break;
        default:
          body.insert(at, 1, "0123456789e-.,:[]{}\"\\ "[byte(rng) % 22]);
      }
    }
    out.push_back({"mutation " + std::to_string(i) + ": " + body, body, 0});
  }
  return out;
}

// Checks an answer to a POST /render: 200 with an npz of depth and labels, or a 4xx with problem
// details whose "status" is the status; `expected` as in BodyCase. Returns the status (-1: no
// answer).
int CheckRenderAnswer(const httplib::Result& r, const BodyCase& c) {
  const std::string what = c.name.substr(0, 200);
  if (!r) {
    ADD_FAILURE() << what << ": no answer (" << httplib::to_string(r.error()) << ")";
    return -1;
  }
  if (c.status != 0) {
    EXPECT_EQ(r->status, c.status) << what << ": " << r->body.substr(0, 300);
  } else {
    EXPECT_TRUE(r->status == 200 || (r->status >= 400 && r->status < 500))
        << what << ": " << r->status << " " << r->body.substr(0, 300);
  }
  if (r->status == 200) {
    const auto arrays = NpzOf(r->body);
    EXPECT_EQ(arrays.size(), 2u) << what;
  } else {
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json") << what;
    const json body = json::parse(r->body, nullptr, false);
    EXPECT_EQ(body.value("status", 0), r->status) << what << ": " << r->body.substr(0, 300);
    EXPECT_FALSE(body.value("detail", "").empty()) << what;
  }
  return r->status;
}

class ServeAbuse : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scene_ = new ServeScene({"--max-render-pixels", std::to_string(kMaxRenderPixels),
                             "--max-body-bytes", std::to_string(kMaxBodyBytes)});
    camera_ = new std::string(ReadFile(scene_->camera));
  }
  static void TearDownTestSuite() {
    delete camera_;
    delete scene_;
  }
  void TearDown() override {
    ASSERT_TRUE(scene_->server->Alive()) << scene_->server->Log();
    auto client = ClientOf(*scene_->server);
    EXPECT_EQ(testing::FetchJson(client, "/health")["status"], "ok");
  }
  // A good render through `client`: the reference depth and labels.
  static void ExpectGoodRender(httplib::Client& client) {
    const auto r = PostCamera(client, "/render?maps=depth,labels", *camera_);
    ASSERT_TRUE(r) << httplib::to_string(r.error());
    ASSERT_EQ(r->status, 200) << r->body.substr(0, 300);
    const auto arrays = NpzOf(r->body);
    ExpectSameArray(arrays.at("depth"), scene_->Reference("depth"));
    ExpectSameArray(arrays.at("labels"), scene_->Reference("labels"));
  }
  static ServeScene* scene_;
  static std::string* camera_;
};
ServeScene* ServeAbuse::scene_ = nullptr;
std::string* ServeAbuse::camera_ = nullptr;

TEST_F(ServeAbuse, MalformedCameraBodiesGetProblemDetails) {
  std::mt19937 rng(20261220);
  std::vector<BodyCase> cases = MalformedBodies(*camera_);
  for (BodyCase& c : RandomBodies(*camera_, 600, rng)) cases.push_back(std::move(c));
  auto client = ClientOf(*scene_->server);
  client.set_keep_alive(true);
  std::map<int, int> statuses;
  for (size_t i = 0; i < cases.size(); ++i) {
    ++statuses[CheckRenderAnswer(PostCamera(client, "/render?maps=depth,labels", cases[i].body),
                                 cases[i])];
    if (i % 50 == 0) ExpectGoodRender(client);
  }
  ExpectGoodRender(client);
  for (const auto& [status, n] : statuses) std::cout << "status " << status << ": " << n << "\n";
  EXPECT_GT(cases.size(), 1500u);
  EXPECT_EQ(statuses.count(-1), 0u);
  for (const auto& [status, n] : statuses) EXPECT_LT(status, 500) << n << " answers";
}

TEST_F(ServeAbuse, BadQueryValuesGetProblemDetails) {
  auto client = ClientOf(*scene_->server);
  client.set_keep_alive(true);
  const std::vector<std::pair<std::string, int>> gets = {
      {"/images?limit=-1", 400},
      {"/images?limit=99999999999999999999", 400},
      {"/images?offset=1e3", 400},
      {"/images/north/context/depth?f=bmp", 400},
      {"/images/north/context/DEPTH.npy", 404},
      {"/images/%00/features", 404},
      {"/images/" + std::string(5000, 'n') + "/context/depth.npy", 404},
      {"/images/north/context/depth.npy/../../../etc/passwd", 404},
      {"/surface?x=NaN&y=1", 400},
      {"/surface?x=1e400&y=1", 400},
      {"/surface?x=&y=", 400},
      {"/surface?x=85010&y=447010&crs=EPSG:0x10", 400},
      {"/surface?x=85010&y=447010&crs=EPSG:99999", 400},
      {"/surface?x=85010&y=447010&crs=EPSG:99999999999999", 400},
      {"/model.glb?bbox=1,2,3,4,5", 400},
      {"/model.glb?bbox=4,3,2,1", 400},
      {"/model.glb?bbox=nan,0,1,1", 400},
      {"/model.glb?bbox=,,,", 400},
      {"/model.city.json?label=" + std::string(3000, 'x'), 400},
      {"/nothing/here", 404},
  };
  for (const auto& [path, status] : gets) testing::ExpectProblem(client.Get(path), status, path);
  for (const auto& [query, status] : std::vector<std::pair<std::string, int>>{
           {"maps=", 400}, {"maps=,,,", 400}, {"maps=depth,heights", 400}, {"maps=%ff", 400}}) {
    testing::ExpectProblem(PostCamera(client, "/render?" + query, *camera_), status, query);
  }
  testing::ExpectProblem(client.Delete("/render"), 404, "DELETE /render");
  ExpectGoodRender(client);
}

// ---- raw sockets ------------------------------------------------------------------------------

class Socket {
 public:
  explicit Socket(int port) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = fd_ >= 0 && ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
  }
  ~Socket() {
    if (fd_ >= 0) ::close(fd_);
  }
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;
  bool connected() const { return connected_; }
  bool Send(const std::string& bytes) {
    size_t sent = 0;
    while (sent < bytes.size()) {
      const ssize_t n = ::send(fd_, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return false;
      sent += static_cast<size_t>(n);
    }
    return true;
  }
  // What arrives until `complete` says the bytes so far are whole and nothing more comes for
  // 100 ms, the server closes, or `timeout_s` passes.
  template <typename F>
  std::string Receive(double timeout_s, F&& complete) {
    std::string out;
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    char buffer[65536];
    for (;;) {
      auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (complete(out)) left = std::min(left, std::chrono::milliseconds(100));
      if (left.count() <= 0) break;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
      const ssize_t n = ::recv(fd_, buffer, sizeof buffer, 0);
      if (n <= 0) break;
      out.append(buffer, static_cast<size_t>(n));
    }
    return out;
  }

 private:
  int fd_;
  bool connected_ = false;
};

struct RawResponse {
  int status = 0;
  std::map<std::string, std::string> headers;  // names in lower case
  std::string body;
};

// The HTTP responses in `stream`, one after another; an error message when the bytes are not
// well-formed responses (a status line, headers, a body of Content-Length bytes).
std::vector<RawResponse> ParseResponses(const std::string& stream, std::string* error) {
  static const std::regex status_line(R"(HTTP/1\.[01] (\d{3}) [^\r\n]*)");
  std::vector<RawResponse> out;
  size_t at = 0;
  while (at < stream.size()) {
    const size_t head_end = stream.find("\r\n\r\n", at);
    if (head_end == std::string::npos) {
      *error = "a response without the end of its headers: " + stream.substr(at, 200);
      return out;
    }
    std::istringstream head(stream.substr(at, head_end - at));
    std::string line;
    std::getline(head, line);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::smatch m;
    if (!std::regex_match(line, m, status_line)) {
      *error = "not a status line: " + line.substr(0, 200);
      return out;
    }
    RawResponse r;
    r.status = std::stoi(m[1]);
    while (std::getline(head, line)) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      const size_t colon = line.find(':');
      if (colon == std::string::npos) {
        *error = "not a header: " + line.substr(0, 200);
        return out;
      }
      std::string name = line.substr(0, colon);
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      r.headers[name] = line.substr(line.find_first_not_of(' ', colon + 1));
    }
    at = head_end + 4;
    if (r.status == 100) continue;  // an interim answer has no body
    const size_t length =
        r.headers.count("content-length") ? std::stoul(r.headers["content-length"]) : 0;
    if (at + length > stream.size()) {
      *error = "a body shorter than its Content-Length";
      return out;
    }
    r.body = stream.substr(at, length);
    at += length;
    out.push_back(std::move(r));
  }
  return out;
}

// Whether `stream` holds whole responses and at least one final (not 100) one.
bool WholeResponses(const std::string& stream) {
  std::string error;
  return !stream.empty() && !ParseResponses(stream, &error).empty() && error.empty();
}

// One raw exchange: `bytes` sent on a new connection, and every response that comes back must be
// well-formed, a 4xx (or with `allow_ok` also a 2xx) with problem details; at least one must
// come. (The connection is not half-closed: httplib answers nothing to a client that shuts its
// side down after sending.) Returns the first status.
int ExpectRawAnswers(int port, const std::string& name, const std::string& bytes, bool allow_ok,
                     double timeout_s = 10) {
  Socket s(port);
  if (!s.connected()) {
    ADD_FAILURE() << name << ": cannot connect";
    return -1;
  }
  s.Send(bytes);  // the server may stop reading before all of it: that is its right
  std::string error;
  const auto responses = ParseResponses(s.Receive(timeout_s, WholeResponses), &error);
  EXPECT_TRUE(error.empty()) << name << ": " << error;
  if (responses.empty()) {
    ADD_FAILURE() << name << ": no answer";
    return -1;
  }
  for (const RawResponse& r : responses) {
    const bool ok = r.status >= 200 && r.status < 300;
    EXPECT_TRUE((r.status >= 400 && r.status < 500) || (allow_ok && ok))
        << name << ": " << r.status << " " << r.body.substr(0, 300);
    if (ok) continue;
    EXPECT_EQ(r.headers.count("content-type") ? r.headers.at("content-type") : "",
              "application/problem+json")
        << name;
    const json body = json::parse(r.body, nullptr, false);
    EXPECT_EQ(body.value("status", 0), r.status) << name << ": " << r.body.substr(0, 300);
  }
  return responses[0].status;
}

TEST_F(ServeAbuse, GarbageOnTheWireGetsHttpAnswers) {
  const int port = scene_->server->port();
  const std::string render_head = "POST /render HTTP/1.1\r\nHost: x\r\n";
  std::string many_headers = "GET /health HTTP/1.1\r\n";
  for (int i = 0; i < 5000; ++i) many_headers += "X-" + std::to_string(i) + ": y\r\n";
  const std::vector<std::tuple<std::string, std::string, int>> malformed = {
      {"garbage request line", "HELLO WORLD\r\n\r\n", 400},
      {"no version", "GET /health\r\n\r\n", 400},
      {"unknown version", "GET /health HTTP/9.9\r\n\r\n", 400},
      {"unknown method", "BREW /health HTTP/1.1\r\n\r\n", 400},
      {"bare line feeds", "GET /health HTTP/1.1\nHost: x\n\n", 400},
      {"NUL in the path", std::string("GET /im\0ages HTTP/1.1\r\n\r\n", 25), 400},
      {"request line of 100 kB", "GET /" + std::string(100000, 'a') + " HTTP/1.1\r\n\r\n", 414},
      {"header of 100 kB", "GET /health HTTP/1.1\r\nX: " + std::string(100000, 'a') + "\r\n\r\n",
       400},
      {"Content-Length short of the body", render_head + "Content-Length: 10\r\n\r\n{\"width\": 1}",
       400},
      {"Content-Length past the body", render_head + "Content-Length: 1000\r\n\r\n{}", 400},
      {"Content-Length negative", render_head + "Content-Length: -5\r\n\r\n{}", 400},
      {"Content-Length not a number", render_head + "Content-Length: abc\r\n\r\n{}", 400},
      {"Content-Length past 2^64",
       render_head + "Content-Length: 99999999999999999999999\r\n\r\n{}", 413},
      {"Content-Length past the limit",
       render_head + "Content-Length: " + std::to_string(kMaxBodyBytes + 1) + "\r\n\r\n", 413},
      {"chunked", render_head + "Transfer-Encoding: chunked\r\n\r\n2\r\n{}\r\n0\r\n\r\n", 411},
      {"chunked without end", render_head + "Transfer-Encoding: chunked\r\n\r\nfffffffffffff\r\n",
       411},
      {"gzip that is not", render_head + "Content-Encoding: gzip\r\nContent-Length: 5\r\n\r\nabcde",
       400},
      {"multipart without boundary",
       render_head + "Content-Type: multipart/form-data\r\nContent-Length: 4\r\n\r\n--x-", 400},
      {"Range past the end",
       "GET /images/north/context/depth.npy HTTP/1.1\r\nRange: bytes=99999999-\r\n\r\n", 416},
      {"Range of 2000 parts",
       "GET /images/north/context/depth.npy HTTP/1.1\r\nRange: bytes=" +
           [] {
             std::string r;
             for (int i = 0; i < 2000; ++i)
               r += (i ? "," : "") + std::to_string(i) + "-" + std::to_string(i);
             return r;
           }() +
           "\r\n\r\n",
       400},
      {"GET /render", "GET /render HTTP/1.1\r\n\r\n", 404},
  };
  for (const auto& [name, bytes, status] : malformed)
    EXPECT_EQ(ExpectRawAnswers(port, name, bytes, false), status) << name;
  // Odd but well-formed: answered, never with a 5xx.
  const std::vector<std::pair<std::string, std::string>> odd = {
      {"HTTP/1.0", "GET /health HTTP/1.0\r\n\r\n"},
      {"5000 headers", many_headers + "\r\n"},
      {"a header without a colon", "GET /health HTTP/1.1\r\nfoo\r\n\r\n"},
      {"markup in Host", "GET /images HTTP/1.1\r\nHost: \"><script>x</script>\r\n\r\n"},
      {"two Content-Lengths", render_head + "Content-Length: 2\r\nContent-Length: 9\r\n\r\n{}"},
      {"Expect: 100-continue", render_head + "Content-Length: 2\r\nExpect: 100-continue\r\n\r\n{}"},
      {"pipelined",
       "GET /health HTTP/1.1\r\n\r\nGET /images HTTP/1.1\r\n\r\nGET /x HTTP/1.1\r\n\r\n"},
  };
  for (const auto& [name, bytes] : odd) ExpectRawAnswers(port, name, bytes, true);
  // A forged Host never reaches the links.
  {
    Socket s(port);
    s.Send("GET /images HTTP/1.1\r\nHost: \"><script>x</script>\r\n\r\n");
    std::string error;
    const auto responses = ParseResponses(s.Receive(10, WholeResponses), &error);
    ASSERT_EQ(responses.size(), 1u) << error;
    EXPECT_EQ(responses[0].body.find("<script>"), std::string::npos) << responses[0].body;
  }
  // Random bytes ending in a blank line, 500 connections of them, 8 at a time.
  std::vector<std::thread> senders;
  for (int t = 0; t < 8; ++t) {
    senders.emplace_back([port, t] {
      std::mt19937 rng(7 + t);
      for (int i = 0; i < 500 / 8 + 1; ++i) {
        std::string bytes(std::uniform_int_distribution<size_t>(1, 4000)(rng), '\0');
        for (char& c : bytes)
          c = static_cast<char>(std::uniform_int_distribution<int>(0, 255)(rng));
        ExpectRawAnswers(port, "random bytes " + std::to_string(t) + "." + std::to_string(i),
                         bytes + "\r\n\r\n", false);
      }
    });
  }
  for (auto& s : senders) s.join();
  // A client that declares a body it never sends gets its 400 after the read timeout (5 s).
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(ExpectRawAnswers(port, "a body that never comes",
                             render_head + "Content-Length: 1000\r\n\r\n{", false, 15),
            400);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(12));
  auto client = ClientOf(*scene_->server);
  ExpectGoodRender(client);
}

TEST_F(ServeAbuse, SlowClientsDoNotHoldUpOthers) {
  // 40 clients each send a request a byte a second (they never finish while the test runs): more
  // than the 32 requests the server serves at once (--threads), which they must not take.
  const int kSlowClients = 40;
  const int port = scene_->server->port();
  std::atomic<bool> stop{false};
  std::atomic<int> slow_connected{0};
  std::vector<std::thread> slow;
  const std::string request =
      "POST /render HTTP/1.1\r\nHost: x\r\nContent-Length: 300\r\n\r\n" + std::string(300, ' ');
  for (int i = 0; i < kSlowClients; ++i) {
    slow.emplace_back([&] {
      Socket s(port);
      if (!s.connected()) return;
      ++slow_connected;
      for (size_t at = 0; at < request.size() && !stop; ++at) {
        if (!s.Send(request.substr(at, 1))) return;
        for (int k = 0; k < 10 && !stop; ++k)
          std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_EQ(slow_connected, kSlowClients);
  // Meanwhile a good client, a new connection for each request, for 10 s: every answer right and
  // within 2 s.
  auto worst = std::chrono::steady_clock::duration::zero();
  int answered = 0;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < until) {
    auto client = ClientOf(*scene_->server);
    const auto t0 = std::chrono::steady_clock::now();
    ExpectGoodRender(client);
    EXPECT_EQ(testing::FetchJson(client, "/health")["status"], "ok");
    worst = std::max(worst, std::chrono::steady_clock::now() - t0);
    ++answered;
  }
  stop = true;
  for (auto& t : slow) t.join();
  std::cout << answered << " good exchanges, the slowest "
            << std::chrono::duration<double>(worst).count() << " s\n";
  EXPECT_GT(answered, 20);
  EXPECT_LT(worst, std::chrono::seconds(2));
}

}  // namespace
}  // namespace geolift
