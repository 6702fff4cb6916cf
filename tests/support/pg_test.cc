#include "tests/support/pg_test.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <random>

#include "core/error.h"
#include "core/hash.h"
#include "sql/embedded.h"
#include "sql/migrate.h"

namespace fs = std::filesystem;

namespace geolift::testing {

TempDir::TempDir() {
  std::random_device rd;
  const fs::path base = fs::temp_directory_path();
  for (int attempt = 0; attempt < 100; ++attempt) {
    const fs::path candidate = base / fmt::format("geolift-test-{}-{:08x}", getpid(), rd());
    if (fs::create_directory(candidate)) {
      path_ = candidate;
      return;
    }
  }
  throw std::runtime_error("cannot create a temporary directory");
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

fs::path SourceDir() { return GEOLIFT_SOURCE_DIR; }
fs::path BinaryDir() { return GEOLIFT_BINARY_DIR; }
fs::path GeoliftBinary() { return BinaryDir() / "bin" / "geolift"; }

fs::path TestClusterHome() {
  if (const char* env = std::getenv("GEOLIFT_TEST_HOME"); env && *env) return env;
  return BinaryDir() / "test-pg";
}

namespace {

std::string WithDatabase(const std::string& url, const std::string& db) {
  // The embedded URL is postgresql://geolift@/geolift?host=...: swap the database name.
  const std::string marker = "@/geolift?";
  const size_t at = url.find(marker);
  if (at == std::string::npos) throw std::runtime_error("unexpected test server URL " + url);
  return url.substr(0, at) + "@/" + db + "?" + url.substr(at + marker.size());
}

// The template database: the schema of this build applied once, then copied per test.
std::string TemplateName() {
  std::string all;
  for (const auto& m : sql::Migrations()) all += m.sql;
  return "geolift_tmpl_" + ContentHashOfBytes(all).substr(0, 12);
}

void EnsureTemplate(const std::string& server_url) {
  sql::Connection admin = sql::Connection::Open(server_url);
  const std::string tmpl = TemplateName();
  admin.Exec("SELECT pg_advisory_lock(4242)");
  sql::Result exists = admin.Query("SELECT 1 FROM pg_database WHERE datname = $1", tmpl);
  if (exists.Rows() == 0) {
    admin.Exec("CREATE DATABASE " + admin.QuoteIdentifier(tmpl + "_build"));
    {
      sql::Connection t = sql::Connection::Open(WithDatabase(server_url, tmpl + "_build"));
      sql::Migrate(t);
    }
    admin.Exec("ALTER DATABASE " + admin.QuoteIdentifier(tmpl + "_build") + " RENAME TO " +
               admin.QuoteIdentifier(tmpl));
    admin.Exec("ALTER DATABASE " + admin.QuoteIdentifier(tmpl) +
               " SET search_path = geolift, public");
  }
  admin.Exec("SELECT pg_advisory_unlock(4242)");
}

void RunOk(const TestDatabase& db, const std::vector<std::string>& args) {
  const CliResult r = RunGeolift(db, args);
  EXPECT_EQ(r.exit_code, 0) << fmt::format("geolift {}\n{}", fmt::join(args, " "), r.err);
}

nlohmann::json Json(const CliResult& r) {
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out);
}

}  // namespace

std::string SharedServerUrl() {
  static const std::string url = [] {
    sql::EmbeddedCluster cluster(TestClusterHome());
    return cluster.EnsureRunning();
  }();
  return url;
}

TestDatabase::TestDatabase() {
  static std::atomic<int> counter{0};
  const std::string server = SharedServerUrl();
  EnsureTemplate(server);
  std::random_device rd;
  name_ = fmt::format("t_{}_{}_{:06x}", getpid(), counter++, rd() & 0xffffff);
  sql::Connection admin = sql::Connection::Open(server);
  admin.Exec("CREATE DATABASE " + admin.QuoteIdentifier(name_) + " TEMPLATE " +
             admin.QuoteIdentifier(TemplateName()));
  url_ = WithDatabase(server, name_);
}

TestDatabase::~TestDatabase() {
  try {
    sql::Connection admin = sql::Connection::Open(SharedServerUrl());
    admin.Exec("DROP DATABASE IF EXISTS " + admin.QuoteIdentifier(name_) + " WITH (FORCE)");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "could not drop test database %s: %s\n", name_.c_str(), e.what());
  }
}

sql::Connection TestDatabase::Connect() const { return sql::Connection::Open(url_); }

std::string TestDatabase::Scalar(const std::string& query) const {
  sql::Connection c = Connect();
  sql::Result r = c.Exec(query);
  if (r.Rows() == 0) return "";
  return std::string(r.Text(0, 0));
}

int64_t TestDatabase::Count(const std::string& table_or_query) const {
  const bool is_query = table_or_query.find(' ') != std::string::npos;
  const std::string sql = is_query ? "SELECT count(*) FROM (" + table_or_query + ") q"
                                   : "SELECT count(*) FROM " + table_or_query;
  return std::stoll(Scalar(sql));
}

std::string TestDatabase::Fingerprint() const {
  sql::Connection c = Connect();
  sql::Result tables = c.Exec(
      "SELECT c.relname FROM pg_class c JOIN pg_namespace n ON n.oid = c.relnamespace "
      "WHERE n.nspname = 'geolift' AND c.relkind IN ('r', 'p') ORDER BY c.relname");
  std::string out;
  for (int i = 0; i < tables.Rows(); ++i) {
    const std::string table = std::string(tables.Text(i, 0));
    if (table == "schema_version") continue;
    const std::string q = c.QuoteIdentifier(table);
    sql::Result digest = c.Exec(
        "SELECT count(*), coalesce(md5(string_agg(t::text, '|' ORDER BY t::text)), '') "
        "FROM geolift." +
        q + " t");
    out +=
        table + ":" + std::string(digest.Text(0, 0)) + ":" + std::string(digest.Text(0, 1)) + "\n";
  }
  return out;
}

CliResult RunGeolift(const TestDatabase& db, const std::vector<std::string>& args,
                     const std::vector<std::string>& extra_env, int timeout_s) {
  std::vector<std::string> argv = {GeoliftBinary().string()};
  argv.insert(argv.end(), args.begin(), args.end());
  RunOptions options;
  options.env = {"GEOLIFT_DB=" + db.url()};
  options.env.insert(options.env.end(), extra_env.begin(), extra_env.end());
  options.split_stderr = true;
  options.timeout_s = timeout_s;
  RunResult r = RunProcess(argv, options);
  return {r.exit_code, r.output, r.error_output};
}

void RunOk(const TestDatabase& db, const std::vector<std::string>& args) {
  const CliResult r = RunGeolift(db, args);
  EXPECT_EQ(r.exit_code, 0) << fmt::format("geolift {}\n{}", fmt::join(args, " "), r.err);
}

nlohmann::json Json(const CliResult& r) {
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out);
}

}  // namespace geolift::testing
