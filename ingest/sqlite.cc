#include "ingest/sqlite.h"

#include <sqlite3.h>

#include <set>

#include "core/error.h"

namespace geolift::ingest {

void SqliteDatabase::Closer::operator()(sqlite3* db) const { sqlite3_close_v2(db); }
void SqliteStatement::Finalizer::operator()(sqlite3_stmt* stmt) const { sqlite3_finalize(stmt); }

SqliteDatabase::SqliteDatabase(const std::filesystem::path& path, Mode mode)
    : path_(path.string()) {
  const int flags =
      mode == Mode::kRead ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path_.c_str(), &db, flags | SQLITE_OPEN_NOMUTEX, nullptr);
  db_.reset(db);  // a handle comes back even when the open fails, and must be closed
  if (rc != SQLITE_OK) {
    Fail("{}: cannot open as an SQLite database: {}", path_,
         db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  }
  // SQLite reads a file's header lazily: a file that is no database fails here, not at the first
  // query of some table.
  Exec("SELECT count(*) FROM sqlite_schema");
}

void SqliteDatabase::FailLast(std::string_view what) const {
  Fail("{}: {}: {}", path_, what, sqlite3_errmsg(db_.get()));
}

void SqliteDatabase::Exec(const std::string& sql) {
  char* message = nullptr;
  const int rc = sqlite3_exec(db_.get(), sql.c_str(), nullptr, nullptr, &message);
  if (rc != SQLITE_OK) {
    const std::string reason = message ? message : sqlite3_errstr(rc);
    sqlite3_free(message);
    Fail("{}: {}", path_, reason);
  }
}

SqliteStatement SqliteDatabase::Prepare(const std::string& sql, std::string what) {
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v2(db_.get(), sql.c_str(), static_cast<int>(sql.size()), &stmt, nullptr) !=
      SQLITE_OK) {
    FailLast(what);
  }
  return SqliteStatement(*this, stmt, std::move(what));
}

bool SqliteDatabase::HasColumns(const std::string& table,
                                std::initializer_list<std::string_view> columns) {
  SqliteStatement info =
      Prepare("SELECT name FROM pragma_table_info(?1)", "reading the columns of table " + table);
  info.BindText(1, table);
  std::set<std::string, std::less<>> found;
  while (info.Step()) found.insert(info.Text(0));
  for (std::string_view c : columns) {
    if (!found.count(c)) return false;
  }
  return true;
}

SqliteStatement::SqliteStatement(const SqliteDatabase& db, sqlite3_stmt* stmt, std::string what)
    : db_(&db), stmt_(stmt), what_(std::move(what)) {}

void SqliteStatement::Check(int rc) const {
  if (rc != SQLITE_OK) db_->FailLast(what_);
}

bool SqliteStatement::Step() {
  const int rc = sqlite3_step(stmt_.get());
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  db_->FailLast(what_);
}

void SqliteStatement::Reset() {
  sqlite3_reset(stmt_.get());
  sqlite3_clear_bindings(stmt_.get());
}

void SqliteStatement::BindInt64(int index, int64_t value) {
  Check(sqlite3_bind_int64(stmt_.get(), index, value));
}

void SqliteStatement::BindText(int index, std::string_view value) {
  Check(sqlite3_bind_text(stmt_.get(), index, value.data(), static_cast<int>(value.size()),
                          SQLITE_TRANSIENT));
}

void SqliteStatement::BindBlob(int index, const void* data, size_t size) {
  Check(sqlite3_bind_blob64(stmt_.get(), index, data, size, SQLITE_TRANSIENT));
}

int64_t SqliteStatement::Int64(int col) const { return sqlite3_column_int64(stmt_.get(), col); }

bool SqliteStatement::IsNull(int col) const {
  return sqlite3_column_type(stmt_.get(), col) == SQLITE_NULL;
}

std::string SqliteStatement::Text(int col) const {
  const unsigned char* text = sqlite3_column_text(stmt_.get(), col);
  return text ? std::string(reinterpret_cast<const char*>(text),
                            static_cast<size_t>(sqlite3_column_bytes(stmt_.get(), col)))
              : std::string();
}

std::string_view SqliteStatement::Blob(int col) const {
  const void* data = sqlite3_column_blob(stmt_.get(), col);
  const int size = sqlite3_column_bytes(stmt_.get(), col);
  return data ? std::string_view(static_cast<const char*>(data), static_cast<size_t>(size))
              : std::string_view();
}

}  // namespace geolift::ingest
