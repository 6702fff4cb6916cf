// Helpers for the tests of geolift serve over loopback: httplib clients and the checks of their
// answers (problem details, npy and npz bodies), and the query scene served by a child server.
// Include it last: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers.
#pragma once

#include <gtest/gtest.h>
#include <httplib.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "core/npy.h"
#include "tests/support/pg_test.h"
#include "tests/support/query_scene.h"
#include "tests/support/serve_process.h"

namespace geolift::testing {

inline std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

inline httplib::Client ClientOf(const ServeProcess& server) {
  httplib::Client client("127.0.0.1", server.port());
  client.set_read_timeout(std::chrono::seconds(60));
  client.set_tcp_nodelay(true);  // the request head and body in one round trip
  return client;
}

// The body of a GET that must answer 200 (the test fails with the status and body otherwise).
inline std::string Fetch(httplib::Client& client, const std::string& path) {
  const auto r = client.Get(path.c_str());
  if (!r) {
    ADD_FAILURE() << "GET " << path << ": " << httplib::to_string(r.error());
    return "";
  }
  EXPECT_EQ(r->status, 200) << "GET " << path << ": " << r->body.substr(0, 500);
  return r->body;
}

inline nlohmann::json FetchJson(httplib::Client& client, const std::string& path) {
  return nlohmann::json::parse(Fetch(client, path));
}

inline httplib::Result PostCamera(httplib::Client& client, const std::string& path,
                                  const std::string& body) {
  return client.Post(path.c_str(), body, "application/json");
}

// A problem-details answer (RFC 7807) with this status.
inline void ExpectProblem(const httplib::Result& r, int status, const std::string& what) {
  ASSERT_TRUE(r) << what << ": " << httplib::to_string(r.error());
  EXPECT_EQ(r->status, status) << what << ": " << r->body.substr(0, 300);
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json") << what;
  const nlohmann::json body = nlohmann::json::parse(r->body, nullptr, false);
  EXPECT_EQ(body.value("status", 0), status) << what << ": " << r->body.substr(0, 300);
}

inline NpyArray ArrayOf(const std::string& bytes, const std::string& where) {
  return ParseNpy(std::span(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()), where);
}

// Equal dtype, shape and every element's bytes (NaN where the reference has NaN).
inline void ExpectSameArray(const NpyArray& got, const NpyArray& want) {
  EXPECT_EQ(NpyDtypeName(got.dtype), NpyDtypeName(want.dtype)) << got.source;
  EXPECT_EQ(NpyShapeText(got.shape), NpyShapeText(want.shape)) << got.source;
  if (got.bytes == want.bytes) return;
  const size_t item = NpyItemSize(want.dtype);
  for (size_t i = 0; i < std::min(got.bytes.size(), want.bytes.size()); i += item) {
    if (std::memcmp(&got.bytes[i], &want.bytes[i], item) != 0) {
      ADD_FAILURE() << got.source << ": element " << i / item << " differs from " << want.source;
      return;
    }
  }
  ADD_FAILURE() << got.source << ": " << got.bytes.size() << " bytes, " << want.source << " "
                << want.bytes.size();
}

// The members of an npz response, read back by core/npy.
inline std::map<std::string, NpyArray> NpzOf(const std::string& body) {
  TempDir dir;
  std::ofstream(dir / "maps.npz", std::ios::binary) << body;
  return ReadNpz(dir / "maps.npz");
}

// The scene in a database of its own, the maps `geolift render` writes for its camera in
// DIR/reference, and a server on it.
struct ServeScene {
  TempDir dir;
  TestDatabase db;
  std::filesystem::path camera = dir / "north.json";
  std::filesystem::path reference = dir / "reference";

  explicit ServeScene(const std::vector<std::string>& serve_args = {"--poll", "0.2"}) {
    for (const auto& command : WriteQueryScene(dir.path())) RunOk(db, command);
    Render(reference);
    server = std::make_unique<ServeProcess>(db.url(), serve_args);
  }
  void Render(const std::filesystem::path& out) const {
    RunOk(db, {"render", camera.string(), "--out", out.string()});
  }
  NpyArray Reference(const std::string& map) const { return ReadNpy(reference / (map + ".npy")); }
  int64_t FeatureId(const std::string& source_id) const {
    return std::stoll(
        db.Scalar("SELECT id FROM geolift.features WHERE source_id = '" + source_id + "'"));
  }
  std::unique_ptr<ServeProcess> server;
};

}  // namespace geolift::testing
