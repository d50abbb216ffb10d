// `exosense push`: uploads a session of a local map store to the map server through the device
// client library — chunked, idempotent, resumable. The server's session id is kept in a state
// file, so a rerun after a dropped connection, a crash or a server restart sends only the chunks
// the server does not have yet; chunks the server cannot take go to the offline queue (--queue).
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <ostream>
#include <set>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/progress.h"
#include "clients/cli/store_access.h"
#include "clients/device/device_client.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;

struct PushPlan {
  std::vector<core::SessionChunk> chunks;
  core::VersionRequest commit;
  core::SessionInfo info;
};

// The session's keyframes (odometry poses, payloads, submaps) in chunks of `per_chunk`, its IMU
// in chunks of 4,000 samples, and what its commit wrote locally: its optimised poses and rooms.
StatusOr<PushPlan> PlanPush(storage::MapStore* store, int64_t map_id, int64_t session_id,
                            int per_chunk) {
  EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(session_id));
  if (session.map_id != map_id) {
    return InvalidArgumentError("session " + std::to_string(session_id) + " is not of this map");
  }
  if (session.state != storage::SessionState::kCommitted) {
    return FailedPreconditionError("session " + std::to_string(session_id) + " is " +
                                   storage::SessionStateName(session.state) +
                                   "; only committed sessions are pushed");
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions, store->ListVersions(map_id));
  std::optional<int64_t> version_id;
  for (const storage::VersionRecord& v : versions) {
    if (v.session_id == session_id) version_id = v.id;
  }
  if (!version_id) return NotFoundError("no version holds session " + std::to_string(session_id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, *version_id));
  PushPlan plan;
  plan.info = session.info;
  std::map<int64_t, int32_t> seq_of;  // This session's keyframes: store id -> seq.
  core::SessionChunk* chunk = nullptr;
  for (const storage::KeyframeRecord& k : keyframes) {
    if (k.session_id != session_id) continue;
    seq_of[k.id] = k.seq;
    if (chunk == nullptr || static_cast<int>(chunk->keyframes.size()) >= per_chunk) {
      chunk = &plan.chunks.emplace_back();
    }
    core::KeyframeData kf;
    kf.seq = k.seq;
    kf.timestamp_s = k.timestamp_s;
    kf.T_world_body = k.T_world_body_odom;
    kf.T_body_camera = k.T_body_camera;
    kf.intrinsics = k.intrinsics;
    kf.depth_scale_m = k.depth_scale_m;
    kf.room_embedding = k.room_embedding;
    kf.room_labels = k.room_labels;
    EXO_ASSIGN_OR_RETURN(kf.color,
                         store->GetKeyframeImage(map_id, k.id, storage::ImageKind::kColor));
    if (k.has_depth) {
      EXO_ASSIGN_OR_RETURN(kf.depth,
                           store->GetKeyframeImage(map_id, k.id, storage::ImageKind::kDepth));
    }
    if (k.has_features) {
      EXO_ASSIGN_OR_RETURN(kf.features, store->GetKeyframeFeatures(map_id, k.id));
    }
    if (k.has_bow) {
      EXO_ASSIGN_OR_RETURN(kf.bow, store->GetKeyframeBow(map_id, k.id));
    }
    if (k.has_submap) {
      EXO_ASSIGN_OR_RETURN(core::GridMap grid, store->GetSubmap(map_id, k.id));
      chunk->submaps.push_back({k.seq, std::move(grid)});
    }
    chunk->keyframes.push_back(std::move(kf));
    plan.commit.session_poses.push_back({{session_id, k.seq}, k.T_world_body});
  }
  for (core::SessionChunk& c : plan.chunks) {
    c.chunk_id = "kf-" + std::to_string(c.keyframes.front().seq) + "-" +
                 std::to_string(c.keyframes.back().seq);
  }
  EXO_ASSIGN_OR_RETURN(std::vector<core::ImuSample> imu, store->GetSessionImu(session_id));
  constexpr size_t kImuPerChunk = 4000;
  for (size_t first = 0; first < imu.size(); first += kImuPerChunk) {
    core::SessionChunk& c = plan.chunks.emplace_back();
    c.chunk_id = "imu-" + std::to_string(first / kImuPerChunk);
    c.imu.assign(imu.begin() + first, imu.begin() + std::min(imu.size(), first + kImuPerChunk));
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms,
                       store->ListRooms(map_id, *version_id));
  for (const storage::RoomRecord& r : rooms) {
    core::RoomData room;
    room.room_id = r.room_id;
    room.label = r.label;
    room.floor = r.floor;
    for (int64_t id : r.keyframe_ids) {
      if (auto it = seq_of.find(id); it != seq_of.end()) {
        room.keyframes.push_back({session_id, it->second});
      }
    }
    if (room.keyframes.empty()) continue;  // A room of an earlier session.
    if (r.terrain) {
      EXO_ASSIGN_OR_RETURN(room.terrain, store->GetRoomTerrain(map_id, *version_id, r.room_id));
    }
    plan.commit.rooms.push_back(std::move(room));
  }
  plan.commit.description = "pushed from session " + std::to_string(session_id);
  return plan;
}

}  // namespace

int RunPushCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string db, map_name, server, token, to_map, queue, state_path;
  int session_id = 0, per_chunk = 10;
  bool json = false;
  FlagSet flags("push",
                "Uploads a committed session of a local map store to the map server, resumably:\n"
                "rerun the same command after any failure and it sends only what is missing.");
  flags.AddString("db", &db, "local map store file", true);
  flags.AddString("map", &map_name, "map (home) in the local store", true);
  flags.AddInt("session", &session_id, "session to push (default: the latest version's)");
  flags.AddString("server", &server, "map server URL, e.g. http://127.0.0.1:8080", true);
  flags.AddString("token", &token, "device token (default: $EXOSENSE_TOKEN)");
  flags.AddString("to-map", &to_map, "home on the server (default: --map)");
  flags.AddInt("chunk-keyframes", &per_chunk, "keyframes per chunk (1..200)");
  flags.AddString("queue", &queue, "offline queue directory for chunks the server cannot take");
  flags.AddString("state", &state_path, "resume state file (default: DB.push-SESSION.json)");
  flags.AddBool("json", &json, "print the result as JSON");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense push: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (token.empty() && std::getenv("EXOSENSE_TOKEN") != nullptr)
    token = std::getenv("EXOSENSE_TOKEN");
  if (per_chunk < 1 || per_chunk > 200) {
    err << "exosense push: --chunk-keyframes must be in 1..200\n";
    return 2;
  }
  client::DeviceClientOptions options;
  options.server = server;
  options.token = token;
  StatusOr<std::unique_ptr<client::DeviceClient>> client = client::DeviceClient::Create(options);
  if (!client.ok()) {
    err << "exosense push: " << client.status().message() << "\n";
    return 2;
  }
  StatusOr<StoreMap> local = OpenMapForReading(db, map_name);
  if (!local.ok()) {
    err << "exosense push: " << local.status().message() << "\n";
    return local.status().code() == StatusCode::kNotFound ? 2 : 1;
  }
  if (session_id == 0) {
    StatusOr<storage::VersionRecord> latest = local->store->GetVersion(local->map.id, std::nullopt);
    if (!latest.ok() || !latest->session_id) {
      err << "exosense push: map '" << map_name << "' has no session version; give --session\n";
      return 2;
    }
    session_id = static_cast<int>(*latest->session_id);
  }
  StatusOr<PushPlan> plan = PlanPush(local->store.get(), local->map.id, session_id, per_chunk);
  if (!plan.ok()) {
    err << "exosense push: " << plan.status().message() << "\n";
    return 2;
  }
  if (state_path.empty()) state_path = db + ".push-" + std::to_string(session_id) + ".json";
  const std::string remote_map = to_map.empty() ? map_name : to_map;

  // Resume: the server's session from an earlier run, unless it was for another server or home.
  int64_t remote_session = 0;
  if (std::ifstream in(state_path); in) {
    nlohmann::json state = nlohmann::json::parse(in, nullptr, false);
    if (state.is_object() && state.value("server", "") == server &&
        state.value("map", "") == remote_map) {
      remote_session = state.value("remote_session_id", int64_t{0});
    }
  }
  std::set<std::string> stored;
  if (remote_session != 0) {
    StatusOr<api::v1::Session> existing = (*client)->GetSession(remote_session);
    if (!existing.ok() && existing.status().code() != StatusCode::kNotFound) {
      err << "exosense push: " << existing.status().message() << "\n";
      return 1;
    }
    if (existing.ok() && existing->state() == "committed") {
      out << (json ? nlohmann::json{{"remote_session_id", remote_session},
                                    {"version_id", existing->version_id()},
                                    {"chunks_sent", 0},
                                    {"already_committed", true}}
                         .dump(2)
                   : "session " + std::to_string(session_id) + " was already pushed as version " +
                         std::to_string(existing->version_id()))
          << "\n";
      return 0;
    }
    if (existing.ok() && existing->state() == "open") {
      stored.insert(existing->chunk_ids().begin(), existing->chunk_ids().end());
    } else {
      remote_session = 0;  // Aborted or gone: start again.
    }
  }
  client::HttpMapSink sink(client->get(), queue);
  if (remote_session == 0) {
    StatusOr<int64_t> created = sink.BeginSession(remote_map, plan->info);
    if (!created.ok()) {
      err << "exosense push: " << created.status().message() << "\n";
      return created.status().code() == StatusCode::kUnavailable ? 1 : 2;
    }
    remote_session = *created;
    const std::string tmp = state_path + ".tmp";
    std::ofstream(tmp) << nlohmann::json{
        {"server", server},
        {"map", remote_map},
        {"local_session_id", session_id},
        {"remote_session_id",
         remote_session}}.dump(2);
    fs::rename(tmp, state_path);
  }
  auto progress = ProgressPrinter(err, "push");
  size_t sent = 0, skipped = 0;
  for (size_t i = 0; i < plan->chunks.size(); ++i) {
    const core::SessionChunk& chunk = plan->chunks[i];
    if (stored.count(chunk.chunk_id)) {
      ++skipped;
    } else {
      if (Status s = sink.AppendChunk(remote_session, chunk); !s.ok()) {
        err << "exosense push: chunk " << chunk.chunk_id << ": " << s.message()
            << "\n  rerun the same command to resume\n";
        return 1;
      }
      ++sent;
    }
    progress(i + 1, plan->chunks.size());
  }
  // The plan names this store's session; the server numbers its sessions itself.
  for (core::RoomData& room : plan->commit.rooms) {
    for (core::KeyframeRef& ref : room.keyframes) ref.session_id = remote_session;
  }
  for (core::VersionContent::Pose& pose : plan->commit.session_poses) {
    pose.keyframe.session_id = remote_session;
  }
  StatusOr<int64_t> version = sink.CommitSession(remote_session, plan->commit);
  if (!version.ok()) {
    err << "exosense push: commit: " << version.status().message()
        << "\n  rerun the same command to resume\n";
    return 1;
  }
  if (json) {
    out << nlohmann::json{{"remote_session_id", remote_session},
                          {"version_id", *version},
                          {"chunks_sent", sent},
                          {"chunks_skipped", skipped},
                          {"retries", (*client)->retries()},
                          {"already_committed", false}}
               .dump(2)
        << "\n";
  } else {
    out << "pushed session " << session_id << " as server session " << remote_session
        << ": version " << *version << " (" << sent << " chunks sent, " << skipped
        << " already there, " << (*client)->retries() << " retries)\n";
  }
  return 0;
}

}  // namespace exo::cli
