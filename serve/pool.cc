#include "serve/pool.h"

#include <libpq-fe.h>
#include <spdlog/spdlog.h>

#include "serve/http_error.h"

namespace geolift::serve {

ConnectionPool::ConnectionPool(std::string url, int size,
                               std::chrono::milliseconds statement_timeout)
    : url_(std::move(url)), size_(size), statement_timeout_(statement_timeout) {
  if (size_ < 1) Fail("a connection pool needs at least one connection, not {}", size_);
  // The first connection is opened now, so that a server that cannot reach its database says so
  // when it starts rather than on the first request.
  Return(OpenOne());
  ++open_;
}

ConnectionPool::~ConnectionPool() = default;

std::unique_ptr<sql::Connection> ConnectionPool::OpenOne() {
  auto conn = std::make_unique<sql::Connection>(sql::Connection::Open(url_));
  const bool reader =
      conn->Exec(
              "SELECT EXISTS (SELECT 1 FROM pg_roles WHERE rolname = 'geolift_reader') AND "
              "pg_has_role(current_user, 'geolift_reader', 'MEMBER')")
          .Bool(0, 0);
  if (reader) conn->Exec("SET ROLE geolift_reader");
  uses_reader_role_ = reader;
  conn->Exec("SET default_transaction_read_only = on");
  conn->Query("SELECT set_config('statement_timeout', $1, false)",
              std::to_string(statement_timeout_.count()));
  return conn;
}

void ConnectionPool::Return(std::unique_ptr<sql::Connection> conn) {
  std::lock_guard lock(mutex_);
  if (PQstatus(conn->raw()) != CONNECTION_OK || PQtransactionStatus(conn->raw()) != PQTRANS_IDLE) {
    --open_;  // broken, or left inside a transaction: drop it; the next lease opens a new one
  } else {
    idle_.push_back(std::move(conn));
  }
  freed_.notify_one();
}

ConnectionPool::Lease::~Lease() {
  if (conn_) pool_->Return(std::move(conn_));
}

ConnectionPool::Lease ConnectionPool::Acquire(std::chrono::milliseconds wait) {
  std::unique_lock lock(mutex_);
  const bool ready = freed_.wait_for(lock, wait, [&] { return !idle_.empty() || open_ < size_; });
  if (!ready) {
    FailUnavailable("all {} database connections stayed busy for {} ms; try again", size_,
                    wait.count());
  }
  if (!idle_.empty()) {
    auto conn = std::move(idle_.back());
    idle_.pop_back();
    return Lease(*this, std::move(conn));
  }
  ++open_;
  lock.unlock();
  try {
    return Lease(*this, OpenOne());
  } catch (const Error& e) {
    {
      std::lock_guard relock(mutex_);
      --open_;
    }
    freed_.notify_one();
    spdlog::warn("cannot reach the database: {}", e.what());
    FailUnavailable("the database cannot be reached: {}", e.what());
  }
}

}  // namespace geolift::serve
