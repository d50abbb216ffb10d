// MapStore writes of sessions: begin, their chunks, abort; and the audit log. Versions (a session's
// commit, a merge's result) are in store_versions.cc. Every public write validates its input
// first, then runs as one BEGIN IMMEDIATE transaction on the writer connection, so a failure
// leaves the store exactly as it was.
#include <cmath>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>

#include "core/json_forms.h"
#include "storage/internal/blob_hash.h"
#include "storage/internal/payload_codec.h"
#include "storage/internal/sqlite_store.h"

namespace exo::storage::internal {
namespace {

constexpr size_t kMaxChunkIdLength = 128;
constexpr size_t kMaxEmbeddingSize = 4096;
constexpr size_t kMaxLabels = 256;
constexpr size_t kMaxKeyframesPerChunk = 10000;

Status ValidateChunkId(const std::string& id) {
  if (id.empty() || id.size() > kMaxChunkIdLength) {
    return InvalidArgumentError("chunk id must be 1 to " + std::to_string(kMaxChunkIdLength) +
                                " characters, got " + std::to_string(id.size()));
  }
  for (unsigned char c : id) {
    if (c < 0x21 || c > 0x7e) {
      return InvalidArgumentError("chunk id must be printable ASCII without spaces");
    }
  }
  return Status::Ok();
}

Status ValidateKeyframe(const core::KeyframeData& kf) {
  const std::string where = "keyframe seq " + std::to_string(kf.seq);
  if (kf.seq < 0) return InvalidArgumentError(where + ": seq must be >= 0");
  if (!std::isfinite(kf.timestamp_s)) return InvalidArgumentError(where + ": timestamp not finite");
  if (!core::IsFinite(kf.T_world_body) || !core::IsFinite(kf.T_body_camera)) {
    return InvalidArgumentError(where + ": pose is not finite");
  }
  EXO_RETURN_IF_ERROR(kf.intrinsics.Validate().WithContext(where));
  if (kf.color.codec != "jpeg" || kf.color.bytes.empty()) {
    return InvalidArgumentError(where + ": colour image must be non-empty JPEG");
  }
  if (!kf.depth.bytes.empty() && kf.depth.codec != "png16" && kf.depth.codec != "depth-vst16") {
    return InvalidArgumentError(where + ": depth image must be png16 or depth-vst16, got '" +
                                kf.depth.codec + "'");
  }
  if (!(kf.depth_scale_m > 0.0) || !std::isfinite(kf.depth_scale_m)) {
    return InvalidArgumentError(where + ": depth_scale_m must be > 0");
  }
  for (const core::Blob* blob : {&kf.features, &kf.bow}) {
    if (!blob->bytes.empty() && blob->codec.empty()) {
      return InvalidArgumentError(where + ": features and BoW payloads need a codec name");
    }
  }
  if (kf.room_embedding.size() > kMaxEmbeddingSize) {
    return InvalidArgumentError(where + ": room embedding longer than " +
                                std::to_string(kMaxEmbeddingSize));
  }
  for (float v : kf.room_embedding) {
    if (!std::isfinite(v)) return InvalidArgumentError(where + ": room embedding not finite");
  }
  if (kf.room_labels.size() > kMaxLabels) {
    return InvalidArgumentError(where + ": more than " + std::to_string(kMaxLabels) +
                                " room labels");
  }
  for (const core::LabelScore& label : kf.room_labels) {
    if (label.label.empty() || label.label.size() > 64 || !std::isfinite(label.score)) {
      return InvalidArgumentError(where + ": room labels need a 1-64 character name and a " +
                                  "finite score");
    }
  }
  return Status::Ok();
}

Status ValidateChunk(const core::SessionChunk& chunk) {
  EXO_RETURN_IF_ERROR(ValidateChunkId(chunk.chunk_id));
  const std::string where = "chunk '" + chunk.chunk_id + "'";
  if (chunk.keyframes.size() > kMaxKeyframesPerChunk) {
    return InvalidArgumentError(where + ": more than " + std::to_string(kMaxKeyframesPerChunk) +
                                " keyframes");
  }
  std::set<int32_t> seqs;
  for (const core::KeyframeData& kf : chunk.keyframes) {
    EXO_RETURN_IF_ERROR(ValidateKeyframe(kf).WithContext(where));
    if (!seqs.insert(kf.seq).second) {
      return InvalidArgumentError(where + ": keyframe seq " + std::to_string(kf.seq) +
                                  " appears twice");
    }
  }
  std::set<int32_t> submap_seqs;
  for (const core::SubmapData& submap : chunk.submaps) {
    if (!submap_seqs.insert(submap.keyframe_seq).second) {
      return InvalidArgumentError(where + ": two submaps for keyframe seq " +
                                  std::to_string(submap.keyframe_seq));
    }
    EXO_RETURN_IF_ERROR(ValidateGrid(submap.grid)
                            .WithContext(where + ", submap of keyframe seq " +
                                         std::to_string(submap.keyframe_seq)));
  }
  double last = -std::numeric_limits<double>::infinity();
  for (const core::ImuSample& s : chunk.imu) {
    if (!std::isfinite(s.timestamp_s) || !s.gyro_rad_s.allFinite() || !s.accel_m_s2.allFinite()) {
      return InvalidArgumentError(where + ": IMU sample is not finite");
    }
    if (!(s.timestamp_s > last)) {
      return InvalidArgumentError(where + ": IMU timestamps must increase");
    }
    last = s.timestamp_s;
  }
  if (chunk.keyframes.empty() && chunk.submaps.empty() && chunk.imu.empty()) {
    return InvalidArgumentError(where + " is empty");
  }
  return Status::Ok();
}

// The keyframe's camera column: intrinsics (core/json_forms.h) plus extrinsics and depth scale.
std::string CameraJson(const core::KeyframeData& kf) {
  nlohmann::json j = core::IntrinsicsToJson(kf.intrinsics);
  j["T_body_camera"] = core::PoseToJson(kf.T_body_camera);
  j["depth_scale_m"] = kf.depth_scale_m;
  return j.dump();
}

std::string LabelsJson(const std::vector<core::LabelScore>& labels) {
  nlohmann::json j = nlohmann::json::array();
  for (const core::LabelScore& label : labels) j.push_back({label.label, label.score});
  return j.dump();
}

// A chunk after validation, with its payloads hashed (outside the writer lock: hashing is the
// expensive part of a write).
struct PreparedChunk {
  struct Keyframe {
    std::string color, depth, features, bow;  // Blob hashes; empty = none.
    std::string camera_json;
  };
  std::vector<Keyframe> keyframes;
  std::vector<std::pair<int32_t, core::Blob>> submaps;  // (keyframe seq, encoded grid)
  std::vector<std::string> submap_hashes;
  core::Blob imu;
  std::string imu_hash;
  std::string digest;  // Over everything above: equal digests = the same chunk.
};

std::string HashOrEmpty(const std::string& bytes) {
  return bytes.empty() ? std::string() : Sha256Hex(bytes);
}

PreparedChunk PrepareChunk(const core::SessionChunk& chunk) {
  PreparedChunk prepared;
  nlohmann::json canonical = nlohmann::json::array();
  for (const core::KeyframeData& kf : chunk.keyframes) {
    PreparedChunk::Keyframe k{Sha256Hex(kf.color.bytes), HashOrEmpty(kf.depth.bytes),
                              HashOrEmpty(kf.features.bytes), HashOrEmpty(kf.bow.bytes),
                              CameraJson(kf)};
    canonical.push_back({kf.seq, kf.timestamp_s, core::PoseToJson(kf.T_world_body), k.camera_json,
                         k.color, k.depth, k.features, kf.features.codec, k.bow, kf.bow.codec,
                         Sha256Hex(EncodeFloats(kf.room_embedding)), LabelsJson(kf.room_labels)});
    prepared.keyframes.push_back(std::move(k));
  }
  for (const core::SubmapData& submap : chunk.submaps) {
    core::Blob blob = EncodeGrid(submap.grid, GridCodec::kQuantised);
    prepared.submap_hashes.push_back(Sha256Hex(blob.bytes));
    canonical.push_back({"submap", submap.keyframe_seq, prepared.submap_hashes.back()});
    prepared.submaps.emplace_back(submap.keyframe_seq, std::move(blob));
  }
  if (!chunk.imu.empty()) {
    prepared.imu = EncodeImu(chunk.imu);
    prepared.imu_hash = Sha256Hex(prepared.imu.bytes);
    canonical.push_back({"imu", prepared.imu_hash});
  }
  prepared.digest = Sha256Hex(canonical.dump());
  return prepared;
}

// The chunk's keyframes, their blobs content-addressed; a seq already in the session is refused.
Status InsertKeyframes(Connection* db, BlobWriter* blobs, int64_t session_id,
                       const core::SessionChunk& chunk, const PreparedChunk& prepared,
                       const std::string& where) {
  EXO_ASSIGN_OR_RETURN(
      Statement insert,
      db->Prepare("INSERT INTO keyframes (session_id, seq, timestamp_s, tx, ty, tz, qx, qy, qz, "
                  "qw, camera, color_blob, depth_blob, features_blob, bow_blob, room_embedding, "
                  "room_labels) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"));
  EXO_ASSIGN_OR_RETURN(Statement find_keyframe,
                       db->Prepare("SELECT id FROM keyframes WHERE session_id = ? AND seq = ?"));
  for (size_t i = 0; i < chunk.keyframes.size(); ++i) {
    const core::KeyframeData& kf = chunk.keyframes[i];
    const PreparedChunk::Keyframe& k = prepared.keyframes[i];
    find_keyframe.Reset();
    find_keyframe.Bind(1, session_id).Bind(2, kf.seq);
    EXO_ASSIGN_OR_RETURN(bool duplicate, find_keyframe.Step());
    if (duplicate) {
      return AlreadyExistsError(where + ": keyframe seq " + std::to_string(kf.seq) +
                                " is already in the session");
    }
    EXO_RETURN_IF_ERROR(blobs->Put(k.color, kf.color.codec, kf.color.bytes));
    if (!k.depth.empty()) EXO_RETURN_IF_ERROR(blobs->Put(k.depth, kf.depth.codec, kf.depth.bytes));
    if (!k.features.empty()) {
      EXO_RETURN_IF_ERROR(blobs->Put(k.features, kf.features.codec, kf.features.bytes));
    }
    if (!k.bow.empty()) EXO_RETURN_IF_ERROR(blobs->Put(k.bow, kf.bow.codec, kf.bow.bytes));
    insert.Reset();
    insert.Bind(1, session_id).Bind(2, kf.seq).Bind(3, kf.timestamp_s);
    BindPose(insert, 4, kf.T_world_body);
    insert.Bind(11, k.camera_json).Bind(12, k.color);
    BindOptionalText(insert, 13, k.depth);
    BindOptionalText(insert, 14, k.features);
    BindOptionalText(insert, 15, k.bow);
    if (kf.room_embedding.empty()) {
      insert.BindNull(16);
    } else {
      insert.BindBlob(16, EncodeFloats(kf.room_embedding));
    }
    if (kf.room_labels.empty()) {
      insert.BindNull(17);
    } else {
      insert.Bind(17, LabelsJson(kf.room_labels));
    }
    EXO_RETURN_IF_ERROR(insert.Run());
  }
  return Status::Ok();
}

// The chunk's submaps, each on a keyframe of the session that has none yet.
Status InsertSubmaps(Connection* db, BlobWriter* blobs, int64_t session_id,
                     const PreparedChunk& prepared, const std::string& where) {
  EXO_ASSIGN_OR_RETURN(Statement find_keyframe,
                       db->Prepare("SELECT id FROM keyframes WHERE session_id = ? AND seq = ?"));
  EXO_ASSIGN_OR_RETURN(Statement insert_submap,
                       db->Prepare("INSERT INTO submaps (keyframe_id, grid_blob) VALUES (?, ?)"));
  for (size_t i = 0; i < prepared.submaps.size(); ++i) {
    const auto& [seq, blob] = prepared.submaps[i];
    find_keyframe.Reset();
    find_keyframe.Bind(1, session_id).Bind(2, seq);
    EXO_ASSIGN_OR_RETURN(bool found, find_keyframe.Step());
    if (!found) {
      return InvalidArgumentError(where + ": submap names keyframe seq " + std::to_string(seq) +
                                  ", which is not in the session");
    }
    const int64_t keyframe_id = find_keyframe.ColumnInt(0);
    EXO_RETURN_IF_ERROR(blobs->Put(prepared.submap_hashes[i], blob.codec, blob.bytes));
    insert_submap.Reset();
    insert_submap.Bind(1, keyframe_id).Bind(2, prepared.submap_hashes[i]);
    Status status = insert_submap.Run();
    if (status.code() == StatusCode::kFailedPrecondition) {
      return AlreadyExistsError(where + ": keyframe seq " + std::to_string(seq) +
                                " already has a submap");
    }
    EXO_RETURN_IF_ERROR(status);
  }
  return Status::Ok();
}

// The chunk's IMU samples (one blob), after the session's last stored sample.
Status InsertImu(Connection* db, BlobWriter* blobs, int64_t session_id,
                 const core::SessionChunk& chunk, const PreparedChunk& prepared,
                 const std::string& where) {
  EXO_ASSIGN_OR_RETURN(Statement last, db->Prepare("SELECT max(last_time_s) FROM session_imu WHERE "
                                                   "session_id = ?"));
  last.Bind(1, session_id);
  EXO_ASSIGN_OR_RETURN(bool row, last.Step());
  if (row && !last.IsNull(0) && !(chunk.imu.front().timestamp_s > last.ColumnDouble(0))) {
    return InvalidArgumentError(where +
                                ": IMU samples start at or before the session's last "
                                "stored sample");
  }
  EXO_RETURN_IF_ERROR(blobs->Put(prepared.imu_hash, prepared.imu.codec, prepared.imu.bytes));
  EXO_RETURN_IF_ERROR(
      db->Run("INSERT INTO session_imu (session_id, first_time_s, last_time_s, sample_count, "
              "imu_blob) VALUES (?, ?, ?, ?, ?)",
              session_id, chunk.imu.front().timestamp_s, chunk.imu.back().timestamp_s,
              static_cast<int64_t>(chunk.imu.size()), prepared.imu_hash));
  return Status::Ok();
}

}  // namespace

StatusOr<std::pair<int64_t, std::string>> SqliteMapStore::SessionMapAndState(Connection* db,
                                                                             int64_t session_id) {
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       db->Prepare("SELECT map_id, state FROM sessions WHERE id = ?"));
  stmt.Bind(1, session_id);
  EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
  if (!row) return NotFoundError("session " + std::to_string(session_id) + " does not exist");
  return std::make_pair(stmt.ColumnInt(0), stmt.ColumnText(1));
}

Status SqliteMapStore::InsertAudit(Connection* db, const AuditEntry& entry) {
  return db->Run("INSERT INTO audit (at, actor, action, map_id, details) VALUES (?, ?, ?, ?, ?)",
                 entry.at_s > 0.0 ? entry.at_s : NowUnixSeconds(),
                 entry.actor.empty() ? options_.actor : entry.actor, entry.action, entry.map_id,
                 entry.details_json.empty() ? std::string("{}") : entry.details_json);
}

StatusOr<int64_t> SqliteMapStore::BeginSession(const std::string& map_name,
                                               const core::SessionInfo& info) {
  EXO_RETURN_IF_ERROR(ValidateMapName(map_name));
  if (!std::isfinite(info.start_time_s)) {
    return InvalidArgumentError("session start time is not finite");
  }
  const std::string sensor_config = info.sensor_config.empty() ? "{}" : info.sensor_config;
  EXO_RETURN_IF_ERROR(ValidateJson(sensor_config, "session sensor_config"));
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  const double now = NowUnixSeconds();
  EXO_RETURN_IF_ERROR(
      db->Run("INSERT OR IGNORE INTO maps (name, created_at) VALUES (?, ?)", map_name, now));
  EXO_ASSIGN_OR_RETURN(Statement find, db->Prepare("SELECT id FROM maps WHERE name = ?"));
  find.Bind(1, map_name);
  EXO_ASSIGN_OR_RETURN(bool found, find.Step());
  if (!found) return InternalError("map '" + map_name + "' vanished inside a transaction");
  const int64_t map_id = find.ColumnInt(0);
  EXO_RETURN_IF_ERROR(db->Run(
      "INSERT INTO sessions (map_id, device, source, sensor_config, pose_source, "
      "start_time_s, created_at, state) VALUES (?, ?, ?, ?, ?, ?, ?, 'open')",
      map_id, info.device, info.source, sensor_config, info.pose_source, info.start_time_s, now));
  const int64_t session_id = db->LastInsertRowId();
  EXO_RETURN_IF_ERROR(InsertAudit(
      db, {.action = "session.begin",
           .map_id = map_id,
           .details_json =
               nlohmann::json{{"session_id", session_id}, {"device", info.device}}.dump()}));
  EXO_RETURN_IF_ERROR(transaction.Commit());
  return session_id;
}

Status SqliteMapStore::AppendChunk(int64_t session_id, const core::SessionChunk& chunk) {
  EXO_RETURN_IF_ERROR(ValidateChunk(chunk));
  const PreparedChunk prepared = PrepareChunk(chunk);
  const std::string where =
      "chunk '" + chunk.chunk_id + "' of session " + std::to_string(session_id);

  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_ASSIGN_OR_RETURN(auto map_and_state, SessionMapAndState(db, session_id));
  // A resent chunk: the same content is acknowledged again (even after the session ended),
  // different content under the same id is refused.
  EXO_ASSIGN_OR_RETURN(
      Statement existing,
      db->Prepare("SELECT digest FROM session_chunks WHERE session_id = ? AND chunk_id = ?"));
  existing.Bind(1, session_id).Bind(2, chunk.chunk_id);
  EXO_ASSIGN_OR_RETURN(bool stored, existing.Step());
  if (stored) {
    if (existing.ColumnText(0) == prepared.digest) return Status::Ok();
    return AlreadyExistsError(where + " was already stored with different content");
  }
  if (map_and_state.second != "open") {
    return FailedPreconditionError("session " + std::to_string(session_id) + " is " +
                                   map_and_state.second +
                                   "; chunks can only be added while it is open");
  }

  EXO_ASSIGN_OR_RETURN(BlobWriter blobs, BlobWriter::Create(db));
  EXO_RETURN_IF_ERROR(InsertKeyframes(db, &blobs, session_id, chunk, prepared, where));
  EXO_RETURN_IF_ERROR(InsertSubmaps(db, &blobs, session_id, prepared, where));
  if (!chunk.imu.empty()) {
    EXO_RETURN_IF_ERROR(InsertImu(db, &blobs, session_id, chunk, prepared, where));
  }
  EXO_RETURN_IF_ERROR(db->Run(
      "INSERT INTO session_chunks (session_id, chunk_id, digest, keyframe_count, "
      "submap_count, imu_count, created_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
      session_id, chunk.chunk_id, prepared.digest, static_cast<int64_t>(chunk.keyframes.size()),
      static_cast<int64_t>(chunk.submaps.size()), static_cast<int64_t>(chunk.imu.size()),
      NowUnixSeconds()));
  return transaction.Commit();
}

Status SqliteMapStore::AbortSession(int64_t session_id) {
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_ASSIGN_OR_RETURN(auto map_and_state, SessionMapAndState(db, session_id));
  if (map_and_state.second != "open") {
    return FailedPreconditionError("session " + std::to_string(session_id) + " is " +
                                   map_and_state.second + "; only an open session can be aborted");
  }
  EXO_RETURN_IF_ERROR(db->Run("UPDATE sessions SET state = 'aborted', ended_at = ? WHERE id = ?",
                              NowUnixSeconds(), session_id));
  EXO_RETURN_IF_ERROR(
      InsertAudit(db, {.action = "session.abort",
                       .map_id = map_and_state.first,
                       .details_json = nlohmann::json{{"session_id", session_id}}.dump()}));
  return transaction.Commit();
}

}  // namespace exo::storage::internal
