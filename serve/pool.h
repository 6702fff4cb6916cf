// The server's database connections: at most `size`, opened when first needed, each read-only (in
// the role geolift_reader where the database has it, and always in read-only transactions). A
// request leases one for its duration; a connection that broke is dropped and replaced by the
// next lease, so a database that went away and came back is used again without a restart.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "sql/connection.h"

namespace geolift::serve {

class ConnectionPool {
 public:
  ConnectionPool(std::string url, int size, std::chrono::milliseconds statement_timeout);
  ~ConnectionPool();
  ConnectionPool(const ConnectionPool&) = delete;
  ConnectionPool& operator=(const ConnectionPool&) = delete;

  class Lease {
   public:
    Lease(ConnectionPool& pool, std::unique_ptr<sql::Connection> conn)
        : pool_(&pool), conn_(std::move(conn)) {}
    ~Lease();
    Lease(Lease&& other) noexcept : pool_(other.pool_), conn_(std::move(other.conn_)) {}
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    sql::Connection& operator*() const { return *conn_; }
    sql::Connection* operator->() const { return conn_.get(); }

   private:
    ConnectionPool* pool_;
    std::unique_ptr<sql::Connection> conn_;
  };

  // A connection, waiting up to `wait` for one to be free. Throws HttpError 503 when the database
  // cannot be reached or every connection stays busy.
  Lease Acquire(std::chrono::milliseconds wait = std::chrono::milliseconds(5000));

  // Whether the session of every connection runs as geolift_reader (false: read-only
  // transactions only, because the database has no such role).
  bool UsesReaderRole() const { return uses_reader_role_; }
  int Size() const { return size_; }

 private:
  std::unique_ptr<sql::Connection> OpenOne();
  void Return(std::unique_ptr<sql::Connection> conn);

  std::string url_;
  int size_;
  std::chrono::milliseconds statement_timeout_;
  std::mutex mutex_;
  std::condition_variable freed_;
  std::vector<std::unique_ptr<sql::Connection>> idle_;
  int open_ = 0;  // leased + idle
  std::atomic<bool> uses_reader_role_{false};
};

}  // namespace geolift::serve
