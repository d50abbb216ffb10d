// Thin RAII wrappers over the SQLite C API, used only inside storage/. Every failure becomes a
// Status carrying SQLite's message; nothing throws.
#ifndef EXO_STORAGE_INTERNAL_SQLITE_DB_H_
#define EXO_STORAGE_INTERNAL_SQLITE_DB_H_

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "core/status.h"

struct sqlite3;
struct sqlite3_stmt;

namespace exo::storage::internal {

class Statement;

struct ConnectionOptions {
  bool read_only = false;      // Opens with SQLITE_OPEN_READONLY and PRAGMA query_only.
  bool create = true;          // Create the file when missing (ignored when read_only).
  int busy_timeout_ms = 5000;  // Default: 5 s.
  std::string vfs;             // SQLite VFS name; empty = the default. Tests inject faults here.
  bool uri = false;            // `path` is an SQLite URI ("file:...?vfs=memdb").
  // Largest string or blob a statement may store or bind [bytes]. Default: 64 MiB (a 4K depth
  // image is ~20 MB); SQLite's own default is 1 GB.
  int max_length_bytes = 64 << 20;
};

// One connection. Not thread-safe: use one per thread (the store keeps a pool).
class Connection {
 public:
  static StatusOr<Connection> Open(const std::string& path, const ConnectionOptions& options);
  Connection(Connection&& other) noexcept;
  Connection& operator=(Connection&& other) noexcept;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  ~Connection();

  // Runs one or more statements without results.
  Status Exec(std::string_view sql);
  StatusOr<Statement> Prepare(std::string_view sql);
  // Prepares `sql`, binds `args` to its parameters 1..N in order and runs it to completion; for
  // statements without result rows.
  template <typename... Args>
  Status Run(std::string_view sql, const Args&... args);
  int64_t LastInsertRowId() const;
  // Integer value of a PRAGMA (e.g. "user_version").
  StatusOr<int64_t> PragmaInt(std::string_view pragma);
  const std::string& path() const { return path_; }
  sqlite3* raw() const { return db_; }

 private:
  Connection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  sqlite3* db_ = nullptr;
  std::string path_;
};

// A prepared statement. Bind indices are 1-based as in SQLite; column indices 0-based.
class Statement {
 public:
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&& other) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement();

  Statement& Bind(int index, int64_t value);
  Statement& Bind(int index, int value) { return Bind(index, static_cast<int64_t>(value)); }
  Statement& Bind(int index, double value);
  Statement& Bind(int index, std::string_view text);
  Statement& Bind(int index, const std::string& text) {
    return Bind(index, std::string_view(text));
  }
  Statement& Bind(int index, const char* text) { return Bind(index, std::string_view(text)); }
  Statement& BindBlob(int index, std::string_view bytes);
  Statement& BindNull(int index);
  Statement& Bind(int index, std::optional<int64_t> value);  // NULL when absent.
  Statement& Bind(int index, const std::optional<std::string>& value);

  // Advances: true when a row is available, false when done; errors (including a bind error
  // recorded earlier) as Status.
  StatusOr<bool> Step();
  // Step() that must finish without a row (INSERT/UPDATE/DELETE).
  Status Run();
  // Makes the statement ready to run again; bindings are cleared.
  void Reset();

  bool IsNull(int column) const;
  int64_t ColumnInt(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  std::string ColumnBlob(int column) const;
  std::optional<int64_t> ColumnOptionalInt(int column) const;

 private:
  friend class Connection;
  Statement(sqlite3_stmt* stmt, sqlite3* db) : stmt_(stmt), db_(db) {}
  void RecordBindError(int rc, int index);
  sqlite3_stmt* stmt_ = nullptr;
  sqlite3* db_ = nullptr;
  Status bind_status_;
};

template <typename... Args>
Status Connection::Run(std::string_view sql, const Args&... args) {
  EXO_ASSIGN_OR_RETURN(Statement stmt, Prepare(sql));
  int index = 0;
  (stmt.Bind(++index, args), ...);
  return stmt.Run();
}

// BEGIN IMMEDIATE ... COMMIT, rolled back on destruction unless Commit() succeeded.
class Transaction {
 public:
  static StatusOr<Transaction> Begin(Connection* connection);
  Transaction(Transaction&& other) noexcept;
  Transaction& operator=(Transaction&&) = delete;
  Transaction(const Transaction&) = delete;
  ~Transaction();
  Status Commit();

 private:
  explicit Transaction(Connection* connection) : connection_(connection) {}
  Connection* connection_ = nullptr;
};

}  // namespace exo::storage::internal

#endif  // EXO_STORAGE_INTERNAL_SQLITE_DB_H_
