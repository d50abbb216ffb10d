// MapStore writes: sessions and their chunks, versions, jobs and the audit log. Every public write
// validates its input first, then runs as one BEGIN IMMEDIATE transaction on the writer
// connection, so a failure leaves the store exactly as it was.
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

void BindOptionalText(Statement& stmt, int index, const std::string& text) {
  if (text.empty()) {
    stmt.BindNull(index);
  } else {
    stmt.Bind(index, text);
  }
}

// Resolves keyframe references of a version to keyframe ids of committed sessions of the map.
class KeyframeResolver {
 public:
  static StatusOr<KeyframeResolver> Create(Connection* db, int64_t map_id) {
    EXO_ASSIGN_OR_RETURN(
        Statement stmt,
        db->Prepare("SELECT k.id, s.map_id, s.state FROM keyframes k JOIN sessions s ON "
                    "s.id = k.session_id WHERE k.session_id = ? AND k.seq = ?"));
    return KeyframeResolver(std::move(stmt), map_id);
  }
  StatusOr<int64_t> Resolve(const core::KeyframeRef& ref) {
    if (auto it = cache_.find(ref); it != cache_.end()) return it->second;
    stmt_.Reset();
    stmt_.Bind(1, ref.session_id).Bind(2, ref.seq);
    EXO_ASSIGN_OR_RETURN(bool row, stmt_.Step());
    const std::string name = "keyframe (session " + std::to_string(ref.session_id) + ", seq " +
                             std::to_string(ref.seq) + ")";
    if (!row) return InvalidArgumentError(name + " does not exist");
    if (stmt_.ColumnInt(1) != map_id_) {
      return InvalidArgumentError(name + " belongs to another map");
    }
    if (stmt_.ColumnText(2) != "committed") {
      return InvalidArgumentError(name + " is in a session that is " + stmt_.ColumnText(2) +
                                  ", not committed");
    }
    const int64_t id = stmt_.ColumnInt(0);
    cache_.emplace(ref, id);
    return id;
  }

 private:
  KeyframeResolver(Statement stmt, int64_t map_id) : stmt_(std::move(stmt)), map_id_(map_id) {}
  Statement stmt_;
  int64_t map_id_;
  std::map<core::KeyframeRef, int64_t> cache_;
};

std::string GridInfoJson(const core::GridMap& grid) {
  nlohmann::json j;
  j["resolution_m"] = grid.resolution_m();
  j["size"] = {grid.size_x(), grid.size_y()};
  j["origin_m"] = {grid.origin_m().x(), grid.origin_m().y()};
  j["layers"] = grid.LayerNames();
  return j.dump();
}

// Room ids unique, labels 1-64 characters, keyframes in the version, terrain grids encodable.
Status ValidateRooms(const std::vector<core::RoomData>& rooms,
                     const std::function<bool(const core::KeyframeRef&)>& in_version) {
  std::set<int32_t> room_ids;
  for (const core::RoomData& room : rooms) {
    const std::string where = "room " + std::to_string(room.room_id);
    if (!room_ids.insert(room.room_id).second) {
      return InvalidArgumentError(where + " appears twice");
    }
    if (room.label.empty() || room.label.size() > 64) {
      return InvalidArgumentError(where + ": label must be 1-64 characters");
    }
    for (const core::KeyframeRef& ref : room.keyframes) {
      if (!in_version(ref)) {
        return InvalidArgumentError(where + " holds a keyframe that is not in the version");
      }
    }
    if (room.terrain) EXO_RETURN_IF_ERROR(ValidateGrid(*room.terrain).WithContext(where));
  }
  return Status::Ok();
}

Status ValidateContent(const core::VersionContent& content) {
  std::set<core::KeyframeRef> keyframes;
  for (const auto& pose : content.poses) {
    if (!core::IsFinite(pose.T_world_body)) {
      return InvalidArgumentError("version pose of keyframe (session " +
                                  std::to_string(pose.keyframe.session_id) + ", seq " +
                                  std::to_string(pose.keyframe.seq) + ") is not finite");
    }
    if (!keyframes.insert(pose.keyframe).second) {
      return InvalidArgumentError("version names keyframe (session " +
                                  std::to_string(pose.keyframe.session_id) + ", seq " +
                                  std::to_string(pose.keyframe.seq) + ") twice");
    }
  }
  const auto in_version = [&keyframes](const core::KeyframeRef& ref) {
    return keyframes.count(ref) > 0;
  };
  for (const core::GraphEdge& edge : content.edges) {
    if (!in_version(edge.from) || !in_version(edge.to)) {
      return InvalidArgumentError("graph edge joins a keyframe that is not in the version");
    }
    if (!core::IsFinite(edge.T_from_to) || !edge.information.allFinite()) {
      return InvalidArgumentError("graph edge pose or information is not finite");
    }
  }
  return ValidateRooms(content.rooms, in_version);
}

// Inserts `edges` into version `version_id` with ordinals from `first_ordinal`.
Status InsertEdges(Connection* db, int64_t version_id, const std::vector<core::GraphEdge>& edges,
                   int64_t first_ordinal, KeyframeResolver* resolver) {
  EXO_ASSIGN_OR_RETURN(
      Statement edge,
      db->Prepare("INSERT INTO version_edges (version_id, ordinal, kind, from_keyframe, "
                  "to_keyframe, tx, ty, tz, qx, qy, qz, qw, information) VALUES (?, ?, ?, ?, ?, "
                  "?, ?, ?, ?, ?, ?, ?, ?)"));
  for (size_t i = 0; i < edges.size(); ++i) {
    const core::GraphEdge& e = edges[i];
    EXO_ASSIGN_OR_RETURN(int64_t from, resolver->Resolve(e.from));
    EXO_ASSIGN_OR_RETURN(int64_t to, resolver->Resolve(e.to));
    edge.Reset();
    edge.Bind(1, version_id).Bind(2, first_ordinal + static_cast<int64_t>(i));
    edge.Bind(3, core::EdgeKindName(e.kind));
    edge.Bind(4, from).Bind(5, to);
    BindPose(edge, 6, e.T_from_to);
    edge.BindBlob(13, EncodeInformation(e.information));
    EXO_RETURN_IF_ERROR(edge.Run());
  }
  return Status::Ok();
}

// Inserts `rooms` into version `version_id`, their ids shifted by `id_offset`, terrain blobs
// content-addressed.
Status InsertRooms(Connection* db, int64_t version_id, const std::vector<core::RoomData>& rooms,
                   int32_t id_offset, KeyframeResolver* resolver) {
  EXO_ASSIGN_OR_RETURN(BlobWriter blobs, BlobWriter::Create(db));
  EXO_ASSIGN_OR_RETURN(Statement room_keyframe,
                       db->Prepare("INSERT INTO version_room_keyframes (version_id, room_id, "
                                   "keyframe_id) VALUES (?, ?, ?)"));
  for (const core::RoomData& room : rooms) {
    std::string terrain_hash;
    std::string terrain_info;
    if (room.terrain) {
      const core::Blob blob = EncodeGrid(*room.terrain, GridCodec::kQuantised);
      terrain_hash = Sha256Hex(blob.bytes);
      terrain_info = GridInfoJson(*room.terrain);
      EXO_RETURN_IF_ERROR(blobs.Put(terrain_hash, blob.codec, blob.bytes));
    }
    EXO_ASSIGN_OR_RETURN(Statement insert_room,
                         db->Prepare("INSERT INTO version_rooms (version_id, room_id, label, "
                                     "floor, terrain_blob, terrain_info) VALUES (?, ?, ?, ?, ?, "
                                     "?)"));
    insert_room.Bind(1, version_id)
        .Bind(2, room.room_id + id_offset)
        .Bind(3, room.label)
        .Bind(4, room.floor);
    BindOptionalText(insert_room, 5, terrain_hash);
    BindOptionalText(insert_room, 6, terrain_info);
    EXO_RETURN_IF_ERROR(insert_room.Run());
    for (const core::KeyframeRef& ref : room.keyframes) {
      EXO_ASSIGN_OR_RETURN(int64_t keyframe_id, resolver->Resolve(ref));
      room_keyframe.Reset();
      room_keyframe.Bind(1, version_id).Bind(2, room.room_id + id_offset).Bind(3, keyframe_id);
      EXO_RETURN_IF_ERROR(room_keyframe.Run());
    }
  }
  return Status::Ok();
}

// A session's commit request on its own: JSON, content or (rooms, poses, edges), every pose and
// edge finite and of this session.
Status ValidateCommitRequest(int64_t session_id, const core::VersionRequest& request) {
  EXO_RETURN_IF_ERROR(ValidateJson(request.parameters_json, "version parameters"));
  if (request.content) EXO_RETURN_IF_ERROR(ValidateContent(*request.content));
  if (request.content &&
      (!request.rooms.empty() || !request.session_poses.empty() || !request.edges.empty())) {
    return InvalidArgumentError(
        "a version request with content carries its rooms, poses and edges there");
  }
  for (const auto& pose : request.session_poses) {
    if (pose.keyframe.session_id != session_id || !core::IsFinite(pose.T_world_body)) {
      return InvalidArgumentError(
          "session pose of keyframe (session " + std::to_string(pose.keyframe.session_id) +
          ", seq " + std::to_string(pose.keyframe.seq) + ") is not finite or not of this session");
    }
  }
  for (const core::GraphEdge& edge : request.edges) {
    if (edge.from.session_id != session_id && edge.to.session_id != session_id) {
      return InvalidArgumentError("a session's graph edge must join one of its keyframes");
    }
    if (!core::IsFinite(edge.T_from_to) || !edge.information.allFinite()) {
      return InvalidArgumentError("graph edge pose or information is not finite");
    }
  }
  return ValidateRooms(
             request.rooms,
             [session_id](const core::KeyframeRef& ref) { return ref.session_id == session_id; })
      .WithContext("session rooms");
}

// The first value of a one-row, one-column query on `id` (e.g. a count or a next ordinal); 0
// without a row.
StatusOr<int64_t> QueryInt(Connection* db, const std::string& sql, int64_t id) {
  EXO_ASSIGN_OR_RETURN(Statement stmt, db->Prepare(sql));
  stmt.Bind(1, id);
  EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
  return row && !stmt.IsNull(0) ? stmt.ColumnInt(0) : 0;
}

// The parent version's content into `version_id`: rows copied, blobs shared.
Status CopyVersionContent(Connection* db, int64_t parent, int64_t version_id) {
  EXO_RETURN_IF_ERROR(
      db->Run("INSERT INTO version_keyframes SELECT ?, keyframe_id, tx, ty, tz, qx, qy, qz, "
              "qw FROM version_keyframes WHERE version_id = ?",
              version_id, parent));
  EXO_RETURN_IF_ERROR(
      db->Run("INSERT INTO version_edges SELECT ?, ordinal, kind, from_keyframe, "
              "to_keyframe, tx, ty, tz, qx, qy, qz, qw, information FROM version_edges "
              "WHERE version_id = ?",
              version_id, parent));
  EXO_RETURN_IF_ERROR(
      db->Run("INSERT INTO version_rooms SELECT ?, room_id, label, floor, terrain_blob, "
              "terrain_info FROM version_rooms WHERE version_id = ?",
              version_id, parent));
  return db->Run(
      "INSERT INTO version_room_keyframes SELECT ?, room_id, keyframe_id FROM "
      "version_room_keyframes WHERE version_id = ?",
      version_id, parent);
}

// The session's optimised poses over its odometry poses in `version_id`, and its graph edges,
// which must join keyframes of the version (the parent's or this session's).
Status AddSessionPosesAndEdges(Connection* db, int64_t map_id, int64_t version_id,
                               const core::VersionRequest& request) {
  EXO_ASSIGN_OR_RETURN(KeyframeResolver resolver, KeyframeResolver::Create(db, map_id));
  EXO_ASSIGN_OR_RETURN(Statement update,
                       db->Prepare("UPDATE version_keyframes SET tx = ?, ty = ?, tz = ?, qx = "
                                   "?, qy = ?, qz = ?, qw = ? WHERE version_id = ? AND "
                                   "keyframe_id = ?"));
  for (const auto& p : request.session_poses) {
    EXO_ASSIGN_OR_RETURN(int64_t keyframe_id, resolver.Resolve(p.keyframe));
    update.Reset();
    BindPose(update, 1, p.T_world_body);
    update.Bind(8, version_id).Bind(9, keyframe_id);
    EXO_RETURN_IF_ERROR(update.Run());
  }
  EXO_ASSIGN_OR_RETURN(Statement in_version,
                       db->Prepare("SELECT 1 FROM version_keyframes WHERE version_id = ? AND "
                                   "keyframe_id = ?"));
  for (const core::GraphEdge& e : request.edges) {
    for (const core::KeyframeRef& ref : {e.from, e.to}) {
      EXO_ASSIGN_OR_RETURN(int64_t id, resolver.Resolve(ref));
      in_version.Reset();
      in_version.Bind(1, version_id).Bind(2, id);
      EXO_ASSIGN_OR_RETURN(bool found, in_version.Step());
      if (!found) {
        return InvalidArgumentError("graph edge joins keyframe (session " +
                                    std::to_string(ref.session_id) + ", seq " +
                                    std::to_string(ref.seq) + ") that is not in the version");
      }
    }
  }
  EXO_ASSIGN_OR_RETURN(
      const int64_t first,
      QueryInt(db, "SELECT COALESCE(MAX(ordinal) + 1, 0) FROM version_edges WHERE version_id = ?",
               version_id));
  return InsertEdges(db, version_id, request.edges, first, &resolver);
}

// The session's rooms after the parent's in `version_id`: ids continue from the largest.
Status AddSessionRooms(Connection* db, int64_t map_id, int64_t version_id,
                       const std::vector<core::RoomData>& rooms) {
  EXO_ASSIGN_OR_RETURN(
      const int64_t offset,
      QueryInt(db, "SELECT COALESCE(MAX(room_id) + 1, 0) FROM version_rooms WHERE version_id = ?",
               version_id));
  EXO_ASSIGN_OR_RETURN(KeyframeResolver resolver, KeyframeResolver::Create(db, map_id));
  return InsertRooms(db, version_id, rooms, static_cast<int32_t>(offset), &resolver);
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
    EXO_RETURN_IF_ERROR(blobs.Put(k.color, kf.color.codec, kf.color.bytes));
    if (!k.depth.empty()) EXO_RETURN_IF_ERROR(blobs.Put(k.depth, kf.depth.codec, kf.depth.bytes));
    if (!k.features.empty()) {
      EXO_RETURN_IF_ERROR(blobs.Put(k.features, kf.features.codec, kf.features.bytes));
    }
    if (!k.bow.empty()) EXO_RETURN_IF_ERROR(blobs.Put(k.bow, kf.bow.codec, kf.bow.bytes));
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
    EXO_RETURN_IF_ERROR(blobs.Put(prepared.submap_hashes[i], blob.codec, blob.bytes));
    insert_submap.Reset();
    insert_submap.Bind(1, keyframe_id).Bind(2, prepared.submap_hashes[i]);
    Status status = insert_submap.Run();
    if (status.code() == StatusCode::kFailedPrecondition) {
      return AlreadyExistsError(where + ": keyframe seq " + std::to_string(seq) +
                                " already has a submap");
    }
    EXO_RETURN_IF_ERROR(status);
  }

  if (!chunk.imu.empty()) {
    EXO_ASSIGN_OR_RETURN(Statement last,
                         db->Prepare("SELECT max(last_time_s) FROM session_imu WHERE "
                                     "session_id = ?"));
    last.Bind(1, session_id);
    EXO_ASSIGN_OR_RETURN(bool row, last.Step());
    if (row && !last.IsNull(0) && !(chunk.imu.front().timestamp_s > last.ColumnDouble(0))) {
      return InvalidArgumentError(where +
                                  ": IMU samples start at or before the session's last "
                                  "stored sample");
    }
    EXO_RETURN_IF_ERROR(blobs.Put(prepared.imu_hash, prepared.imu.codec, prepared.imu.bytes));
    EXO_RETURN_IF_ERROR(
        db->Run("INSERT INTO session_imu (session_id, first_time_s, last_time_s, sample_count, "
                "imu_blob) VALUES (?, ?, ?, ?, ?)",
                session_id, chunk.imu.front().timestamp_s, chunk.imu.back().timestamp_s,
                static_cast<int64_t>(chunk.imu.size()), prepared.imu_hash));
  }
  EXO_RETURN_IF_ERROR(db->Run(
      "INSERT INTO session_chunks (session_id, chunk_id, digest, keyframe_count, "
      "submap_count, imu_count, created_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
      session_id, chunk.chunk_id, prepared.digest, static_cast<int64_t>(chunk.keyframes.size()),
      static_cast<int64_t>(chunk.submaps.size()), static_cast<int64_t>(chunk.imu.size()),
      NowUnixSeconds()));
  return transaction.Commit();
}

StatusOr<int64_t> SqliteMapStore::InsertVersion(
    Connection* db, int64_t map_id, std::optional<int64_t> session_id, const std::string& kind,
    const std::vector<int64_t>& parent_ids, const std::string& description,
    const std::string& parameters_json, const core::VersionContent& content) {
  EXO_RETURN_IF_ERROR(
      db->Run("INSERT INTO versions (map_id, session_id, kind, description, parameters, "
              "created_at) VALUES (?, ?, ?, ?, ?, ?)",
              map_id, session_id, kind, description, parameters_json, NowUnixSeconds()));
  const int64_t version_id = db->LastInsertRowId();
  for (int64_t parent : parent_ids) {
    EXO_RETURN_IF_ERROR(db->Run("INSERT INTO version_parents (version_id, parent_id) VALUES (?, ?)",
                                version_id, parent));
  }
  EXO_ASSIGN_OR_RETURN(KeyframeResolver resolver, KeyframeResolver::Create(db, map_id));
  EXO_ASSIGN_OR_RETURN(Statement pose,
                       db->Prepare("INSERT INTO version_keyframes (version_id, keyframe_id, tx, "
                                   "ty, tz, qx, qy, qz, qw) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)"));
  for (const auto& p : content.poses) {
    EXO_ASSIGN_OR_RETURN(int64_t keyframe_id, resolver.Resolve(p.keyframe));
    pose.Reset();
    pose.Bind(1, version_id).Bind(2, keyframe_id);
    BindPose(pose, 3, p.T_world_body);
    EXO_RETURN_IF_ERROR(pose.Run());
  }
  EXO_RETURN_IF_ERROR(InsertEdges(db, version_id, content.edges, 0, &resolver));
  EXO_RETURN_IF_ERROR(InsertRooms(db, version_id, content.rooms, 0, &resolver));
  EXO_RETURN_IF_ERROR(
      InsertAudit(db, {.action = "version.write",
                       .map_id = map_id,
                       .details_json = nlohmann::json{{"version_id", version_id},
                                                      {"kind", kind},
                                                      {"parents", parent_ids},
                                                      {"keyframes", content.poses.size()}}
                                           .dump()}));
  return version_id;
}

StatusOr<int64_t> SqliteMapStore::CommitSession(int64_t session_id,
                                                const core::VersionRequest& request) {
  EXO_RETURN_IF_ERROR(ValidateCommitRequest(session_id, request));
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_ASSIGN_OR_RETURN(auto map_and_state, SessionMapAndState(db, session_id));
  const auto& [map_id, state] = map_and_state;
  if (state != "open") {
    return FailedPreconditionError("session " + std::to_string(session_id) + " is " + state +
                                   "; only an open session can be committed");
  }
  EXO_ASSIGN_OR_RETURN(
      const int64_t keyframes,
      QueryInt(db, "SELECT count(*) FROM keyframes WHERE session_id = ?", session_id));
  if (keyframes == 0) {
    return FailedPreconditionError("session " + std::to_string(session_id) +
                                   " has no keyframes; abort it instead of committing");
  }
  // On the served version: never on another session still pending (its keyframes unaligned).
  EXO_ASSIGN_OR_RETURN(const int64_t served, QueryInt(db, kServedVersionSql, map_id));
  std::vector<int64_t> parents;
  if (served != 0) parents.push_back(served);

  // Committed first, so that the version may name the session's keyframes.
  EXO_RETURN_IF_ERROR(db->Run("UPDATE sessions SET state = 'committed', ended_at = ? WHERE id = ?",
                              NowUnixSeconds(), session_id));
  int64_t version_id = 0;
  if (request.content) {
    EXO_ASSIGN_OR_RETURN(
        version_id, InsertVersion(db, map_id, session_id, "session", parents, request.description,
                                  request.parameters_json, *request.content));
  } else {
    // The parent's content plus the session at its odometry poses, then the request's poses,
    // edges and rooms.
    EXO_ASSIGN_OR_RETURN(
        version_id, InsertVersion(db, map_id, session_id, "session", parents, request.description,
                                  request.parameters_json, {}));
    if (!parents.empty()) EXO_RETURN_IF_ERROR(CopyVersionContent(db, parents.front(), version_id));
    EXO_RETURN_IF_ERROR(
        db->Run("INSERT INTO version_keyframes SELECT ?, id, tx, ty, tz, qx, qy, qz, qw FROM "
                "keyframes WHERE session_id = ?",
                version_id, session_id));
    if (!request.session_poses.empty() || !request.edges.empty()) {
      EXO_RETURN_IF_ERROR(AddSessionPosesAndEdges(db, map_id, version_id, request));
    }
    if (!request.rooms.empty()) {
      EXO_RETURN_IF_ERROR(AddSessionRooms(db, map_id, version_id, request.rooms));
    }
  }
  EXO_RETURN_IF_ERROR(InsertAudit(
      db, {.action = "session.commit",
           .map_id = map_id,
           .details_json =
               nlohmann::json{{"session_id", session_id}, {"version_id", version_id}}.dump()}));
  EXO_RETURN_IF_ERROR(transaction.Commit());
  return version_id;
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

StatusOr<int64_t> SqliteMapStore::WriteVersion(int64_t map_id, const VersionWrite& write) {
  if (write.kind != "merge" && write.kind != "edit") {
    return InvalidArgumentError("version kind must be 'merge' or 'edit', got '" + write.kind + "'");
  }
  const std::set<int64_t> parents(write.parent_ids.begin(), write.parent_ids.end());
  if (parents.empty() || parents.size() > 2 || parents.size() != write.parent_ids.size()) {
    return InvalidArgumentError("a version needs one or two distinct parent versions");
  }
  if (write.content.poses.empty()) {
    return InvalidArgumentError("a version needs at least one keyframe");
  }
  EXO_RETURN_IF_ERROR(ValidateJson(write.parameters_json, "version parameters"));
  EXO_RETURN_IF_ERROR(ValidateContent(write.content));
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_ASSIGN_OR_RETURN(Statement parent,
                       db->Prepare("SELECT 1 FROM versions WHERE id = ? AND map_id = ?"));
  for (int64_t id : parents) {
    parent.Reset();
    parent.Bind(1, id).Bind(2, map_id);
    EXO_ASSIGN_OR_RETURN(bool found, parent.Step());
    if (!found) {
      return NotFoundError("map " + std::to_string(map_id) + " has no version " +
                           std::to_string(id));
    }
  }
  if (write.expected_latest_id) {
    EXO_ASSIGN_OR_RETURN(Statement latest, db->Prepare(kServedVersionSql));
    latest.Bind(1, map_id);
    EXO_ASSIGN_OR_RETURN(bool row, latest.Step());
    const std::optional<int64_t> now = row ? latest.ColumnOptionalInt(0) : std::nullopt;
    if (now != write.expected_latest_id) {
      return AbortedError("version " + std::to_string(now.value_or(0)) + " of map " +
                          std::to_string(map_id) + " landed while this " + write.kind +
                          " was made on version " + std::to_string(*write.expected_latest_id) +
                          "; nothing was written: make it again on the latest version");
    }
  }
  EXO_ASSIGN_OR_RETURN(int64_t version_id,
                       InsertVersion(db, map_id, std::nullopt, write.kind,
                                     std::vector<int64_t>(parents.begin(), parents.end()),
                                     write.description, write.parameters_json, write.content));
  EXO_RETURN_IF_ERROR(transaction.Commit());
  return version_id;
}

}  // namespace exo::storage::internal
