// SQLite (Debian's libsqlite3) behind RAII: a database handle and prepared statements. Every error
// names the file and says what was being done; SQLite's own reason follows.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

struct sqlite3;
struct sqlite3_stmt;

namespace geolift::ingest {

class SqliteStatement;

class SqliteDatabase {
 public:
  // Opens an existing file read-only (kRead), or opens or creates it for writing (kCreate: tests
  // that build a COLMAP database).
  enum class Mode { kRead, kCreate };
  SqliteDatabase(const std::filesystem::path& path, Mode mode);

  // Runs statements without results (DDL, BEGIN, COMMIT).
  void Exec(const std::string& sql);
  // `what` says what the statement is for, in errors ("reading table images").
  SqliteStatement Prepare(const std::string& sql, std::string what);
  // Whether `table` exists with every one of `columns`.
  bool HasColumns(const std::string& table, std::initializer_list<std::string_view> columns);

  const std::string& path() const { return path_; }
  sqlite3* raw() const { return db_.get(); }
  // "FILE: WHAT: SQLite's message" for the last error.
  [[noreturn]] void FailLast(std::string_view what) const;

 private:
  struct Closer {
    void operator()(sqlite3* db) const;
  };
  std::string path_;
  std::unique_ptr<sqlite3, Closer> db_;
};

class SqliteStatement {
 public:
  // Steps to the next row: true while there is one; throws on error.
  bool Step();
  void Reset();
  void BindInt64(int index, int64_t value);
  void BindText(int index, std::string_view value);
  void BindBlob(int index, const void* data, size_t size);
  int64_t Int64(int col) const;
  bool IsNull(int col) const;
  std::string Text(int col) const;
  // The column's bytes, valid until the next Step/Reset.
  std::string_view Blob(int col) const;

 private:
  friend class SqliteDatabase;
  SqliteStatement(const SqliteDatabase& db, sqlite3_stmt* stmt, std::string what);
  struct Finalizer {
    void operator()(sqlite3_stmt* stmt) const;
  };
  void Check(int rc) const;
  const SqliteDatabase* db_;
  std::unique_ptr<sqlite3_stmt, Finalizer> stmt_;
  std::string what_;
};

}  // namespace geolift::ingest
