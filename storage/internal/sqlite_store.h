// The SQLite MapStore's class, shared by the files that implement it: sqlite_map_store.cc (open,
// connections), store_write.cc, store_versions.cc, store_read.cc and store_ops.cc. Internal to
// storage/.
#ifndef EXO_STORAGE_INTERNAL_SQLITE_STORE_H_
#define EXO_STORAGE_INTERNAL_SQLITE_STORE_H_

#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "storage/internal/sqlite_db.h"
#include "storage/internal/writer_lock.h"
#include "storage/map_store.h"

namespace exo::storage::internal {

// PRAGMA application_id of an Exosense map store: "EXOS" (set by schema migration 1).
inline constexpr int64_t kApplicationId = 0x45584F53;

inline constexpr size_t kMaxMapNameLength = 200;
// SQL condition on `versions v`: the version is servable, not a pending session commit (one with a
// parent; VersionRecord). The served version is the newest that passes.
inline constexpr char kServable[] =
    "NOT (v.kind = 'session' AND EXISTS (SELECT 1 FROM version_parents vp WHERE vp.version_id = "
    "v.id))";
// The served version of map ?1 (NULL when it has none).
inline const std::string kServedVersionSql =
    std::string("SELECT max(v.id) FROM versions v WHERE v.map_id = ?1 AND ") + kServable;

double NowUnixSeconds();
// 1-200 characters without control characters.
Status ValidateMapName(const std::string& name);
void BindPose(Statement& stmt, int first, const core::SE3& T);               // tx ty tz qx qy qz qw
void BindOptionalText(Statement& stmt, int index, const std::string& text);  // "" -> NULL
core::SE3 ColumnPose(const Statement& stmt, int first);
// InvalidArgument naming `what` unless `text` is valid JSON.
Status ValidateJson(const std::string& text, const std::string& what);
// NotFound ("map N does not exist") unless the map exists.
Status RequireMap(Connection* db, int64_t map_id);

// A read snapshot: all statements between construction and destruction see one committed state.
class ReadSnapshot {
 public:
  explicit ReadSnapshot(Connection* connection);
  ~ReadSnapshot();
  ReadSnapshot(const ReadSnapshot&) = delete;
  ReadSnapshot& operator=(const ReadSnapshot&) = delete;

 private:
  Connection* connection_;
  bool began_ = false;
};

class SqliteMapStore final : public MapStore {
 public:
  // `connection_options` opens reader connections; `writer` is absent when read-only;
  // `writer_lock` is absent for the in-memory store (no other process can see it).
  SqliteMapStore(std::string path, SqliteMapStoreOptions options,
                 ConnectionOptions connection_options, std::optional<Connection> writer,
                 std::optional<WriterLock> writer_lock);
  ~SqliteMapStore() override;

  // MapSink.
  StatusOr<int64_t> BeginSession(const std::string& map_name,
                                 const core::SessionInfo& info) override;
  Status AppendChunk(int64_t session_id, const core::SessionChunk& chunk) override;
  StatusOr<int64_t> CommitSession(int64_t session_id, const core::VersionRequest& request) override;
  Status AbortSession(int64_t session_id) override;

  // Maps, sessions, versions.
  StatusOr<std::vector<MapSummary>> ListMaps() override;
  StatusOr<MapSummary> GetMap(int64_t map_id) override;
  StatusOr<MapSummary> FindMap(const std::string& name) override;
  StatusOr<std::vector<SessionRecord>> ListSessions(int64_t map_id) override;
  StatusOr<SessionRecord> GetSession(int64_t session_id) override;
  StatusOr<std::vector<std::string>> ListChunkIds(int64_t session_id) override;
  StatusOr<std::vector<core::ImuSample>> GetSessionImu(int64_t session_id) override;
  StatusOr<int64_t> WriteVersion(int64_t map_id, const VersionWrite& write) override;
  StatusOr<std::vector<VersionRecord>> ListVersions(int64_t map_id) override;
  StatusOr<VersionRecord> GetVersion(int64_t map_id, std::optional<int64_t> version_id) override;

  // Version content.
  StatusOr<std::vector<KeyframeRecord>> ListKeyframes(int64_t map_id,
                                                      std::optional<int64_t> version_id) override;
  StatusOr<std::vector<EdgeRecord>> ListEdges(int64_t map_id,
                                              std::optional<int64_t> version_id) override;
  StatusOr<std::vector<RoomRecord>> ListRooms(int64_t map_id,
                                              std::optional<int64_t> version_id) override;
  StatusOr<core::GridMap> GetRoomTerrain(int64_t map_id, std::optional<int64_t> version_id,
                                         int32_t room_id) override;

  // Keyframe payloads.
  StatusOr<core::EncodedImage> GetKeyframeImage(int64_t map_id, int64_t keyframe_id,
                                                ImageKind kind) override;
  StatusOr<core::Blob> GetKeyframeFeatures(int64_t map_id, int64_t keyframe_id) override;
  StatusOr<core::Blob> GetKeyframeBow(int64_t map_id, int64_t keyframe_id) override;
  StatusOr<core::GridMap> GetSubmap(int64_t map_id, int64_t keyframe_id) override;

  // Jobs and audit.
  StatusOr<int64_t> CreateJob(int64_t map_id, const std::string& kind,
                              const std::string& parameters_json) override;
  Status UpdateJob(int64_t job_id, const JobUpdate& update) override;
  StatusOr<JobRecord> GetJob(int64_t job_id) override;
  StatusOr<std::vector<JobRecord>> ListJobs(int64_t map_id) override;
  Status AppendAudit(const AuditEntry& entry) override;
  StatusOr<std::vector<AuditEntry>> ListAudit(std::optional<int64_t> map_id, int limit) override;

  // Access tokens.
  StatusOr<PatientProfile> GetPatientProfile(int64_t map_id) override;
  Status SetPatientProfile(int64_t map_id, const PatientProfile& profile) override;
  StatusOr<TokenRecord> CreateToken(const TokenSpec& spec) override;
  StatusOr<TokenRecord> FindToken(const std::string& secret_hash) override;
  StatusOr<std::vector<TokenRecord>> ListTokens() override;
  Status RevokeToken(int64_t token_id) override;

  // Operations.
  StatusOr<CheckReport> Check(CheckLevel level) override;
  StatusOr<GcReport> CollectGarbage() override;
  Status Backup(const std::string& destination) override;
  StatusOr<StoreStats> Stats() override;

 private:
  // A reader connection borrowed from the pool for one call.
  class Reader {
   public:
    Reader(SqliteMapStore* store, Connection connection)
        : store_(store), connection_(std::move(connection)) {}
    ~Reader() { store_->ReturnReader(std::move(connection_)); }
    Reader(const Reader&) = delete;
    Reader& operator=(const Reader&) = delete;
    Connection* get() { return &connection_; }

   private:
    SqliteMapStore* store_;
    Connection connection_;
  };

  // The right to write, held for one write call: the writer mutex and the cross-process lock.
  class WriteAccess {
   public:
    WriteAccess(std::unique_lock<std::mutex> lock, WriterLock* file_lock, Connection* db)
        : lock_(std::move(lock)), file_lock_(file_lock), db_(db) {}
    WriteAccess(WriteAccess&& other) noexcept
        : lock_(std::move(other.lock_)),
          file_lock_(std::exchange(other.file_lock_, nullptr)),
          db_(other.db_) {}
    WriteAccess& operator=(WriteAccess&&) = delete;
    ~WriteAccess() {
      if (file_lock_ != nullptr) file_lock_->Unlock();
    }
    Connection* db() const { return db_; }

   private:
    std::unique_lock<std::mutex> lock_;
    WriterLock* file_lock_;
    Connection* db_;
  };

  StatusOr<std::unique_ptr<Reader>> AcquireReader();
  void ReturnReader(Connection connection);
  // PermissionDenied when read-only; Unavailable when another process writes for too long.
  StatusOr<WriteAccess> AcquireWriter();

  // --- store_write.cc ---
  // The map id and state of an existing session, or NotFound.
  StatusOr<std::pair<int64_t, std::string>> SessionMapAndState(Connection* db, int64_t session_id);
  Status InsertAudit(Connection* db, const AuditEntry& entry);
  // --- store_versions.cc ---
  // Writes a version row, its parents and `content` inside the caller's transaction.
  StatusOr<int64_t> InsertVersion(Connection* db, int64_t map_id, std::optional<int64_t> session_id,
                                  const std::string& kind, const std::vector<int64_t>& parent_ids,
                                  const std::string& description,
                                  const std::string& parameters_json,
                                  const core::VersionContent& content);

  // --- store_read.cc ---
  StatusOr<std::vector<MapSummary>> QueryMapSummaries(Connection* db, std::string_view where_sql,
                                                      const std::function<void(Statement&)>& bind);
  StatusOr<std::vector<SessionRecord>> QuerySessions(Connection* db, std::string_view where_sql,
                                                     int64_t id);
  StatusOr<std::vector<JobRecord>> QueryJobs(Connection* db, std::string_view where_sql,
                                             int64_t id);
  StatusOr<std::vector<TokenRecord>> QueryTokens(Connection* db, std::string_view where_sql,
                                                 const std::function<void(Statement&)>& bind);
  StatusOr<int64_t> ResolveVersion(Connection* db, int64_t map_id,
                                   std::optional<int64_t> version_id);
  // The blob a keyframe column (of a keyframe of `map_id`) names, checked against its hash.
  StatusOr<core::Blob> KeyframeBlob(Connection* db, int64_t map_id, int64_t keyframe_id,
                                    std::string_view column, std::string_view what);

  const std::string path_;
  const SqliteMapStoreOptions options_;
  const ConnectionOptions reader_options_;
  std::mutex writer_mutex_;
  std::optional<Connection> writer_;  // Absent when read-only.
  std::optional<WriterLock> writer_lock_;
  std::mutex readers_mutex_;
  std::vector<Connection> idle_readers_;
};

// Inserts blobs that are not stored yet (content addressing: equal bytes are stored once).
class BlobWriter {
 public:
  static StatusOr<BlobWriter> Create(Connection* db) {
    EXO_ASSIGN_OR_RETURN(
        Statement stmt,
        db->Prepare("INSERT OR IGNORE INTO blobs (hash, codec, size, bytes) VALUES (?, ?, ?, ?)"));
    return BlobWriter(std::move(stmt));
  }
  Status Put(const std::string& hash, std::string_view codec, std::string_view bytes) {
    stmt_.Reset();
    stmt_.Bind(1, hash).Bind(2, codec).Bind(3, static_cast<int64_t>(bytes.size()));
    stmt_.BindBlob(4, bytes);
    return stmt_.Run();
  }

 private:
  explicit BlobWriter(Statement stmt) : stmt_(std::move(stmt)) {}
  Statement stmt_;
};

// Reads one blob row by hash and checks it: NotFound / DataLoss naming `what`.
StatusOr<core::Blob> ReadBlob(Connection* db, const std::string& hash, std::string_view what);

}  // namespace exo::storage::internal

#endif  // EXO_STORAGE_INTERNAL_SQLITE_STORE_H_
