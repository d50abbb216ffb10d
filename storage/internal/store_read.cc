// MapStore reads. Each call borrows a reader connection (query_only) and, where it runs more than
// one statement, reads inside one snapshot so that it sees a single committed state.
#include <nlohmann/json.hpp>
#include <unordered_map>
#include <utility>

#include "core/json_forms.h"
#include "storage/internal/blob_hash.h"
#include "storage/internal/payload_codec.h"
#include "storage/internal/sqlite_store.h"

namespace exo::storage::internal {
namespace {

struct CameraColumn {
  core::CameraIntrinsics intrinsics;
  core::SE3 T_body_camera;
  double depth_scale_m = 1e-3;
};

// Parses the camera column written by store_write.cc's CameraJson.
StatusOr<CameraColumn> ParseCameraJson(const std::string& text) {
  const auto corrupt = [](const std::string& what) {
    return DataLossError("keyframe camera record is corrupt: " + what);
  };
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    StatusOr<core::CameraIntrinsics> intrinsics = core::IntrinsicsFromJson(j);
    if (!intrinsics.ok()) return corrupt(intrinsics.status().message());
    StatusOr<core::SE3> T_body_camera = core::PoseFromJson(j.at("T_body_camera"));
    if (!T_body_camera.ok()) return corrupt(T_body_camera.status().message());
    return CameraColumn{*std::move(intrinsics), *T_body_camera,
                        j.at("depth_scale_m").get<double>()};
  } catch (const nlohmann::json::exception& e) {
    return corrupt(e.what());
  }
}

StatusOr<std::vector<core::LabelScore>> ParseLabels(const std::string& text) {
  std::vector<core::LabelScore> labels;
  try {
    for (const nlohmann::json& item : nlohmann::json::parse(text)) {
      labels.push_back({item.at(0).get<std::string>(), item.at(1).get<float>()});
    }
  } catch (const nlohmann::json::exception& e) {
    return DataLossError(std::string("keyframe room labels are corrupt: ") + e.what());
  }
  return labels;
}

StatusOr<GridInfo> ParseGridInfo(const std::string& text) {
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    GridInfo info;
    info.resolution_m = j.at("resolution_m").get<double>();
    info.size_x = j.at("size").at(0).get<int32_t>();
    info.size_y = j.at("size").at(1).get<int32_t>();
    info.origin_m = {j.at("origin_m").at(0).get<double>(), j.at("origin_m").at(1).get<double>()};
    info.layers = j.at("layers").get<std::vector<std::string>>();
    return info;
  } catch (const nlohmann::json::exception& e) {
    return DataLossError(std::string("room terrain record is corrupt: ") + e.what());
  }
}

std::vector<int64_t> ParseIdList(const std::string& text) {
  std::vector<int64_t> ids;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find(',', start);
    if (end == std::string::npos) end = text.size();
    ids.push_back(std::stoll(text.substr(start, end - start)));
    start = end + 1;
  }
  return ids;
}

SessionState ParseSessionState(const std::string& text) {
  if (text == "committed") return SessionState::kCommitted;
  if (text == "aborted") return SessionState::kAborted;
  return SessionState::kOpen;
}

}  // namespace

StatusOr<core::Blob> ReadBlob(Connection* db, const std::string& hash, std::string_view what) {
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       db->Prepare("SELECT codec, bytes FROM blobs WHERE hash = ?"));
  stmt.Bind(1, hash);
  EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
  if (!row) {
    return DataLossError(std::string(what) + " names blob " + hash +
                         ", which is missing: the store is corrupt");
  }
  core::Blob blob{stmt.ColumnText(0), stmt.ColumnBlob(1)};
  if (Sha256Hex(blob.bytes) != hash) {
    return DataLossError("blob " + hash + " of " + std::string(what) +
                         " does not match its hash: the store is corrupt");
  }
  return blob;
}

StatusOr<std::vector<MapSummary>> SqliteMapStore::QueryMapSummaries(
    Connection* db, std::string_view where_sql, const std::function<void(Statement&)>& bind) {
  std::string sql =
      "SELECT m.id, m.name, m.created_at, latest.id, "
      "(SELECT count(*) FROM versions v WHERE v.map_id = m.id), "
      "(SELECT count(*) FROM sessions s WHERE s.map_id = m.id AND s.state = 'committed'), "
      "(SELECT count(*) FROM version_keyframes vk WHERE vk.version_id = latest.id) "
      "FROM maps m LEFT JOIN (SELECT v.map_id, max(v.id) AS id FROM versions v WHERE " +
      std::string(kServable) +
      " GROUP BY v.map_id) latest "
      "ON latest.map_id = m.id ";
  sql += where_sql;
  sql += " ORDER BY m.id";
  EXO_ASSIGN_OR_RETURN(Statement stmt, db->Prepare(sql));
  bind(stmt);
  std::vector<MapSummary> maps;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    MapSummary summary;
    summary.id = stmt.ColumnInt(0);
    summary.name = stmt.ColumnText(1);
    summary.created_at_s = stmt.ColumnDouble(2);
    summary.latest_version_id = stmt.ColumnOptionalInt(3);
    summary.version_count = static_cast<int32_t>(stmt.ColumnInt(4));
    summary.session_count = static_cast<int32_t>(stmt.ColumnInt(5));
    summary.keyframe_count = static_cast<int32_t>(stmt.ColumnInt(6));
    maps.push_back(std::move(summary));
  }
  return maps;
}

StatusOr<std::vector<MapSummary>> SqliteMapStore::ListMaps() {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  return QueryMapSummaries(reader->get(), "", [](Statement&) {});
}

StatusOr<MapSummary> SqliteMapStore::GetMap(int64_t map_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(std::vector<MapSummary> maps,
                       QueryMapSummaries(reader->get(), "WHERE m.id = ?",
                                         [map_id](Statement& s) { s.Bind(1, map_id); }));
  if (maps.empty()) return NotFoundError("map " + std::to_string(map_id) + " does not exist");
  return std::move(maps.front());
}

StatusOr<MapSummary> SqliteMapStore::FindMap(const std::string& name) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(std::vector<MapSummary> maps,
                       QueryMapSummaries(reader->get(), "WHERE m.name = ?",
                                         [&name](Statement& s) { s.Bind(1, name); }));
  if (maps.empty()) return NotFoundError("map '" + name + "' does not exist");
  return std::move(maps.front());
}

StatusOr<std::vector<SessionRecord>> SqliteMapStore::QuerySessions(Connection* db,
                                                                   std::string_view where_sql,
                                                                   int64_t id) {
  std::string sql =
      "SELECT s.id, s.map_id, s.device, s.source, s.sensor_config, s.pose_source, "
      "s.start_time_s, s.created_at, s.ended_at, s.state, "
      "(SELECT count(*) FROM keyframes k WHERE k.session_id = s.id), "
      "(SELECT count(*) FROM submaps sm JOIN keyframes k ON k.id = sm.keyframe_id "
      "WHERE k.session_id = s.id), "
      "(SELECT coalesce(sum(sample_count), 0) FROM session_imu i WHERE i.session_id = s.id), "
      "(SELECT count(*) FROM session_chunks c WHERE c.session_id = s.id) "
      "FROM sessions s ";
  sql += where_sql;
  sql += " ORDER BY s.id";
  EXO_ASSIGN_OR_RETURN(Statement stmt, db->Prepare(sql));
  stmt.Bind(1, id);
  std::vector<SessionRecord> sessions;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    SessionRecord s;
    s.id = stmt.ColumnInt(0);
    s.map_id = stmt.ColumnInt(1);
    s.info.device = stmt.ColumnText(2);
    s.info.source = stmt.ColumnText(3);
    s.info.sensor_config = stmt.ColumnText(4);
    s.info.pose_source = stmt.ColumnText(5);
    s.info.start_time_s = stmt.ColumnDouble(6);
    s.created_at_s = stmt.ColumnDouble(7);
    if (!stmt.IsNull(8)) s.ended_at_s = stmt.ColumnDouble(8);
    s.state = ParseSessionState(stmt.ColumnText(9));
    s.keyframe_count = static_cast<int32_t>(stmt.ColumnInt(10));
    s.submap_count = static_cast<int32_t>(stmt.ColumnInt(11));
    s.imu_sample_count = stmt.ColumnInt(12);
    s.chunk_count = static_cast<int32_t>(stmt.ColumnInt(13));
    // Garbage collection removes an aborted session's keyframes but keeps its chunk records.
    s.purged = s.state == SessionState::kAborted && s.keyframe_count == 0 && s.chunk_count > 0;
    sessions.push_back(std::move(s));
  }
  return sessions;
}

StatusOr<std::vector<SessionRecord>> SqliteMapStore::ListSessions(int64_t map_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  EXO_RETURN_IF_ERROR(RequireMap(reader->get(), map_id));
  return QuerySessions(reader->get(), "WHERE s.map_id = ?", map_id);
}

StatusOr<SessionRecord> SqliteMapStore::GetSession(int64_t session_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(std::vector<SessionRecord> sessions,
                       QuerySessions(reader->get(), "WHERE s.id = ?", session_id));
  if (sessions.empty()) {
    return NotFoundError("session " + std::to_string(session_id) + " does not exist");
  }
  return std::move(sessions.front());
}

StatusOr<std::vector<std::string>> SqliteMapStore::ListChunkIds(int64_t session_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  Connection* db = reader->get();
  EXO_ASSIGN_OR_RETURN(Statement session, db->Prepare("SELECT 1 FROM sessions WHERE id = ?"));
  session.Bind(1, session_id);
  EXO_ASSIGN_OR_RETURN(bool exists, session.Step());
  if (!exists) return NotFoundError("session " + std::to_string(session_id) + " does not exist");
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       db->Prepare("SELECT chunk_id FROM session_chunks WHERE session_id = ? "
                                   "ORDER BY created_at, chunk_id"));
  stmt.Bind(1, session_id);
  std::vector<std::string> ids;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    ids.push_back(stmt.ColumnText(0));
  }
  return ids;
}

StatusOr<std::vector<core::ImuSample>> SqliteMapStore::GetSessionImu(int64_t session_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  Connection* db = reader->get();
  EXO_ASSIGN_OR_RETURN(Statement session, db->Prepare("SELECT 1 FROM sessions WHERE id = ?"));
  session.Bind(1, session_id);
  EXO_ASSIGN_OR_RETURN(bool exists, session.Step());
  if (!exists) return NotFoundError("session " + std::to_string(session_id) + " does not exist");
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       db->Prepare("SELECT imu_blob FROM session_imu WHERE session_id = ? ORDER "
                                   "BY first_time_s"));
  stmt.Bind(1, session_id);
  std::vector<core::ImuSample> samples;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    EXO_ASSIGN_OR_RETURN(core::Blob blob, ReadBlob(db, stmt.ColumnText(0), "session IMU"));
    EXO_ASSIGN_OR_RETURN(std::vector<core::ImuSample> run, DecodeImu(blob.bytes));
    samples.insert(samples.end(), run.begin(), run.end());
  }
  return samples;
}

StatusOr<int64_t> SqliteMapStore::ResolveVersion(Connection* db, int64_t map_id,
                                                 std::optional<int64_t> version_id) {
  EXO_RETURN_IF_ERROR(RequireMap(db, map_id));
  if (version_id) {
    EXO_ASSIGN_OR_RETURN(Statement stmt,
                         db->Prepare("SELECT 1 FROM versions WHERE id = ? AND map_id = ?"));
    stmt.Bind(1, *version_id).Bind(2, map_id);
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) {
      return NotFoundError("map " + std::to_string(map_id) + " has no version " +
                           std::to_string(*version_id));
    }
    return *version_id;
  }
  EXO_ASSIGN_OR_RETURN(Statement stmt, db->Prepare(kServedVersionSql));
  stmt.Bind(1, map_id);
  EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
  if (!row || stmt.IsNull(0)) {
    return NotFoundError("map " + std::to_string(map_id) + " has no version yet");
  }
  return stmt.ColumnInt(0);
}

namespace {

StatusOr<std::vector<VersionRecord>> QueryVersions(Connection* db, int64_t map_id,
                                                   std::optional<int64_t> only) {
  EXO_ASSIGN_OR_RETURN(
      Statement stmt,
      db->Prepare("SELECT v.id, v.session_id, v.kind, v.description, v.parameters, v.created_at, "
                  "(SELECT count(*) FROM version_keyframes vk WHERE vk.version_id = v.id), "
                  "(SELECT count(*) FROM version_edges e WHERE e.version_id = v.id), "
                  "(SELECT count(*) FROM version_rooms r WHERE r.version_id = v.id), "
                  "(SELECT group_concat(p.parent_id) FROM (SELECT parent_id FROM "
                  "version_parents WHERE version_id = v.id ORDER BY parent_id) p) "
                  "FROM versions v WHERE v.map_id = ?1 AND (?2 IS NULL OR v.id = ?2) "
                  "ORDER BY v.id"));
  stmt.Bind(1, map_id).Bind(2, only);
  std::vector<VersionRecord> versions;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    VersionRecord v;
    v.id = stmt.ColumnInt(0);
    v.map_id = map_id;
    v.session_id = stmt.ColumnOptionalInt(1);
    v.kind = stmt.ColumnText(2);
    v.description = stmt.ColumnText(3);
    v.parameters_json = stmt.ColumnText(4);
    v.created_at_s = stmt.ColumnDouble(5);
    v.keyframe_count = static_cast<int32_t>(stmt.ColumnInt(6));
    v.edge_count = static_cast<int32_t>(stmt.ColumnInt(7));
    v.room_count = static_cast<int32_t>(stmt.ColumnInt(8));
    v.parent_ids = ParseIdList(stmt.ColumnText(9));
    versions.push_back(std::move(v));
  }
  return versions;
}

}  // namespace

StatusOr<std::vector<VersionRecord>> SqliteMapStore::ListVersions(int64_t map_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  EXO_RETURN_IF_ERROR(RequireMap(reader->get(), map_id));
  return QueryVersions(reader->get(), map_id, std::nullopt);
}

StatusOr<VersionRecord> SqliteMapStore::GetVersion(int64_t map_id,
                                                   std::optional<int64_t> version_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  EXO_ASSIGN_OR_RETURN(int64_t resolved, ResolveVersion(reader->get(), map_id, version_id));
  EXO_ASSIGN_OR_RETURN(std::vector<VersionRecord> versions,
                       QueryVersions(reader->get(), map_id, resolved));
  if (versions.empty()) {
    return NotFoundError("map " + std::to_string(map_id) + " has no version " +
                         std::to_string(resolved));
  }
  return std::move(versions.front());
}

StatusOr<std::vector<KeyframeRecord>> SqliteMapStore::ListKeyframes(
    int64_t map_id, std::optional<int64_t> version_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  EXO_ASSIGN_OR_RETURN(int64_t resolved, ResolveVersion(reader->get(), map_id, version_id));
  EXO_ASSIGN_OR_RETURN(
      Statement stmt,
      reader->get()->Prepare(
          "SELECT k.id, k.session_id, k.seq, k.timestamp_s, vk.tx, vk.ty, vk.tz, vk.qx, vk.qy, "
          "vk.qz, vk.qw, k.tx, k.ty, k.tz, k.qx, k.qy, k.qz, k.qw, k.camera, "
          "k.depth_blob IS NOT NULL, k.features_blob IS NOT NULL, k.bow_blob IS NOT NULL, "
          "EXISTS (SELECT 1 FROM submaps sm WHERE sm.keyframe_id = k.id), k.room_embedding, "
          "k.room_labels "
          "FROM version_keyframes vk JOIN keyframes k ON k.id = vk.keyframe_id "
          "WHERE vk.version_id = ? ORDER BY k.session_id, k.seq"));
  stmt.Bind(1, resolved);
  // Keyframes of one camera share their camera column: parse each distinct text once.
  std::unordered_map<std::string, CameraColumn> cameras;
  std::vector<KeyframeRecord> keyframes;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    KeyframeRecord k;
    k.id = stmt.ColumnInt(0);
    k.session_id = stmt.ColumnInt(1);
    k.seq = static_cast<int32_t>(stmt.ColumnInt(2));
    k.timestamp_s = stmt.ColumnDouble(3);
    k.T_world_body = ColumnPose(stmt, 4);
    k.T_world_body_odom = ColumnPose(stmt, 11);
    std::string camera_text = stmt.ColumnText(18);
    auto camera = cameras.find(camera_text);
    if (camera == cameras.end()) {
      EXO_ASSIGN_OR_RETURN(CameraColumn parsed, ParseCameraJson(camera_text));
      camera = cameras.emplace(std::move(camera_text), std::move(parsed)).first;
    }
    k.intrinsics = camera->second.intrinsics;
    k.T_body_camera = camera->second.T_body_camera;
    k.depth_scale_m = camera->second.depth_scale_m;
    k.has_depth = stmt.ColumnInt(19) != 0;
    k.has_features = stmt.ColumnInt(20) != 0;
    k.has_bow = stmt.ColumnInt(21) != 0;
    k.has_submap = stmt.ColumnInt(22) != 0;
    if (!stmt.IsNull(23)) {
      EXO_ASSIGN_OR_RETURN(k.room_embedding, DecodeFloats(stmt.ColumnBlob(23)));
    }
    if (!stmt.IsNull(24)) {
      EXO_ASSIGN_OR_RETURN(k.room_labels, ParseLabels(stmt.ColumnText(24)));
    }
    keyframes.push_back(std::move(k));
  }
  return keyframes;
}

StatusOr<std::vector<EdgeRecord>> SqliteMapStore::ListEdges(int64_t map_id,
                                                            std::optional<int64_t> version_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  EXO_ASSIGN_OR_RETURN(int64_t resolved, ResolveVersion(reader->get(), map_id, version_id));
  EXO_ASSIGN_OR_RETURN(
      Statement stmt,
      reader->get()->Prepare(
          "SELECT e.kind, e.from_keyframe, f.session_id, f.seq, e.to_keyframe, t.session_id, "
          "t.seq, e.tx, e.ty, e.tz, e.qx, e.qy, e.qz, e.qw, e.information "
          "FROM version_edges e JOIN keyframes f ON f.id = e.from_keyframe "
          "JOIN keyframes t ON t.id = e.to_keyframe WHERE e.version_id = ? ORDER BY e.ordinal"));
  stmt.Bind(1, resolved);
  std::vector<EdgeRecord> edges;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    EdgeRecord record;
    EXO_ASSIGN_OR_RETURN(record.edge.kind, core::ParseEdgeKind(stmt.ColumnText(0)));
    record.from_keyframe_id = stmt.ColumnInt(1);
    record.edge.from = {stmt.ColumnInt(2), static_cast<int32_t>(stmt.ColumnInt(3))};
    record.to_keyframe_id = stmt.ColumnInt(4);
    record.edge.to = {stmt.ColumnInt(5), static_cast<int32_t>(stmt.ColumnInt(6))};
    record.edge.T_from_to = ColumnPose(stmt, 7);
    EXO_ASSIGN_OR_RETURN(record.edge.information, DecodeInformation(stmt.ColumnBlob(14)));
    edges.push_back(std::move(record));
  }
  return edges;
}

StatusOr<std::vector<RoomRecord>> SqliteMapStore::ListRooms(int64_t map_id,
                                                            std::optional<int64_t> version_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  EXO_ASSIGN_OR_RETURN(int64_t resolved, ResolveVersion(reader->get(), map_id, version_id));
  EXO_ASSIGN_OR_RETURN(
      Statement stmt,
      reader->get()->Prepare(
          "SELECT r.room_id, r.label, r.floor, r.terrain_info, (SELECT group_concat(x.keyframe_id) "
          "FROM (SELECT keyframe_id FROM version_room_keyframes rk WHERE rk.version_id = "
          "r.version_id AND rk.room_id = r.room_id ORDER BY keyframe_id) x) "
          "FROM version_rooms r WHERE r.version_id = ? ORDER BY r.room_id"));
  stmt.Bind(1, resolved);
  std::vector<RoomRecord> rooms;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    RoomRecord room;
    room.room_id = static_cast<int32_t>(stmt.ColumnInt(0));
    room.label = stmt.ColumnText(1);
    room.floor = static_cast<int32_t>(stmt.ColumnInt(2));
    if (!stmt.IsNull(3)) {
      EXO_ASSIGN_OR_RETURN(room.terrain, ParseGridInfo(stmt.ColumnText(3)));
    }
    room.keyframe_ids = ParseIdList(stmt.ColumnText(4));
    rooms.push_back(std::move(room));
  }
  return rooms;
}

StatusOr<core::GridMap> SqliteMapStore::GetRoomTerrain(int64_t map_id,
                                                       std::optional<int64_t> version_id,
                                                       int32_t room_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  ReadSnapshot snapshot(reader->get());
  EXO_ASSIGN_OR_RETURN(int64_t resolved, ResolveVersion(reader->get(), map_id, version_id));
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       reader->get()->Prepare("SELECT terrain_blob FROM version_rooms WHERE "
                                              "version_id = ? AND room_id = ?"));
  stmt.Bind(1, resolved).Bind(2, room_id);
  EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
  const std::string where =
      "room " + std::to_string(room_id) + " of version " + std::to_string(resolved);
  if (!row) return NotFoundError("map " + std::to_string(map_id) + " has no " + where);
  if (stmt.IsNull(0)) return NotFoundError(where + " has no terrain");
  EXO_ASSIGN_OR_RETURN(core::Blob blob, ReadBlob(reader->get(), stmt.ColumnText(0), where));
  return DecodeGrid(blob.bytes);
}

StatusOr<core::Blob> SqliteMapStore::KeyframeBlob(Connection* db, int64_t map_id,
                                                  int64_t keyframe_id, std::string_view column,
                                                  std::string_view what) {
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       db->Prepare("SELECT k." + std::string(column) +
                                   " FROM keyframes k JOIN sessions s ON s.id = k.session_id "
                                   "WHERE k.id = ? AND s.map_id = ?"));
  stmt.Bind(1, keyframe_id).Bind(2, map_id);
  EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
  if (!row) {
    return NotFoundError("map " + std::to_string(map_id) + " has no keyframe " +
                         std::to_string(keyframe_id));
  }
  const std::string subject = "keyframe " + std::to_string(keyframe_id);
  if (stmt.IsNull(0)) return NotFoundError(subject + " has no " + std::string(what));
  return ReadBlob(db, stmt.ColumnText(0), subject);
}

StatusOr<core::EncodedImage> SqliteMapStore::GetKeyframeImage(int64_t map_id, int64_t keyframe_id,
                                                              ImageKind kind) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  const bool color = kind == ImageKind::kColor;
  EXO_ASSIGN_OR_RETURN(core::Blob blob, KeyframeBlob(reader->get(), map_id, keyframe_id,
                                                     color ? "color_blob" : "depth_blob",
                                                     color ? "colour image" : "depth image"));
  EXO_ASSIGN_OR_RETURN(Statement camera,
                       reader->get()->Prepare("SELECT camera FROM keyframes WHERE id = ?"));
  camera.Bind(1, keyframe_id);
  EXO_ASSIGN_OR_RETURN(bool row, camera.Step());
  if (!row) return NotFoundError("keyframe " + std::to_string(keyframe_id) + " vanished");
  EXO_ASSIGN_OR_RETURN(CameraColumn parsed, ParseCameraJson(camera.ColumnText(0)));
  return core::EncodedImage{std::move(blob.codec), std::move(blob.bytes), parsed.intrinsics.width,
                            parsed.intrinsics.height};
}

StatusOr<core::Blob> SqliteMapStore::GetKeyframeFeatures(int64_t map_id, int64_t keyframe_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  return KeyframeBlob(reader->get(), map_id, keyframe_id, "features_blob", "features");
}

StatusOr<core::Blob> SqliteMapStore::GetKeyframeBow(int64_t map_id, int64_t keyframe_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  return KeyframeBlob(reader->get(), map_id, keyframe_id, "bow_blob", "bag-of-words vector");
}

StatusOr<core::GridMap> SqliteMapStore::GetSubmap(int64_t map_id, int64_t keyframe_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(
      Statement stmt,
      reader->get()->Prepare("SELECT sm.grid_blob FROM keyframes k JOIN sessions s ON s.id = "
                             "k.session_id LEFT JOIN submaps sm ON sm.keyframe_id = k.id "
                             "WHERE k.id = ? AND s.map_id = ?"));
  stmt.Bind(1, keyframe_id).Bind(2, map_id);
  EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
  if (!row) {
    return NotFoundError("map " + std::to_string(map_id) + " has no keyframe " +
                         std::to_string(keyframe_id));
  }
  const std::string subject = "submap of keyframe " + std::to_string(keyframe_id);
  if (stmt.IsNull(0))
    return NotFoundError("keyframe " + std::to_string(keyframe_id) + " has no submap");
  EXO_ASSIGN_OR_RETURN(core::Blob blob, ReadBlob(reader->get(), stmt.ColumnText(0), subject));
  return DecodeGrid(blob.bytes);
}

StatusOr<std::vector<JobRecord>> SqliteMapStore::QueryJobs(Connection* db,
                                                           std::string_view where_sql, int64_t id) {
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       db->Prepare("SELECT id, map_id, kind, state, parameters, progress, "
                                   "result, error, result_version_id, created_at, updated_at "
                                   "FROM jobs " +
                                   std::string(where_sql) + " ORDER BY id"));
  stmt.Bind(1, id);
  std::vector<JobRecord> jobs;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    JobRecord job;
    job.id = stmt.ColumnInt(0);
    job.map_id = stmt.ColumnInt(1);
    job.kind = stmt.ColumnText(2);
    EXO_ASSIGN_OR_RETURN(job.state, ParseJobState(stmt.ColumnText(3)));
    job.parameters_json = stmt.ColumnText(4);
    job.progress = stmt.ColumnDouble(5);
    job.result_json = stmt.ColumnText(6);
    job.error = stmt.ColumnText(7);
    job.result_version_id = stmt.ColumnOptionalInt(8);
    job.created_at_s = stmt.ColumnDouble(9);
    job.updated_at_s = stmt.ColumnDouble(10);
    jobs.push_back(std::move(job));
  }
  return jobs;
}

StatusOr<JobRecord> SqliteMapStore::GetJob(int64_t job_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(std::vector<JobRecord> jobs,
                       QueryJobs(reader->get(), "WHERE id = ?", job_id));
  if (jobs.empty()) return NotFoundError("job " + std::to_string(job_id) + " does not exist");
  return std::move(jobs.front());
}

StatusOr<std::vector<JobRecord>> SqliteMapStore::ListJobs(int64_t map_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  return QueryJobs(reader->get(), "WHERE map_id = ?", map_id);
}

StatusOr<std::vector<AuditEntry>> SqliteMapStore::ListAudit(std::optional<int64_t> map_id,
                                                            int limit) {
  if (limit < 1) return InvalidArgumentError("audit limit must be >= 1");
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(Statement stmt,
                       reader->get()->Prepare("SELECT id, at, actor, action, map_id, details "
                                              "FROM audit WHERE ?1 IS NULL OR map_id = ?1 "
                                              "ORDER BY id DESC LIMIT ?2"));
  stmt.Bind(1, map_id).Bind(2, limit);
  std::vector<AuditEntry> entries;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    entries.push_back({stmt.ColumnInt(0), stmt.ColumnDouble(1), stmt.ColumnText(2),
                       stmt.ColumnText(3), stmt.ColumnOptionalInt(4), stmt.ColumnText(5)});
  }
  return entries;
}

}  // namespace exo::storage::internal
