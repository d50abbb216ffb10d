#include "storage/internal/schema.h"

namespace exo::storage::internal {

const std::vector<Migration>& SchemaMigrations() {
  static const std::vector<Migration> migrations = {
      {1, "maps, sessions, keyframes, content-addressed blobs, versions with a parent DAG",
       R"sql(
PRAGMA application_id = 1163415379;  -- 0x45584F53, "EXOS": marks the file as a map store.

CREATE TABLE maps (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE CHECK (length(name) BETWEEN 1 AND 200),
  created_at REAL NOT NULL
);

-- Content-addressed payloads: images, depth, later grid layers and feature arrays.
CREATE TABLE blobs (
  hash TEXT PRIMARY KEY,              -- SHA-256 of bytes, lower-case hex.
  codec TEXT NOT NULL,                -- "jpeg", "png16", ...
  size INTEGER NOT NULL,
  bytes BLOB NOT NULL
);

CREATE TABLE sessions (
  id INTEGER PRIMARY KEY,
  map_id INTEGER NOT NULL REFERENCES maps(id),
  device TEXT NOT NULL,
  source TEXT NOT NULL,
  sensor_config TEXT NOT NULL,        -- JSON.
  pose_source TEXT NOT NULL,
  start_time_s REAL NOT NULL,
  created_at REAL NOT NULL,
  ended_at REAL,
  state TEXT NOT NULL CHECK (state IN ('open', 'committed', 'aborted'))
);
CREATE INDEX sessions_by_map ON sessions(map_id);

-- Immutable once written.
CREATE TABLE keyframes (
  id INTEGER PRIMARY KEY,
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  seq INTEGER NOT NULL,
  timestamp_s REAL NOT NULL,
  tx REAL NOT NULL, ty REAL NOT NULL, tz REAL NOT NULL,               -- T_world_body (odometry)
  qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL, qw REAL NOT NULL,
  camera TEXT NOT NULL,               -- JSON: intrinsics, T_body_camera, depth_scale_m.
  color_blob TEXT NOT NULL REFERENCES blobs(hash),
  depth_blob TEXT REFERENCES blobs(hash),
  UNIQUE (session_id, seq)
);

CREATE TABLE versions (
  id INTEGER PRIMARY KEY,
  map_id INTEGER NOT NULL REFERENCES maps(id),
  session_id INTEGER REFERENCES sessions(id),   -- The session this version adds, if any.
  kind TEXT NOT NULL CHECK (kind IN ('session', 'merge', 'edit')),
  description TEXT NOT NULL,
  parameters TEXT NOT NULL,           -- JSON.
  created_at REAL NOT NULL
);
CREATE INDEX versions_by_map ON versions(map_id);

CREATE TABLE version_parents (
  version_id INTEGER NOT NULL REFERENCES versions(id),
  parent_id INTEGER NOT NULL REFERENCES versions(id),
  PRIMARY KEY (version_id, parent_id)
) WITHOUT ROWID;

-- The keyframes a version holds, at that version's (optimised) poses T_world_body.
CREATE TABLE version_keyframes (
  version_id INTEGER NOT NULL REFERENCES versions(id),
  keyframe_id INTEGER NOT NULL REFERENCES keyframes(id),
  tx REAL NOT NULL, ty REAL NOT NULL, tz REAL NOT NULL,
  qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL, qw REAL NOT NULL,
  PRIMARY KEY (version_id, keyframe_id)
) WITHOUT ROWID;
)sql"},
      {2,
       "keyframe features, BoW and room labels; idempotent session chunks; submaps; session IMU; "
       "version graph edges and rooms; jobs; audit log",
       R"sql(
ALTER TABLE keyframes ADD COLUMN features_blob TEXT REFERENCES blobs(hash);
ALTER TABLE keyframes ADD COLUMN bow_blob TEXT REFERENCES blobs(hash);
ALTER TABLE keyframes ADD COLUMN room_embedding BLOB;  -- float32 little-endian, may be NULL.
ALTER TABLE keyframes ADD COLUMN room_labels TEXT;     -- JSON [[label, score], ...], may be NULL.
-- Garbage collection looks blobs up by the columns that reference them.
CREATE INDEX keyframes_by_color_blob ON keyframes(color_blob);
CREATE INDEX keyframes_by_depth_blob ON keyframes(depth_blob);
CREATE INDEX keyframes_by_features_blob ON keyframes(features_blob);
CREATE INDEX keyframes_by_bow_blob ON keyframes(bow_blob);
CREATE INDEX version_keyframes_by_keyframe ON version_keyframes(keyframe_id);

-- Chunks already stored, so a resent chunk is recognised (idempotent uploads).
CREATE TABLE session_chunks (
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  chunk_id TEXT NOT NULL CHECK (length(chunk_id) BETWEEN 1 AND 128),
  digest TEXT NOT NULL,               -- SHA-256 over the chunk's canonical content.
  keyframe_count INTEGER NOT NULL,
  submap_count INTEGER NOT NULL,
  imu_count INTEGER NOT NULL,
  created_at REAL NOT NULL,
  PRIMARY KEY (session_id, chunk_id)
) WITHOUT ROWID;

-- A keyframe's local terrain map (core::GridMap encoded as one blob), in its body frame.
CREATE TABLE submaps (
  keyframe_id INTEGER PRIMARY KEY REFERENCES keyframes(id),
  grid_blob TEXT NOT NULL REFERENCES blobs(hash)
);
CREATE INDEX submaps_by_blob ON submaps(grid_blob);

CREATE TABLE session_imu (
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  first_time_s REAL NOT NULL,
  last_time_s REAL NOT NULL,
  sample_count INTEGER NOT NULL,
  imu_blob TEXT NOT NULL REFERENCES blobs(hash),
  PRIMARY KEY (session_id, first_time_s)
) WITHOUT ROWID;
CREATE INDEX session_imu_by_blob ON session_imu(imu_blob);

CREATE TABLE version_edges (
  version_id INTEGER NOT NULL REFERENCES versions(id),
  ordinal INTEGER NOT NULL,
  kind TEXT NOT NULL CHECK (kind IN ('odometry', 'loop', 'inter_session')),
  from_keyframe INTEGER NOT NULL REFERENCES keyframes(id),
  to_keyframe INTEGER NOT NULL REFERENCES keyframes(id),
  tx REAL NOT NULL, ty REAL NOT NULL, tz REAL NOT NULL,               -- T_from_to
  qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL, qw REAL NOT NULL,
  information BLOB NOT NULL,          -- 36 float64 little-endian, row-major.
  PRIMARY KEY (version_id, ordinal)
) WITHOUT ROWID;

CREATE TABLE version_rooms (
  version_id INTEGER NOT NULL REFERENCES versions(id),
  room_id INTEGER NOT NULL,
  label TEXT NOT NULL,
  floor INTEGER NOT NULL,
  terrain_blob TEXT REFERENCES blobs(hash),   -- Fused terrain in the map frame, may be NULL.
  terrain_info TEXT,                          -- JSON: resolution, size, origin, layers.
  PRIMARY KEY (version_id, room_id)
) WITHOUT ROWID;
CREATE INDEX version_rooms_by_blob ON version_rooms(terrain_blob);

CREATE TABLE version_room_keyframes (
  version_id INTEGER NOT NULL,
  room_id INTEGER NOT NULL,
  keyframe_id INTEGER NOT NULL REFERENCES keyframes(id),
  PRIMARY KEY (version_id, room_id, keyframe_id),
  FOREIGN KEY (version_id, room_id) REFERENCES version_rooms(version_id, room_id)
) WITHOUT ROWID;

CREATE TABLE jobs (
  id INTEGER PRIMARY KEY,
  map_id INTEGER NOT NULL REFERENCES maps(id),
  kind TEXT NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
  parameters TEXT NOT NULL,           -- JSON.
  progress REAL NOT NULL DEFAULT 0,   -- 0..1.
  result TEXT,                        -- JSON, when finished.
  error TEXT,                         -- Why it failed.
  result_version_id INTEGER REFERENCES versions(id),
  created_at REAL NOT NULL,
  updated_at REAL NOT NULL
);
CREATE INDEX jobs_by_map ON jobs(map_id);

-- Who changed what. Rows are only ever appended; map_id is not a foreign key so that the log
-- outlives what it describes.
CREATE TABLE audit (
  id INTEGER PRIMARY KEY,
  at REAL NOT NULL,
  actor TEXT NOT NULL,
  action TEXT NOT NULL,
  map_id INTEGER,
  details TEXT NOT NULL               -- JSON.
);
CREATE INDEX audit_by_map ON audit(map_id, id);
)sql"},
      {3, "access tokens (hashed) and the homes they are bound to",
       R"sql(
-- Bearer tokens of the server. Only a hash of the secret is kept; the secret is shown once.
CREATE TABLE tokens (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL CHECK (length(name) BETWEEN 1 AND 128),
  kind TEXT NOT NULL CHECK (kind IN ('device', 'clinician', 'admin')),
  secret_hash TEXT NOT NULL UNIQUE,
  created_at REAL NOT NULL,
  revoked_at REAL
);
-- The homes (map names, so a device can be enrolled before its first upload creates the map) a
-- device or clinician token may use. Admin tokens have none: they may use every map.
CREATE TABLE token_maps (
  token_id INTEGER NOT NULL REFERENCES tokens(id),
  map_name TEXT NOT NULL,
  PRIMARY KEY (token_id, map_name)
) WITHOUT ROWID;
)sql"},
      {4, "patient profiles: each home's stride and step height, set by its clinicians",
       R"sql(
-- The patient of a home (one per map): what the exoskeleton can step over, which traversability
-- and the accessibility report use. Absent until a clinician sets it.
CREATE TABLE patient_profiles (
  map_id INTEGER PRIMARY KEY REFERENCES maps(id),
  stride_m REAL NOT NULL CHECK (stride_m > 0 AND stride_m <= 1),
  step_height_m REAL NOT NULL CHECK (step_height_m >= 0.01 AND step_height_m <= 0.5),
  updated_at REAL NOT NULL,
  updated_by TEXT NOT NULL
);
)sql"},
  };
  return migrations;
}

int LatestSchemaVersion() { return SchemaMigrations().back().to_version; }

Status Migrate(Connection* connection) { return Migrate(connection, SchemaMigrations()); }

Status Migrate(Connection* connection, const std::vector<Migration>& migrations) {
  const int latest = migrations.empty() ? 0 : migrations.back().to_version;
  EXO_ASSIGN_OR_RETURN(int64_t current, connection->PragmaInt("user_version"));
  if (current < 0) {
    return DataLossError("map store '" + connection->path() + "' has schema version " +
                         std::to_string(current) + ": the header is corrupt");
  }
  if (current > latest) {
    return FailedPreconditionError("map store '" + connection->path() + "' has schema version " +
                                   std::to_string(current) + ", newer than this build supports (" +
                                   std::to_string(latest) + "); upgrade exosense");
  }
  for (const Migration& migration : migrations) {
    if (migration.to_version <= current) continue;
    if (migration.to_version != current + 1) {
      return InternalError("migrations are not consecutive at version " +
                           std::to_string(migration.to_version));
    }
    EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(connection));
    // Re-read inside the write lock: another process may have migrated meanwhile.
    EXO_ASSIGN_OR_RETURN(int64_t locked_version, connection->PragmaInt("user_version"));
    if (locked_version >= migration.to_version) {
      current = locked_version;
      continue;
    }
    Status status = connection->Exec(migration.sql);
    if (!status.ok()) {
      return status.WithContext("migration to schema version " +
                                std::to_string(migration.to_version) + " (" + migration.name + ")");
    }
    EXO_RETURN_IF_ERROR(
        connection->Exec("PRAGMA user_version = " + std::to_string(migration.to_version)));
    EXO_RETURN_IF_ERROR(transaction.Commit());
    current = migration.to_version;
  }
  return Status::Ok();
}

}  // namespace exo::storage::internal
