#include "sql/connection.h"

#include <fmt/format.h>
#include <libpq-fe.h>

#include <bit>
#include <charconv>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>
#include <utility>

#include "core/error.h"
#include "sql/prepared.h"

namespace geolift::sql {

Param ToParam(std::nullopt_t) { return std::nullopt; }
Param ToParam(const std::string& v) { return v; }
Param ToParam(std::string_view v) { return std::string(v); }
Param ToParam(const char* v) { return v ? Param(std::string(v)) : Param(); }
Param ToParam(bool v) { return std::string(v ? "true" : "false"); }
Param ToParam(double v) {
  if (!std::isfinite(v)) Fail("refusing to store a non-finite number ({})", v);
  return fmt::format("{}", v);
}

Param ToParam(const std::vector<double>& v) {
  std::string out = "{";
  for (size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) Fail("refusing to store a non-finite number ({})", v[i]);
    out += fmt::format("{}{}", i ? "," : "", v[i]);
  }
  return out + "}";
}

// ---------------------------------------------------------------------------------------------------
Result::Result(pg_result* result) : result_(result) {}
Result::~Result() {
  if (result_) PQclear(result_);
}
Result::Result(Result&& other) noexcept : result_(std::exchange(other.result_, nullptr)) {}
Result& Result::operator=(Result&& other) noexcept {
  if (this != &other) {
    if (result_) PQclear(result_);
    result_ = std::exchange(other.result_, nullptr);
  }
  return *this;
}
int Result::Rows() const { return result_ ? PQntuples(result_) : 0; }
int Result::Columns() const { return result_ ? PQnfields(result_) : 0; }
std::string_view Result::ColumnName(int col) const {
  const char* name = result_ ? PQfname(result_, col) : nullptr;
  return name ? std::string_view(name) : std::string_view();
}
bool Result::IsNull(int row, int col) const { return PQgetisnull(result_, row, col) == 1; }
std::string_view Result::Text(int row, int col) const {
  return std::string_view(PQgetvalue(result_, row, col), PQgetlength(result_, row, col));
}
std::optional<std::string> Result::OptText(int row, int col) const {
  if (IsNull(row, col)) return std::nullopt;
  return std::string(Text(row, col));
}
int64_t Result::Int(int row, int col) const {
  const std::string_view text = Text(row, col);
  int64_t value = 0;
  auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || ptr != text.data() + text.size()) {
    Fail("database returned '{}' where an integer was expected (column {})", text,
         PQfname(result_, col));
  }
  return value;
}
std::optional<int64_t> Result::OptInt(int row, int col) const {
  if (IsNull(row, col)) return std::nullopt;
  return Int(row, col);
}
double Result::Double(int row, int col) const {
  const std::string text(Text(row, col));
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (end == text.c_str()) {
    Fail("database returned '{}' where a number was expected (column {})", text,
         PQfname(result_, col));
  }
  return value;
}
std::optional<double> Result::OptDouble(int row, int col) const {
  if (IsNull(row, col)) return std::nullopt;
  return Double(row, col);
}
bool Result::Bool(int row, int col) const { return Text(row, col) == "t"; }
std::vector<double> Result::DoubleArray(int row, int col) const {
  std::vector<double> out;
  if (IsNull(row, col)) return out;
  std::string token;
  for (char c : Text(row, col)) {
    if (c == '{' || c == '}' || c == ',') {
      if (!token.empty()) out.push_back(std::strtod(token.c_str(), nullptr));
      token.clear();
    } else {
      token.push_back(c);
    }
  }
  return out;
}
int64_t Result::Affected() const {
  const char* n = PQcmdTuples(result_);
  return (n && *n) ? std::strtoll(n, nullptr, 10) : 0;
}

// ---------------------------------------------------------------------------------------------------
namespace {

std::string ConnError(pg_conn* conn) {
  std::string message = conn ? PQerrorMessage(conn) : "out of memory";
  while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
  return message;
}

// Server errors carry a primary message, often a detail and a context line; keep them all.
std::string ResultError(pg_result* result, pg_conn* conn) {
  if (!result) return ConnError(conn);
  std::string message;
  auto add = [&](int field, const char* prefix) {
    if (const char* text = PQresultErrorField(result, field)) {
      if (!message.empty()) message += "; ";
      message += prefix;
      message += text;
    }
  };
  add(PG_DIAG_MESSAGE_PRIMARY, "");
  add(PG_DIAG_MESSAGE_DETAIL, "");
  add(PG_DIAG_CONTEXT, "");
  if (message.empty()) message = ConnError(conn);
  return message;
}

Result Check(pg_result* raw, pg_conn* conn, std::string_view what) {
  Result result(raw);
  const ExecStatusType status = raw ? PQresultStatus(raw) : PGRES_FATAL_ERROR;
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK && status != PGRES_COPY_IN &&
      status != PGRES_COPY_OUT) {
    std::string head(what.substr(0, 80));
    for (char& c : head) {
      if (c == '\n') c = ' ';
    }
    Fail("database: {} (in: {}...)", ResultError(raw, conn), head);
  }
  return result;
}

void IgnoreNotice(void*, const PGresult*) {}

// libpq waits for ever on a server that accepts and never answers unless told otherwise.
constexpr int kDefaultConnectTimeoutS = 10;

// Connects with connect_timeout = kDefaultConnectTimeoutS unless the conninfo or
// PGCONNECT_TIMEOUT gives one (keywords later in the list win: the conninfo comes last).
pg_conn* ConnectWithTimeout(const std::string& conninfo) {
  const char* env = std::getenv("PGCONNECT_TIMEOUT");
  const std::string timeout = std::to_string(kDefaultConnectTimeoutS);
  std::vector<const char*> keys, values;
  if (!env || !*env) {
    keys.push_back("connect_timeout");
    values.push_back(timeout.c_str());
  }
  keys.push_back("dbname");
  values.push_back(conninfo.c_str());
  keys.push_back(nullptr);
  values.push_back(nullptr);
  return PQconnectdbParams(keys.data(), values.data(), /*expand_dbname=*/1);
}

std::string ConnOption(pg_conn* conn, std::string_view keyword) {
  std::string value;
  PQconninfoOption* options = PQconninfo(conn);
  for (PQconninfoOption* o = options; o && o->keyword; ++o) {
    if (keyword == o->keyword && o->val) value = o->val;
  }
  PQconninfoFree(options);
  return value;
}

std::string TimeoutReason(pg_conn* conn) {
  const char* host = PQhost(conn);
  const char* port = PQport(conn);
  return fmt::format(
      "the server at {}:{} did not answer within {} s (connect_timeout; give connect_timeout=N "
      "seconds in the URL, or PGCONNECT_TIMEOUT, to wait longer)",
      host ? host : "?", port ? port : "?", ConnOption(conn, "connect_timeout"));
}

}  // namespace

Connection Connection::Open(const std::string& conninfo) {
  pg_conn* conn = ConnectWithTimeout(conninfo);
  if (!conn || PQstatus(conn) != CONNECTION_OK) {
    std::string reason = ConnError(conn);
    if (conn && reason.find("timeout expired") != std::string::npos) reason = TimeoutReason(conn);
    if (conn) PQfinish(conn);
    Fail("cannot connect to the database: {}", reason);
  }
  PQsetNoticeReceiver(conn, IgnoreNotice, nullptr);
  Connection c(conn);
  c.Exec(
      "SET client_encoding = 'UTF8'; SET search_path = geolift, public; SET client_min_messages = "
      "warning");
  return c;
}

Connection::~Connection() {
  if (conn_) PQfinish(conn_);
}
Connection::Connection(Connection&& other) noexcept : conn_(std::exchange(other.conn_, nullptr)) {}
Connection& Connection::operator=(Connection&& other) noexcept {
  if (this != &other) {
    if (conn_) PQfinish(conn_);
    conn_ = std::exchange(other.conn_, nullptr);
  }
  return *this;
}

Result Connection::Exec(const std::string& sql) {
  return Check(PQexec(conn_, sql.c_str()), conn_, sql);
}

Result Connection::ExecParams(const std::string& sql, const std::vector<Param>& params) {
  std::vector<const char*> values;
  values.reserve(params.size());
  for (const auto& p : params) values.push_back(p ? p->c_str() : nullptr);
  return Check(PQexecParams(conn_, sql.c_str(), static_cast<int>(params.size()), nullptr,
                            values.data(), nullptr, nullptr, 0),
               conn_, sql);
}

Result ExecPrepared(Connection& conn, const char* name, const std::string& sql,
                    const std::vector<Param>& params) {
  std::vector<const char*> values;
  values.reserve(params.size());
  for (const auto& p : params) values.push_back(p ? p->c_str() : nullptr);
  const int n = static_cast<int>(params.size());
  // Outside a transaction, asking for a statement the connection lacks costs nothing but the
  // error; inside one, that error would abort the transaction, so the catalogue is asked first.
  if (PQtransactionStatus(conn.raw()) != PQTRANS_IDLE &&
      conn.Query("SELECT 1 FROM pg_prepared_statements WHERE name = $1", name).Rows() == 0) {
    Check(PQprepare(conn.raw(), name, sql.c_str(), n, nullptr), conn.raw(), sql);
  }
  pg_result* raw = PQexecPrepared(conn.raw(), name, n, values.data(), nullptr, nullptr, 0);
  const char* state = raw ? PQresultErrorField(raw, PG_DIAG_SQLSTATE) : nullptr;
  if (state && std::string_view(state) == "26000") {  // invalid_sql_statement_name: not yet
    PQclear(raw);
    Check(PQprepare(conn.raw(), name, sql.c_str(), n, nullptr), conn.raw(), sql);
    raw = PQexecPrepared(conn.raw(), name, n, values.data(), nullptr, nullptr, 0);
  }
  return Check(raw, conn.raw(), sql);
}

std::string Connection::QuoteIdentifier(std::string_view name) const {
  char* quoted = PQescapeIdentifier(conn_, name.data(), name.size());
  if (!quoted) Fail("cannot quote identifier: {}", ConnError(conn_));
  std::string out(quoted);
  PQfreemem(quoted);
  return out;
}

bool Connection::IsSuperuser() const {
  const char* v = PQparameterStatus(conn_, "is_superuser");
  return v != nullptr && std::string_view(v) == "on";
}

void Connection::CopyBegin(const std::string& copy_sql) {
  Result r = Check(PQexec(conn_, copy_sql.c_str()), conn_, copy_sql);
  (void)r;
}

void Connection::CopyPut(const char* data, size_t size) {
  while (size > 0) {
    const int chunk = static_cast<int>(std::min<size_t>(size, 1 << 30));
    if (PQputCopyData(conn_, data, chunk) != 1) Fail("database: COPY failed: {}", ConnError(conn_));
    data += chunk;
    size -= chunk;
  }
}

void Connection::CopyEnd() {
  if (PQputCopyEnd(conn_, nullptr) != 1) Fail("database: COPY failed: {}", ConnError(conn_));
  std::string error;
  while (pg_result* raw = PQgetResult(conn_)) {
    Result r(raw);
    if (PQresultStatus(raw) != PGRES_COMMAND_OK && error.empty()) error = ResultError(raw, conn_);
  }
  if (!error.empty()) Fail("database: {}", error);
}

void Connection::CopyAbort(const std::string& reason) {
  PQputCopyEnd(conn_, reason.c_str());
  while (pg_result* raw = PQgetResult(conn_)) PQclear(raw);
}

int Connection::ServerVersion() const { return PQserverVersion(conn_); }

std::string Connection::CopyOut(const std::string& copy_sql) {
  Result started = Check(PQexec(conn_, copy_sql.c_str()), conn_, copy_sql);
  (void)started;
  std::string out;
  while (true) {
    char* buffer = nullptr;
    const int n = PQgetCopyData(conn_, &buffer, 0);
    if (n > 0) {
      out.append(buffer, static_cast<size_t>(n));
      PQfreemem(buffer);
      continue;
    }
    if (n == -2) Fail("database: COPY out failed: {}", ConnError(conn_));
    break;  // -1: done
  }
  std::string error;
  while (pg_result* raw = PQgetResult(conn_)) {
    Result r(raw);
    if (PQresultStatus(raw) != PGRES_COMMAND_OK && error.empty()) error = ResultError(raw, conn_);
  }
  if (!error.empty()) Fail("database: {}", error);
  return out;
}

namespace {
template <typename T>
T BigEndian(std::string_view field);
}  // namespace

void Connection::CopyOutBinaryRows(
    const std::string& copy_sql,
    const std::function<void(const std::vector<std::optional<std::string_view>>&)>& row) {
  Result started = Check(PQexec(conn_, copy_sql.c_str()), conn_, copy_sql);
  (void)started;
  std::vector<std::optional<std::string_view>> fields;
  bool first = true;
  std::string failure;
  while (true) {
    char* buffer = nullptr;
    const int n = PQgetCopyData(conn_, &buffer, 0);
    if (n == -1) break;
    if (n == -2) Fail("database: COPY out failed: {}", ConnError(conn_));
    std::unique_ptr<char, decltype(&PQfreemem)> owned(buffer, &PQfreemem);
    if (!failure.empty()) continue;  // drain the rest
    std::string_view m(buffer, static_cast<size_t>(n));
    // Each message holds one row; the first also carries the file header.
    if (first) {
      first = false;
      if (m.size() < 19 || m.substr(0, 11) != std::string_view("PGCOPY\n\377\r\n\0", 11)) {
        failure = "binary COPY: bad header";
        continue;
      }
      const int32_t ext = BigEndian<int32_t>(m.substr(15, 4));
      m.remove_prefix(19 + static_cast<size_t>(std::max(ext, 0)));
      if (m.empty()) continue;
    }
    if (m.size() < 2) {
      failure = "binary COPY: a short row";
      continue;
    }
    const int16_t count = BigEndian<int16_t>(m.substr(0, 2));
    if (count == -1) continue;  // the trailer
    size_t at = 2;
    fields.clear();
    for (int16_t i = 0; i < count && failure.empty(); ++i) {
      if (at + 4 > m.size()) {
        failure = "binary COPY: a row ends early";
        break;
      }
      const int32_t len = BigEndian<int32_t>(m.substr(at, 4));
      at += 4;
      if (len < 0) {
        fields.emplace_back(std::nullopt);
        continue;
      }
      if (at + static_cast<size_t>(len) > m.size()) {
        failure = "binary COPY: a field runs past its row";
        break;
      }
      fields.emplace_back(m.substr(at, static_cast<size_t>(len)));
      at += static_cast<size_t>(len);
    }
    if (failure.empty()) row(fields);
  }
  std::string error;
  while (pg_result* raw = PQgetResult(conn_)) {
    Result r(raw);
    if (PQresultStatus(raw) != PGRES_COMMAND_OK && error.empty()) error = ResultError(raw, conn_);
  }
  if (!error.empty()) Fail("database: {}", error);
  if (!failure.empty()) Fail("database: {}", failure);
}

namespace {
template <typename T>
T BigEndian(std::string_view field) {
  if (field.size() != sizeof(T))
    Fail("binary COPY: expected a {}-byte field, got {} bytes", sizeof(T), field.size());
  T v;
  std::memcpy(&v, field.data(), sizeof(T));
  if constexpr (sizeof(T) == 2)
    return std::bit_cast<T>(__builtin_bswap16(std::bit_cast<uint16_t>(v)));
  if constexpr (sizeof(T) == 4)
    return std::bit_cast<T>(__builtin_bswap32(std::bit_cast<uint32_t>(v)));
  if constexpr (sizeof(T) == 8)
    return std::bit_cast<T>(__builtin_bswap64(std::bit_cast<uint64_t>(v)));
}
}  // namespace

double CopyFloat8(std::string_view field) { return BigEndian<double>(field); }
int32_t CopyInt32(std::string_view field) { return BigEndian<int32_t>(field); }
int16_t CopyInt16(std::string_view field) { return BigEndian<int16_t>(field); }
int64_t CopyInt64(std::string_view field) { return BigEndian<int64_t>(field); }

void ForEachBinaryCopyRow(std::string_view s,
                          const std::function<void(const std::vector<CopyField>&)>& row) {
  size_t at = 0;
  auto need = [&](size_t n) {
    if (at + n > s.size()) Fail("binary COPY: the stream ends early at byte {}", at);
  };
  need(19);
  if (s.substr(0, 11) != std::string_view("PGCOPY\n\377\r\n\0", 11))
    Fail("binary COPY: bad signature");
  at = 15;
  const int32_t ext = BigEndian<int32_t>(s.substr(at, 4));
  at += 4;
  need(static_cast<size_t>(std::max(ext, 0)));
  at += static_cast<size_t>(std::max(ext, 0));
  std::vector<CopyField> fields;
  while (true) {
    need(2);
    const int16_t n = BigEndian<int16_t>(s.substr(at, 2));
    at += 2;
    if (n == -1) return;
    fields.clear();
    for (int16_t i = 0; i < n; ++i) {
      need(4);
      const int32_t len = BigEndian<int32_t>(s.substr(at, 4));
      at += 4;
      if (len < 0) {
        fields.emplace_back(std::nullopt);
        continue;
      }
      need(static_cast<size_t>(len));
      fields.emplace_back(s.substr(at, static_cast<size_t>(len)));
      at += static_cast<size_t>(len);
    }
    row(fields);
  }
}

// ---------------------------------------------------------------------------------------------------
Transaction::Transaction(Connection& conn) : conn_(conn) { conn_.Exec("BEGIN"); }
Transaction::~Transaction() {
  if (open_) {
    try {
      conn_.Exec("ROLLBACK");
    } catch (...) {
      // The connection may be gone; the server rolls back on disconnect anyway.
    }
  }
}
void Transaction::Commit() {
  conn_.Exec("COMMIT");
  open_ = false;
}

// ---------------------------------------------------------------------------------------------------
// Full chunks wait here for the sender thread, at most kDepth of them (bounded memory).
struct BinaryCopyWriter::Sender {
  static constexpr size_t kDepth = 4;
  std::mutex mutex;
  std::condition_variable changed;
  std::deque<std::string> queue;
  std::vector<std::string> spare;  // sent buffers, reused to avoid reallocating
  bool stop = false;
  bool busy = false;
  std::string error;
  std::thread thread;

  explicit Sender(Connection& conn) {
    thread = std::thread([this, &conn] {
      std::unique_lock lock(mutex);
      while (true) {
        changed.wait(lock, [this] { return stop || !queue.empty(); });
        if (queue.empty()) return;
        std::string chunk = std::move(queue.front());
        queue.pop_front();
        busy = true;
        lock.unlock();
        std::string failure;
        try {
          conn.CopyPut(chunk.data(), chunk.size());
        } catch (const std::exception& e) {
          failure = e.what();
        }
        chunk.clear();
        lock.lock();
        busy = false;
        spare.push_back(std::move(chunk));
        if (!failure.empty() && error.empty()) error = failure;
        changed.notify_all();
      }
    });
  }
};

BinaryCopyWriter::BinaryCopyWriter(Connection& conn, const std::string& copy_sql,
                                   bool background_send)
    : conn_(conn) {
  conn_.CopyBegin(copy_sql);
  if (background_send) sender_ = std::make_unique<Sender>(conn_);
  buffer_.reserve(kFlushBytes + kRowSlackBytes);
  static constexpr char kSignature[] = "PGCOPY\n\377\r\n";
  buffer_.append(kSignature, 11);
  PutBE32(0);  // flags
  PutBE32(0);  // header extension length
}

BinaryCopyWriter::~BinaryCopyWriter() {
  StopSender();
  if (!finished_) conn_.CopyAbort("geolift: ingest aborted");
}

// Ends the sender thread; chunks still queued are dropped (Finish() waits for them first).
void BinaryCopyWriter::StopSender() {
  if (!sender_) return;
  {
    std::lock_guard lock(sender_->mutex);
    sender_->stop = true;
    sender_->queue.clear();
  }
  sender_->changed.notify_all();
  sender_->thread.join();
  sender_.reset();
}

void BinaryCopyWriter::PutBE16(uint16_t v) {
  v = __builtin_bswap16(v);
  buffer_.append(reinterpret_cast<const char*>(&v), 2);
}
void BinaryCopyWriter::PutBE32(uint32_t v) {
  v = __builtin_bswap32(v);
  buffer_.append(reinterpret_cast<const char*>(&v), 4);
}
void BinaryCopyWriter::PutBE64(uint64_t v) {
  v = __builtin_bswap64(v);
  buffer_.append(reinterpret_cast<const char*>(&v), 8);
}
void BinaryCopyWriter::Float4(float v) {
  PutBE32(4);
  PutBE32(std::bit_cast<uint32_t>(v));
}
void BinaryCopyWriter::Float8(double v) {
  PutBE32(8);
  PutBE64(std::bit_cast<uint64_t>(v));
}
void BinaryCopyWriter::Text(std::string_view v) {
  PutBE32(static_cast<uint32_t>(v.size()));
  buffer_.append(v.data(), v.size());
}
void BinaryCopyWriter::Bytes(const void* data, size_t size) {
  PutBE32(static_cast<uint32_t>(size));
  buffer_.append(static_cast<const char*>(data), size);
}
char* BinaryCopyWriter::BytesInPlace(size_t size) {
  PutBE32(static_cast<uint32_t>(size));
  const size_t at = buffer_.size();
  buffer_.resize(at + size);
  return buffer_.data() + at;
}
void BinaryCopyWriter::Jsonb(std::string_view json) {
  PutBE32(static_cast<uint32_t>(json.size() + 1));
  buffer_.push_back('\1');
  buffer_.append(json.data(), json.size());
}
void BinaryCopyWriter::Float8Array(const std::vector<double>& values) {
  constexpr uint32_t kFloat8Oid = 701;
  if (values.empty()) {  // an empty array has no dimensions
    PutBE32(12);
    PutBE32(0);
    PutBE32(0);
    PutBE32(kFloat8Oid);
    return;
  }
  PutBE32(static_cast<uint32_t>(20 + values.size() * 12));
  PutBE32(1);  // dimensions
  PutBE32(0);  // no nulls
  PutBE32(kFloat8Oid);
  PutBE32(static_cast<uint32_t>(values.size()));
  PutBE32(1);  // lower bound
  for (double v : values) Float8(v);
}

void BinaryCopyWriter::Flush() {
  if (!sender_) {
    conn_.CopyPut(buffer_.data(), buffer_.size());
    buffer_.clear();
    return;
  }
  std::unique_lock lock(sender_->mutex);
  sender_->changed.wait(
      lock, [this] { return sender_->queue.size() < Sender::kDepth || !sender_->error.empty(); });
  if (!sender_->error.empty()) Fail("{}", sender_->error);
  sender_->queue.push_back(std::move(buffer_));
  if (!sender_->spare.empty()) {
    buffer_ = std::move(sender_->spare.back());
    sender_->spare.pop_back();
  } else {
    buffer_ = std::string();
  }
  buffer_.reserve(kFlushBytes + kRowSlackBytes);
  lock.unlock();
  sender_->changed.notify_all();
}

void BinaryCopyWriter::Finish() {
  PutBE16(0xFFFF);
  Flush();
  if (sender_) {
    std::unique_lock lock(sender_->mutex);
    sender_->changed.wait(lock, [this] {
      return (sender_->queue.empty() && !sender_->busy) || !sender_->error.empty();
    });
    const std::string error = sender_->error;
    lock.unlock();
    StopSender();
    if (!error.empty()) Fail("{}", error);
  }
  finished_ = true;
  conn_.CopyEnd();
}

}  // namespace geolift::sql
