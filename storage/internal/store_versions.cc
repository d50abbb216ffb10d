// MapStore writes of versions: a session's commit (on the served version, or with its own
// content) and a version written whole (a merge's result). As in store_write.cc, every public
// write validates first and runs as one BEGIN IMMEDIATE transaction.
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
