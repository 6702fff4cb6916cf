// libpq behind RAII: connections, results, transactions, parameterised queries and binary COPY.
// Values reach the server only as parameters; identifiers only through QuoteIdentifier().
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

struct pg_conn;
struct pg_result;

namespace geolift::sql {

// One query parameter in text form; nullopt is SQL NULL.
using Param = std::optional<std::string>;

Param ToParam(std::nullopt_t);
Param ToParam(const std::string& v);
Param ToParam(std::string_view v);
Param ToParam(const char* v);
Param ToParam(bool v);
Param ToParam(double v);  // shortest round-trip decimal; non-finite values are refused
Param ToParam(const std::vector<double>& v);  // a float8[] literal
template <typename T>
requires std::is_integral_v<T> Param ToParam(T v) { return std::to_string(v); }
template <typename T>
Param ToParam(const std::optional<T>& v) {
  return v ? ToParam(*v) : Param{};
}

class Result {
 public:
  Result() = default;
  explicit Result(pg_result* result);
  ~Result();
  Result(Result&&) noexcept;
  Result& operator=(Result&&) noexcept;
  Result(const Result&) = delete;
  Result& operator=(const Result&) = delete;

  int Rows() const;
  int Columns() const;
  std::string_view ColumnName(int col) const;
  bool IsNull(int row, int col) const;
  std::string_view Text(int row, int col) const;  // "" for NULL
  std::optional<std::string> OptText(int row, int col) const;
  int64_t Int(int row, int col) const;
  std::optional<int64_t> OptInt(int row, int col) const;
  double Double(int row, int col) const;
  std::optional<double> OptDouble(int row, int col) const;
  bool Bool(int row, int col) const;
  // A float8[] column (its text form "{1.5,-2,3e+300}"); empty for NULL.
  std::vector<double> DoubleArray(int row, int col) const;
  // The number of rows an INSERT/UPDATE/DELETE touched.
  int64_t Affected() const;

 private:
  pg_result* result_ = nullptr;
};

class Connection {
 public:
  // Connects (libpq URL or key=value string), sets search_path to geolift, public and UTF8 client
  // encoding. Gives up after connect_timeout: 10 s unless the conninfo or PGCONNECT_TIMEOUT gives
  // another. Throws Error with libpq's reason; the password is never echoed.
  static Connection Open(const std::string& conninfo);
  ~Connection();
  Connection(Connection&&) noexcept;
  Connection& operator=(Connection&&) noexcept;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  // A statement without parameters (DDL, BEGIN, ...). May hold several statements.
  Result Exec(const std::string& sql);
  // A statement with $1..$n parameters, sent in text form.
  Result ExecParams(const std::string& sql, const std::vector<Param>& params);
  template <typename... Args>
  Result Query(const std::string& sql, const Args&... args) {
    return ExecParams(sql, std::vector<Param>{ToParam(args)...});
  }

  std::string QuoteIdentifier(std::string_view name) const;
  // Whether the session's role is a superuser (as the server reported it at connection).
  bool IsSuperuser() const;

  // COPY ... FROM STDIN: start, send bytes (buffered by libpq), end (throws on server error).
  void CopyBegin(const std::string& copy_sql);
  void CopyPut(const char* data, size_t size);
  void CopyEnd();
  // Aborts a COPY in progress (the surrounding transaction then fails).
  void CopyAbort(const std::string& reason);

  // COPY ... TO STDOUT: the whole output in one string (for binary COPY, read it with
  // ForEachBinaryCopyRow).
  std::string CopyOut(const std::string& copy_sql);
  // COPY ... TO STDOUT (FORMAT binary), row by row as the server sends them, without holding the
  // whole stream: `row` gets each row's fields.
  void CopyOutBinaryRows(
      const std::string& copy_sql,
      const std::function<void(const std::vector<std::optional<std::string_view>>&)>& row);

  pg_conn* raw() const { return conn_; }
  int ServerVersion() const;

 private:
  explicit Connection(pg_conn* conn) : conn_(conn) {}
  pg_conn* conn_ = nullptr;
};

// BEGIN on construction, ROLLBACK on destruction unless Commit() was called.
class Transaction {
 public:
  explicit Transaction(Connection& conn);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void Commit();

 private:
  Connection& conn_;
  bool open_ = true;
};

// Builds a COPY ... (FORMAT binary) stream and sends it in large chunks. With `background_send`, a
// second thread sends each full chunk while the caller encodes the next, so that reading and
// encoding overlap with the server's work instead of alternating with it.
class BinaryCopyWriter {
 public:
  // `copy_sql` is the full COPY statement, e.g. "COPY t (a, b) FROM STDIN (FORMAT binary)".
  BinaryCopyWriter(Connection& conn, const std::string& copy_sql, bool background_send = false);
  ~BinaryCopyWriter();  // aborts the COPY if Finish() was not called
  BinaryCopyWriter(const BinaryCopyWriter&) = delete;
  BinaryCopyWriter& operator=(const BinaryCopyWriter&) = delete;

  void BeginRow(int16_t field_count) {
    MaybeFlush();
    PutBE16(static_cast<uint16_t>(field_count));
  }
  void Null() { PutBE32(0xFFFFFFFFu); }
  void Int16(int16_t v) {
    PutBE32(2);
    PutBE16(static_cast<uint16_t>(v));
  }
  void Int32(int32_t v) {
    PutBE32(4);
    PutBE32(static_cast<uint32_t>(v));
  }
  void Int64(int64_t v) {
    PutBE32(8);
    PutBE64(static_cast<uint64_t>(v));
  }
  void Float4(float v);
  void Float8(double v);
  void Text(std::string_view v);
  void Bytes(const void* data, size_t size);
  // A field of `size` bytes that the caller writes in place (no copy of its own): where they go,
  // valid until the next call on the writer.
  char* BytesInPlace(size_t size);
  // jsonb's binary form: a version byte (1) then the JSON text.
  void Jsonb(std::string_view json);
  // A float8[] with one dimension.
  void Float8Array(const std::vector<double>& values);

  // Sends the trailer and ends the COPY; throws the server's error (with the row it names).
  void Finish();
  size_t rows_buffered_bytes() const { return buffer_.size(); }

 private:
  void PutBE16(uint16_t v);
  void PutBE32(uint32_t v);
  void PutBE64(uint64_t v);
  void MaybeFlush() {
    if (buffer_.size() >= kFlushBytes) Flush();
  }
  void Flush();

  void StopSender();

  static constexpr size_t kFlushBytes = 1 << 20;
  // Room beyond kFlushBytes for the row that crosses it (a flush happens between rows), so that
  // rows of up to this size never make the buffer grow: lidar patches are about 7 KB.
  static constexpr size_t kRowSlackBytes = 64 << 10;
  Connection& conn_;
  std::string buffer_;
  bool finished_ = false;
  struct Sender;  // the background thread and its queue
  std::unique_ptr<Sender> sender_;
};

// One field of a binary COPY row: nullopt for NULL, else the raw big-endian bytes.
using CopyField = std::optional<std::string_view>;
// Calls `row` for every row of a binary COPY stream; throws Error on a malformed stream.
void ForEachBinaryCopyRow(std::string_view stream,
                          const std::function<void(const std::vector<CopyField>&)>& row);
double CopyFloat8(std::string_view field);
int32_t CopyInt32(std::string_view field);
int16_t CopyInt16(std::string_view field);
int64_t CopyInt64(std::string_view field);

}  // namespace geolift::sql
