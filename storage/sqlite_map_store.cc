// SQLite implementation of MapStore: opening, the connections, and small shared helpers. One
// writer connection (guarded by a mutex) owns all writes and checkpoints; readers take
// connections from a small pool and open with query_only. WAL lets readers run beside the writer
// and see only committed versions. The operations live in internal/store_{write,read,ops}.cc.
#include <sqlite3.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <utility>

#include "storage/internal/schema.h"
#include "storage/internal/sqlite_store.h"

namespace exo::storage {
namespace internal {

double NowUnixSeconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void BindOptionalText(Statement& stmt, int index, const std::string& text) {
  if (text.empty()) {
    stmt.BindNull(index);
  } else {
    stmt.Bind(index, text);
  }
}

void BindPose(Statement& stmt, int first, const core::SE3& T) {
  const Eigen::Vector3d& t = T.translation();
  const Eigen::Quaterniond& q = T.rotation();
  stmt.Bind(first, t.x()).Bind(first + 1, t.y()).Bind(first + 2, t.z());
  stmt.Bind(first + 3, q.x()).Bind(first + 4, q.y()).Bind(first + 5, q.z()).Bind(first + 6, q.w());
}

core::SE3 ColumnPose(const Statement& stmt, int first) {
  const Eigen::Vector3d t(stmt.ColumnDouble(first), stmt.ColumnDouble(first + 1),
                          stmt.ColumnDouble(first + 2));
  const Eigen::Quaterniond q(stmt.ColumnDouble(first + 6), stmt.ColumnDouble(first + 3),
                             stmt.ColumnDouble(first + 4), stmt.ColumnDouble(first + 5));
  return core::SE3(q, t);
}

Status ValidateMapName(const std::string& name) {
  if (name.empty() || name.size() > kMaxMapNameLength) {
    return InvalidArgumentError("map name must be 1 to " + std::to_string(kMaxMapNameLength) +
                                " characters, got " + std::to_string(name.size()));
  }
  for (unsigned char c : name) {
    if (c < 0x20 || c == 0x7f) {
      return InvalidArgumentError("map name must not contain control characters");
    }
  }
  return Status::Ok();
}

Status ValidateJson(const std::string& text, const std::string& what) {
  if (!nlohmann::json::accept(text)) return InvalidArgumentError(what + " is not valid JSON");
  return Status::Ok();
}

Status RequireMap(Connection* db, int64_t map_id) {
  EXO_ASSIGN_OR_RETURN(Statement map, db->Prepare("SELECT 1 FROM maps WHERE id = ?"));
  map.Bind(1, map_id);
  EXO_ASSIGN_OR_RETURN(bool found, map.Step());
  if (!found) return NotFoundError("map " + std::to_string(map_id) + " does not exist");
  return Status::Ok();
}

ReadSnapshot::ReadSnapshot(Connection* connection) : connection_(connection) {
  began_ = connection_->Exec("BEGIN").ok();
}

ReadSnapshot::~ReadSnapshot() {
  if (began_) (void)connection_->Exec("COMMIT");
}

SqliteMapStore::SqliteMapStore(std::string path, SqliteMapStoreOptions options,
                               ConnectionOptions connection_options,
                               std::optional<Connection> writer,
                               std::optional<WriterLock> writer_lock)
    : path_(std::move(path)),
      options_(std::move(options)),
      reader_options_(std::move(connection_options)),
      writer_(std::move(writer)),
      writer_lock_(std::move(writer_lock)) {}

SqliteMapStore::~SqliteMapStore() {
  // Closing the last connection checkpoints the WAL: that is a write too.
  std::lock_guard<std::mutex> lock(writer_mutex_);
  idle_readers_.clear();
  const bool locked = writer_lock_ && writer_lock_->Lock(options_.busy_timeout_ms).ok();
  writer_.reset();
  if (locked) writer_lock_->Unlock();
}

StatusOr<std::unique_ptr<SqliteMapStore::Reader>> SqliteMapStore::AcquireReader() {
  {
    std::lock_guard<std::mutex> lock(readers_mutex_);
    if (!idle_readers_.empty()) {
      Connection connection = std::move(idle_readers_.back());
      idle_readers_.pop_back();
      return std::make_unique<Reader>(this, std::move(connection));
    }
  }
  EXO_ASSIGN_OR_RETURN(Connection connection, Connection::Open(path_, reader_options_));
  return std::make_unique<Reader>(this, std::move(connection));
}

void SqliteMapStore::ReturnReader(Connection connection) {
  std::lock_guard<std::mutex> lock(readers_mutex_);
  if (static_cast<int>(idle_readers_.size()) < options_.max_reader_connections) {
    idle_readers_.push_back(std::move(connection));
  }
}

StatusOr<SqliteMapStore::WriteAccess> SqliteMapStore::AcquireWriter() {
  if (!writer_) return PermissionDeniedError("map store '" + path_ + "' is open read-only");
  std::unique_lock<std::mutex> lock(writer_mutex_);
  if (writer_lock_) EXO_RETURN_IF_ERROR(writer_lock_->Lock(options_.busy_timeout_ms));
  return WriteAccess(std::move(lock), writer_lock_ ? &*writer_lock_ : nullptr, &*writer_);
}

}  // namespace internal

namespace {

using internal::Connection;
using internal::ConnectionOptions;
using internal::Statement;

Status ConfigureWriter(Connection* db) {
  // A new store gets 32 KB pages (before the first table and WAL mode fix the page size): a
  // keyframe's ~200 KB of images are then 7 pages instead of 55, 8x fewer writes per payload.
  EXO_ASSIGN_OR_RETURN(int64_t pages, db->PragmaInt("page_count"));
  if (pages == 0) EXO_RETURN_IF_ERROR(db->Exec("PRAGMA page_size = 32768"));
  // journal_mode returns a row; it must say "wal".
  EXO_ASSIGN_OR_RETURN(Statement wal, db->Prepare("PRAGMA journal_mode = WAL"));
  EXO_ASSIGN_OR_RETURN(bool row, wal.Step());
  if (!row || wal.ColumnText(0) != "wal") {
    return FailedPreconditionError("map store '" + db->path() +
                                   "' cannot use write-ahead logging (journal_mode " +
                                   (row ? wal.ColumnText(0) : std::string("?")) + ")");
  }
  EXO_RETURN_IF_ERROR(db->Exec("PRAGMA synchronous = FULL"));
  // Checkpoint every ~8 MB of WAL whatever the page size (SQLite's 1000 pages would be 32 MB at
  // 32 KB pages, re-read on every open after a crash), and truncate a WAL that a long reader
  // let grow beyond 64 MB once it is checkpointed.
  EXO_ASSIGN_OR_RETURN(int64_t page_size, db->PragmaInt("page_size"));
  EXO_RETURN_IF_ERROR(db->Exec("PRAGMA wal_autocheckpoint = " +
                               std::to_string(std::max<int64_t>(64, (8 << 20) / page_size))));
  return db->Exec("PRAGMA journal_size_limit = " + std::to_string(64 << 20));
}

// A database with tables but a foreign application id, or without ours, is not a map store.
Status CheckIsMapStore(Connection* db) {
  EXO_ASSIGN_OR_RETURN(int64_t application_id, db->PragmaInt("application_id"));
  EXO_ASSIGN_OR_RETURN(Statement tables, db->Prepare("SELECT count(*) FROM sqlite_schema"));
  EXO_ASSIGN_OR_RETURN(bool row, tables.Step());
  const int64_t table_count = row ? tables.ColumnInt(0) : 0;
  if (application_id == internal::kApplicationId) return Status::Ok();
  if (application_id != 0 || table_count > 0) {
    return FailedPreconditionError("'" + db->path() +
                                   "' is an SQLite database but not an Exosense map store");
  }
  return Status::Ok();  // Empty: a new store.
}

// PRAGMA quick_check: SQLite's b-tree and record structure without the slower index cross-check.
Status QuickCheck(Connection* db) {
  EXO_ASSIGN_OR_RETURN(Statement check, db->Prepare("PRAGMA quick_check(1)"));
  EXO_ASSIGN_OR_RETURN(bool row, check.Step());
  if (row && check.ColumnText(0) != "ok") {
    return DataLossError("quick_check: " + check.ColumnText(0));
  }
  return Status::Ok();
}

// Everything that reads the file on open: a damaged file fails here with DataLoss.
Status Inspect(Connection* db, bool quick_check) {
  EXO_RETURN_IF_ERROR(CheckIsMapStore(db));
  if (quick_check) EXO_RETURN_IF_ERROR(QuickCheck(db));
  return Status::Ok();
}

// Opening reads the header, the schema and (with check_on_open) every page: a DataLoss or an
// internal SQLite failure there (e.g. "unsupported file format" from a damaged header, a
// migration failing on tables that already exist) means the file is damaged.
Status AsCorrupt(const std::string& path, const Status& status) {
  if (status.code() != StatusCode::kDataLoss && status.code() != StatusCode::kInternal) {
    return status;
  }
  return DataLossError("map store '" + path + "' is corrupt or unreadable (" + status.message() +
                       "); restore a backup ('exosense db check' lists the damage)");
}

StatusOr<Connection> AsCorrupt(const std::string& path, StatusOr<Connection> connection) {
  if (!connection.ok()) return AsCorrupt(path, connection.status());
  return connection;
}

}  // namespace

const char* CheckLevelName(CheckLevel level) {
  switch (level) {
    case CheckLevel::kQuick:
      return "quick";
    case CheckLevel::kIntegrity:
      return "integrity";
    case CheckLevel::kFull:
      return "full";
  }
  return "?";
}

const char* SessionStateName(SessionState state) {
  switch (state) {
    case SessionState::kOpen:
      return "open";
    case SessionState::kCommitted:
      return "committed";
    case SessionState::kAborted:
      return "aborted";
  }
  return "?";
}

const char* JobStateName(JobState state) {
  switch (state) {
    case JobState::kQueued:
      return "queued";
    case JobState::kRunning:
      return "running";
    case JobState::kSucceeded:
      return "succeeded";
    case JobState::kFailed:
      return "failed";
    case JobState::kCancelled:
      return "cancelled";
  }
  return "?";
}

StatusOr<JobState> ParseJobState(const std::string& name) {
  for (JobState state : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded,
                         JobState::kFailed, JobState::kCancelled}) {
    if (name == JobStateName(state)) return state;
  }
  return InvalidArgumentError("unknown job state '" + name + "'");
}

double SecondsSinceUpdate(const JobRecord& job) {
  return internal::NowUnixSeconds() - job.updated_at_s;
}

bool IsAbandoned(const JobRecord& job, double stale_after_s) {
  return job.state == JobState::kRunning && SecondsSinceUpdate(job) > stale_after_s;
}

int CurrentSchemaVersion() { return internal::LatestSchemaVersion(); }

StatusOr<std::unique_ptr<MapStore>> OpenSqliteMapStore(const std::string& path,
                                                       const SqliteMapStoreOptions& options) {
  if (options.max_reader_connections < 0) {
    return InvalidArgumentError("max_reader_connections must be >= 0");
  }
  ConnectionOptions connection_options;
  connection_options.busy_timeout_ms = options.busy_timeout_ms;
  connection_options.vfs = options.vfs;
  ConnectionOptions reader_options = connection_options;
  reader_options.read_only = true;
  if (options.read_only) {
    std::error_code error;
    if (!std::filesystem::exists(path, error)) {
      return NotFoundError("map store '" + path + "' does not exist");
    }
    EXO_ASSIGN_OR_RETURN(Connection reader,
                         AsCorrupt(path, Connection::Open(path, reader_options)));
    EXO_RETURN_IF_ERROR(AsCorrupt(path, Inspect(&reader, options.check_on_open)));
    EXO_ASSIGN_OR_RETURN(int64_t version, reader.PragmaInt("user_version"));
    if (version != internal::LatestSchemaVersion()) {
      return FailedPreconditionError("map store '" + path + "' has schema version " +
                                     std::to_string(version) + ", this build reads " +
                                     std::to_string(internal::LatestSchemaVersion()) +
                                     "; open it read-write once to migrate");
    }
    return std::unique_ptr<MapStore>(new internal::SqliteMapStore(
        path, options, std::move(reader_options), std::nullopt, std::nullopt));
  }
  EXO_ASSIGN_OR_RETURN(Connection writer,
                       AsCorrupt(path, Connection::Open(path, connection_options)));
  EXO_ASSIGN_OR_RETURN(internal::WriterLock writer_lock, internal::WriterLock::Open(path));
  // Switching to WAL and migrating write: under the cross-process lock like every write.
  EXO_RETURN_IF_ERROR(writer_lock.Lock(options.busy_timeout_ms));
  Status prepared = AsCorrupt(path, Inspect(&writer, options.check_on_open));
  if (prepared.ok()) prepared = AsCorrupt(path, ConfigureWriter(&writer));
  if (prepared.ok()) prepared = AsCorrupt(path, internal::Migrate(&writer));
  writer_lock.Unlock();
  EXO_RETURN_IF_ERROR(prepared);
  return std::unique_ptr<MapStore>(new internal::SqliteMapStore(
      path, options, std::move(reader_options), std::move(writer), std::move(writer_lock)));
}

StatusOr<std::unique_ptr<MapStore>> OpenInMemoryMapStore() {
  static std::atomic<int64_t> counter{0};
  // memdb with a name starting with "/" is shared by every connection of this process that opens
  // it; it lives while one of them is open (the writer, for the store's lifetime).
  const std::string uri =
      "file:/exosense-memory-" + std::to_string(counter.fetch_add(1)) + "?vfs=memdb";
  ConnectionOptions writer_options;
  writer_options.uri = true;
  ConnectionOptions reader_options = writer_options;
  reader_options.read_only = true;
  EXO_ASSIGN_OR_RETURN(Connection writer, Connection::Open(uri, writer_options));
  EXO_RETURN_IF_ERROR(internal::Migrate(&writer));
  SqliteMapStoreOptions options;
  options.check_on_open = false;
  return std::unique_ptr<MapStore>(new internal::SqliteMapStore(
      uri, options, std::move(reader_options), std::move(writer), std::nullopt));
}

}  // namespace exo::storage
