// The versioned map store (DESIGN.md "Map store"): maps (homes), sessions, immutable keyframes,
// content-addressed blobs and immutable versions forming a DAG. Writes go through the MapSink
// interface; reads name a version, defaulting to the map's latest.
#ifndef EXO_STORAGE_MAP_STORE_H_
#define EXO_STORAGE_MAP_STORE_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera_model.h"
#include "core/grid_map.h"
#include "core/map_sink.h"
#include "core/se3.h"
#include "core/status.h"

namespace exo::storage {

enum class ImageKind { kColor, kDepth };

struct MapSummary {
  int64_t id = 0;
  std::string name;
  double created_at_s = 0.0;                 // Unix time.
  std::optional<int64_t> latest_version_id;  // The served version (VersionRecord).
  int32_t version_count = 0;
  int32_t session_count = 0;   // Committed sessions.
  int32_t keyframe_count = 0;  // In the served version.
};

enum class SessionState { kOpen, kCommitted, kAborted };
const char* SessionStateName(SessionState state);  // "open", "committed", "aborted".

struct SessionRecord {
  int64_t id = 0;
  int64_t map_id = 0;
  core::SessionInfo info;
  SessionState state = SessionState::kOpen;
  double created_at_s = 0.0;
  std::optional<double> ended_at_s;
  int32_t keyframe_count = 0;
  int32_t submap_count = 0;
  int64_t imu_sample_count = 0;
  int32_t chunk_count = 0;
  bool purged = false;  // Aborted and its raw data removed by garbage collection.
};

// What a version is, and which one is the home's map.
//  - A session commit writes a "session" version. The map's first one has no parent and *is* the
//    map: its frame is the map frame. Any later one stacks on the served version (its parent) but
//    holds the new session in the session's own odometry frame, unaligned: it is *pending*, a
//    version of its own lineage, kept (a merge reads it, a client may open it by id) and never
//    served as the home's map.
//  - A merge aligns a session (or another version) into a base and writes a "merge" version; a
//    clinician's correction writes an "edit". Both are aligned to the map frame.
// The served version, "latest" wherever a version is not named, is the newest version that is not
// pending. A refused merge leaves it, and everything served from it, as it was.
struct VersionRecord {
  int64_t id = 0;
  int64_t map_id = 0;
  std::optional<int64_t> session_id;  // The session this version added, if any.
  std::string kind;                   // "session", "merge", "edit".
  std::string description;
  std::string parameters_json;
  double created_at_s = 0.0;
  std::vector<int64_t> parent_ids;  // Ascending.
  int32_t keyframe_count = 0;
  int32_t edge_count = 0;
  int32_t room_count = 0;

  // A later session's commit, not aligned to the map until merged (see above).
  bool pending() const { return kind == "session" && !parent_ids.empty(); }
};

struct KeyframeRecord {
  int64_t id = 0;
  int64_t session_id = 0;
  int32_t seq = 0;
  double timestamp_s = 0.0;
  core::SE3 T_world_body;       // In the version that was read.
  core::SE3 T_world_body_odom;  // As recorded by the session.
  core::SE3 T_body_camera;
  core::CameraIntrinsics intrinsics;
  double depth_scale_m = 1e-3;
  bool has_depth = false;
  bool has_features = false;
  bool has_bow = false;
  bool has_submap = false;
  std::vector<float> room_embedding;
  std::vector<core::LabelScore> room_labels;
};

// A graph edge of a version, with the store's keyframe ids beside the references.
struct EdgeRecord {
  core::GraphEdge edge;
  int64_t from_keyframe_id = 0;
  int64_t to_keyframe_id = 0;
};

// Geometry of a stored grid without its cells.
struct GridInfo {
  double resolution_m = 0.0;
  int32_t size_x = 0;
  int32_t size_y = 0;
  Eigen::Vector2d origin_m = Eigen::Vector2d::Zero();
  std::vector<std::string> layers;
};

struct RoomRecord {
  int32_t room_id = 0;
  std::string label;
  int32_t floor = 0;
  std::vector<int64_t> keyframe_ids;  // Ascending.
  std::optional<GridInfo> terrain;    // Present when the room has fused terrain.
};

// A version written directly (merge jobs, clinician edits) rather than by committing a session.
struct VersionWrite {
  std::string kind = "merge";       // "merge" or "edit".
  std::vector<int64_t> parent_ids;  // 1 or 2 versions of the same map.
  std::string description;
  std::string parameters_json = "{}";
  core::VersionContent content;  // Keyframes of committed sessions of the map only.
  // Write only while this is still the map's served version, checked inside the write
  // transaction: an edit or merge made on top of it fails with Aborted (HTTP 409) instead of
  // becoming the latest without a version that landed in between. Unset: no condition.
  std::optional<int64_t> expected_latest_id;
};

enum class JobState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };
const char* JobStateName(JobState state);
StatusOr<JobState> ParseJobState(const std::string& name);

struct JobRecord {
  int64_t id = 0;
  int64_t map_id = 0;
  std::string kind;  // e.g. "merge".
  JobState state = JobState::kQueued;
  std::string parameters_json;
  double progress = 0.0;    // 0..1.
  std::string result_json;  // Empty until finished.
  std::string error;        // Why it failed.
  std::optional<int64_t> result_version_id;
  double created_at_s = 0.0;
  double updated_at_s = 0.0;
};

// A running job records its progress at least every few seconds of work; one whose record has
// not changed for longer than this was left running by a process that died. Default: 120 s.
inline constexpr double kJobStaleAfterS = 120.0;
// Seconds since the job's record last changed (updated_at_s, Unix time).
double SecondsSinceUpdate(const JobRecord& job);
// Running, and its record unchanged for more than stale_after_s.
bool IsAbandoned(const JobRecord& job, double stale_after_s = kJobStaleAfterS);

struct JobUpdate {
  JobState state = JobState::kRunning;
  double progress = 0.0;
  std::string result_json;
  std::string error;
  std::optional<int64_t> result_version_id;
};

struct AuditEntry {
  int64_t id = 0;
  double at_s = 0.0;
  std::string actor;   // Token name, "cli", "store", ...
  std::string action;  // "session.commit", "version.write", "gc", ...
  std::optional<int64_t> map_id;
  std::string details_json = "{}";
};

// A home's patient: the stride and step height (s*, h*) traversability is computed for.
struct PatientProfile {
  double stride_m = 0.20;       // (0, 1] m.
  double step_height_m = 0.20;  // [0.01, 0.5] m.
  double updated_at_s = 0.0;    // Unix time; set by the store.
  std::string updated_by;       // Audit actor of who set it; set by the caller.
};

// Who may call the server (server/auth.h decides what each kind may do).
enum class TokenKind { kDevice, kClinician, kAdmin };
const char* TokenKindName(TokenKind kind);  // "device", "clinician", "admin".
StatusOr<TokenKind> ParseTokenKind(const std::string& name);

struct TokenSpec {
  std::string name;  // Who holds it, e.g. "unit-03" or "dr-lee"; 1-128 characters.
  TokenKind kind = TokenKind::kDevice;
  // Homes it is bound to: exactly one for a device, one or more for a clinician, none for an
  // admin (every home).
  std::vector<std::string> map_names;
  // Lower-case hex SHA-256 of the secret (64 characters): the store never sees the secret.
  std::string secret_hash;
};

struct TokenRecord {
  int64_t id = 0;
  std::string name;
  TokenKind kind = TokenKind::kDevice;
  std::vector<std::string> map_names;  // Ascending.
  double created_at_s = 0.0;
  std::optional<double> revoked_at_s;
};

enum class CheckLevel {
  // SQLite quick_check (b-trees and records, not whether indexes match their tables), foreign
  // keys, the store's invariants, blob count.
  kQuick,
  // As kQuick with SQLite integrity_check instead: also finds broken indexes, which quick_check
  // passes (and which make queries return wrong rows). What `db check` and `serve` run.
  kIntegrity,
  // As kIntegrity, and every blob's hash re-computed (reads every byte).
  kFull,
};
const char* CheckLevelName(CheckLevel level);  // "quick", "integrity", "full".

struct CheckReport {
  std::vector<std::string> problems;  // Empty: the store is sound.
  int64_t blobs_checked = 0;
  bool ok() const { return problems.empty(); }
};

struct GcReport {
  int32_t sessions_purged = 0;  // Aborted sessions whose raw data was removed.
  int64_t blobs_removed = 0;
  int64_t bytes_freed = 0;  // Blob payload bytes removed (the file shrinks on VACUUM).
};

struct StoreStats {
  struct Table {
    std::string name;
    int64_t rows = 0;
    int64_t bytes = 0;  // Pages of the table and its indexes.
  };
  struct Session {
    int64_t id = 0;
    int64_t map_id = 0;
    std::string state;
    int32_t keyframes = 0;
    int64_t bytes = 0;  // Blobs the session referenced first (its own data).
    // Path length through its keyframes' odometry poses: chords, 3% shorter than the walked path
    // on flat-small at 0.3 m spacing, so bytes_per_m errs high (BENCHMARKS.md "Map store").
    double walked_m = 0.0;
  };
  struct Map {
    int64_t id = 0;
    std::string name;
    int32_t sessions = 0;
    int32_t versions = 0;
    int64_t bytes = 0;
    double walked_m = 0.0;
    double bytes_per_m = 0.0;  // 0 when nothing was walked.
  };
  int64_t file_bytes = 0;  // Database plus write-ahead log.
  int64_t blob_count = 0;
  int64_t blob_bytes = 0;
  std::vector<Table> tables;
  std::vector<Map> maps;
  std::vector<Session> sessions;
};

// Thread-safe: any number of concurrent readers; writes are serialised on one writer connection.
class MapStore : public core::MapSink {
 public:
  // --- Maps, sessions and versions ---------------------------------------------------------------
  virtual StatusOr<std::vector<MapSummary>> ListMaps() = 0;
  virtual StatusOr<MapSummary> GetMap(int64_t map_id) = 0;
  virtual StatusOr<MapSummary> FindMap(const std::string& name) = 0;

  virtual StatusOr<std::vector<SessionRecord>> ListSessions(int64_t map_id) = 0;
  virtual StatusOr<SessionRecord> GetSession(int64_t session_id) = 0;
  // Chunk ids already stored for a session, in the order they were written (resumable uploads).
  virtual StatusOr<std::vector<std::string>> ListChunkIds(int64_t session_id) = 0;
  // All IMU samples of a session, in time order.
  virtual StatusOr<std::vector<core::ImuSample>> GetSessionImu(int64_t session_id) = 0;

  // Writes a version that is not a session commit (a merge or an edit). Atomic.
  virtual StatusOr<int64_t> WriteVersion(int64_t map_id, const VersionWrite& write) = 0;

  // Versions of a map, oldest first.
  virtual StatusOr<std::vector<VersionRecord>> ListVersions(int64_t map_id) = 0;
  // nullopt = the map's served version (the newest not pending, see VersionRecord). NotFound when
  // the map has none or the id is not its.
  virtual StatusOr<VersionRecord> GetVersion(int64_t map_id, std::optional<int64_t> version_id) = 0;

  // --- A version's content (nullopt = latest) ----------------------------------------------------
  // Keyframes of a version, ordered by session then seq (= time order within a session).
  virtual StatusOr<std::vector<KeyframeRecord>> ListKeyframes(
      int64_t map_id, std::optional<int64_t> version_id) = 0;
  virtual StatusOr<std::vector<EdgeRecord>> ListEdges(int64_t map_id,
                                                      std::optional<int64_t> version_id) = 0;
  virtual StatusOr<std::vector<RoomRecord>> ListRooms(int64_t map_id,
                                                      std::optional<int64_t> version_id) = 0;
  virtual StatusOr<core::GridMap> GetRoomTerrain(int64_t map_id, std::optional<int64_t> version_id,
                                                 int32_t room_id) = 0;

  // --- Keyframe payloads (any session of the map, committed or not) -----------------------------
  // Every payload is checked against its content hash: a mismatch is DataLoss.
  virtual StatusOr<core::EncodedImage> GetKeyframeImage(int64_t map_id, int64_t keyframe_id,
                                                        ImageKind kind) = 0;
  virtual StatusOr<core::Blob> GetKeyframeFeatures(int64_t map_id, int64_t keyframe_id) = 0;
  virtual StatusOr<core::Blob> GetKeyframeBow(int64_t map_id, int64_t keyframe_id) = 0;
  virtual StatusOr<core::GridMap> GetSubmap(int64_t map_id, int64_t keyframe_id) = 0;

  // --- Jobs and audit ----------------------------------------------------------------------------
  virtual StatusOr<int64_t> CreateJob(int64_t map_id, const std::string& kind,
                                      const std::string& parameters_json) = 0;
  // A finished job (succeeded, failed, cancelled) cannot change any more.
  virtual Status UpdateJob(int64_t job_id, const JobUpdate& update) = 0;
  virtual StatusOr<JobRecord> GetJob(int64_t job_id) = 0;
  virtual StatusOr<std::vector<JobRecord>> ListJobs(int64_t map_id) = 0;

  // The store records its own state changes (commits, versions, jobs, gc) with actor
  // SqliteMapStoreOptions::actor; callers add what only they know (who asked, from where).
  virtual Status AppendAudit(const AuditEntry& entry) = 0;
  // Newest first; map_id nullopt = all maps.
  virtual StatusOr<std::vector<AuditEntry>> ListAudit(std::optional<int64_t> map_id, int limit) = 0;

  // --- Patient profiles
  // --------------------------------------------------------------------------- NotFound when the
  // map has none yet (or the map does not exist).
  virtual StatusOr<PatientProfile> GetPatientProfile(int64_t map_id) = 0;
  // Sets (replaces) the map's profile and audits it; InvalidArgument naming the value out of range.
  virtual Status SetPatientProfile(int64_t map_id, const PatientProfile& profile) = 0;

  // --- Access tokens ---------------------------------------------------------------------------
  // AlreadyExists when the hash is taken; InvalidArgument for a spec that breaks the rules above.
  virtual StatusOr<TokenRecord> CreateToken(const TokenSpec& spec) = 0;
  // The token with this secret hash, revoked or not; NotFound when there is none.
  virtual StatusOr<TokenRecord> FindToken(const std::string& secret_hash) = 0;
  virtual StatusOr<std::vector<TokenRecord>> ListTokens() = 0;  // By id.
  // Revoking twice is a no-op; NotFound when the id does not exist.
  virtual Status RevokeToken(int64_t token_id) = 0;

  // --- Operations --------------------------------------------------------------------------------
  virtual StatusOr<CheckReport> Check(CheckLevel level) = 0;
  // Removes the raw data of aborted sessions and every blob no session or version references.
  // Safe while readers and writers use the store: it runs as one write transaction.
  virtual StatusOr<GcReport> CollectGarbage() = 0;
  // Writes a consistent copy to `destination` (must not exist) while writers go on, then opens
  // the copy and checks it.
  virtual Status Backup(const std::string& destination) = 0;
  virtual StatusOr<StoreStats> Stats() = 0;
};

struct SqliteMapStoreOptions {
  // Open an existing store without writing to it (no migration; writes fail). Default: false.
  bool read_only = false;
  int busy_timeout_ms = 5000;      // Default: 5 s.
  int max_reader_connections = 8;  // Reader connections kept open. Default: 8.
  // Run PRAGMA quick_check when opening, so a damaged file is refused up front (reads the whole
  // file once). Default: true.
  bool check_on_open = true;
  std::string actor = "store";  // Actor of the audit rows the store writes itself.
  std::string vfs;              // SQLite VFS; empty = default. Fault-injection tests set it.
};

// The schema version this build reads and writes (PRAGMA user_version of a current store).
int CurrentSchemaVersion();

// Opens (creating and migrating when needed) the SQLite store at `path`: WAL, synchronous=FULL,
// foreign keys on, defensive mode. Fails naming the path when it is not a map store, and with
// DataLoss when it is damaged.
StatusOr<std::unique_ptr<MapStore>> OpenSqliteMapStore(const std::string& path,
                                                       const SqliteMapStoreOptions& options = {});

// A store that lives in memory only, for fast tests: the same SQLite implementation on SQLite's
// memdb VFS (no file, no fsync, rollback journal instead of WAL). Each call makes a new store.
StatusOr<std::unique_ptr<MapStore>> OpenInMemoryMapStore();

}  // namespace exo::storage

#endif  // EXO_STORAGE_MAP_STORE_H_
