// --db to a server of one's own (issue 13, item 9): a listener that never answers fails within the
// connect timeout, with a message that says so; the server's maintenance and template databases
// are refused, and nothing is installed in them.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "core/process.h"
#include "sql/connection.h"
#include "tests/support/pg_test.h"

namespace geolift {
namespace {

using testing::CliResult;
using testing::RunGeolift;
using testing::TestDatabase;

// A TCP listener on 127.0.0.1 that accepts connections and never says a word.
class SilentListener {
 public:
  SilentListener() {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
    listen(fd_, 8);
    socklen_t len = sizeof(addr);
    getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len);
    port_ = ntohs(addr.sin_port);
    acceptor_ = std::thread([this] {
      while (true) {
        const int client = accept(fd_, nullptr, nullptr);
        if (client < 0) return;
        clients_.push_back(client);  // held open, never written to
      }
    });
  }
  ~SilentListener() {
    shutdown(fd_, SHUT_RDWR);
    close(fd_);
    acceptor_.join();
    for (int c : clients_) close(c);
  }
  int port() const { return port_; }

 private:
  int fd_ = -1;
  int port_ = 0;
  std::thread acceptor_;
  std::vector<int> clients_;
};

TEST(ExternalDb, SilentServerFailsWithinTheConnectTimeout) {
  SilentListener listener;
  TestDatabase unused;  // RunGeolift needs one; --db overrides it
  const std::string url =
      "postgresql://geolift@127.0.0.1:" + std::to_string(listener.port()) + "/geolift";
  const auto start = std::chrono::steady_clock::now();
  const CliResult r = RunGeolift(unused, {"--db", url, "info"}, {"PGCONNECT_TIMEOUT="}, 60);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_LT(seconds, 20.0) << "the default connect timeout is 10 s";
  EXPECT_GE(seconds, 9.0);
  EXPECT_NE(r.err.find("did not answer within 10 s"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("127.0.0.1:" + std::to_string(listener.port())), std::string::npos) << r.err;

  // A connect_timeout in the URL wins.
  const auto again = std::chrono::steady_clock::now();
  const CliResult shorter =
      RunGeolift(unused, {"--db", url + "?connect_timeout=2", "info"}, {"PGCONNECT_TIMEOUT="}, 60);
  EXPECT_EQ(shorter.exit_code, 1);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - again).count(), 8.0);
  EXPECT_NE(shorter.err.find("within 2 s"), std::string::npos) << shorter.err;
}

// The test database's URL with another database name.
std::string WithDatabase(const std::string& url, const std::string& from, const std::string& to) {
  const size_t at = url.find("/" + from + "?");
  EXPECT_NE(at, std::string::npos) << url;
  return url.substr(0, at) + "/" + to + url.substr(at + from.size() + 1);
}

TEST(ExternalDb, MaintenanceDatabasesAreRefused) {
  TestDatabase db;
  const std::string postgres = WithDatabase(db.url(), db.name(), "postgres");
  for (const std::string& url :
       {postgres, WithDatabase(db.url(), db.name(), "template1"), db.url() + "&dbname=postgres"}) {
    SCOPED_TRACE(url);
    const CliResult r = RunGeolift(db, {"--db", url, "init", "--crs", "EPSG:28992"});
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find("geolift will not install its schema there"), std::string::npos) << r.err;
  }
  for (const char* name : {"postgres", "template1"}) {
    sql::Connection conn = sql::Connection::Open(WithDatabase(db.url(), db.name(), name));
    EXPECT_TRUE(conn.Exec("SELECT to_regnamespace('geolift') IS NULL").Bool(0, 0))
        << "the schema went into " << name;
  }
  // The project's own database is used as before.
  EXPECT_EQ(RunGeolift(db, {"--db", db.url(), "init", "--crs", "EPSG:28992"}).exit_code, 0);
}

}  // namespace
}  // namespace geolift
