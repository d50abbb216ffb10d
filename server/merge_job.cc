#include "server/merge_job.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <set>

#include <nlohmann/json.hpp>

#include "pipeline/place/place_database.h"
#include "pipeline/place/vocabulary.h"
#include "server/relocalisation_index.h"

namespace exo::server {
namespace {

using core::KeyframeRef;
using nlohmann::json;
namespace merge = pipeline::merge;

constexpr char kAbsorbed[] = "absorbed";

json PoseJson(const core::SE3& T) {
  const Eigen::Quaterniond& q = T.rotation();
  const Eigen::Vector3d& t = T.translation();
  return json::array({t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()});
}

// A version's absorbed keyframes with their store ids:
// [session, seq, keyframe id, anchor session, anchor seq, tx, ty, tz, qx, qy, qz, qw, room].
struct StoredAbsorbed {
  merge::AbsorbedKeyframe keyframe;
  int64_t id = 0;
};

StatusOr<std::vector<StoredAbsorbed>> ReadAbsorbed(const storage::VersionRecord& version) {
  std::vector<StoredAbsorbed> out;
  const json parameters = json::parse(version.parameters_json, nullptr, false);
  if (!parameters.is_object() || !parameters.contains(kAbsorbed)) return out;
  const json& list = parameters[kAbsorbed];
  auto bad = [&] {
    return DataLossError("version " + std::to_string(version.id) +
                         ": malformed absorbed keyframes in its parameters");
  };
  if (!list.is_array()) return bad();
  for (const json& a : list) {
    if (!a.is_array() || a.size() != 13) return bad();
    for (const json& v : a) {
      if (!v.is_number()) return bad();
    }
    StoredAbsorbed s;
    s.keyframe.keyframe = {a[0].get<int64_t>(), a[1].get<int32_t>()};
    s.id = a[2].get<int64_t>();
    s.keyframe.anchor = {a[3].get<int64_t>(), a[4].get<int32_t>()};
    const Eigen::Quaterniond q(a[11].get<double>(), a[8].get<double>(), a[9].get<double>(),
                               a[10].get<double>());
    if (!(q.norm() > 0.5)) return bad();
    s.keyframe.T_anchor_keyframe =
        core::SE3(q, {a[5].get<double>(), a[6].get<double>(), a[7].get<double>()});
    s.keyframe.room_id = a[12].get<int32_t>();
    out.push_back(s);
  }
  return out;
}

// Rooms of a version with keyframe references instead of store ids.
std::vector<core::RoomData> RoomsOf(const std::vector<storage::RoomRecord>& records,
                                    const std::map<int64_t, KeyframeRef>& ref_of,
                                    const std::set<KeyframeRef>* only = nullptr) {
  std::vector<core::RoomData> rooms;
  for (const storage::RoomRecord& r : records) {
    core::RoomData room;
    room.room_id = r.room_id;
    room.label = r.label;
    room.floor = r.floor;
    for (int64_t id : r.keyframe_ids) {
      auto it = ref_of.find(id);
      if (it != ref_of.end() && (only == nullptr || only->count(it->second))) {
        room.keyframes.push_back(it->second);
      }
    }
    if (only == nullptr || !room.keyframes.empty()) rooms.push_back(std::move(room));
  }
  return rooms;
}

json ReportJson(const merge::MergeReport& r) {
  json changes = json::array();
  for (const merge::TerrainChange& c : r.changes) {
    changes.push_back({{"room_id", c.room_id},
                       {"cells", c.cells},
                       {"area_m2", c.area_m2},
                       {"max_abs_change_m", c.max_abs_change_m},
                       {"min_xy", {c.min_xy.x(), c.min_xy.y()}},
                       {"max_xy", {c.max_xy.x(), c.max_xy.y()}}});
  }
  json rooms = json::array();
  for (const auto& [from, to] : r.room_map) rooms.push_back({from, to});
  return {{"incoming_keyframes", r.incoming_keyframes},
          {"relocalised", r.relocalised},
          {"consensus",
           {{"fixes", r.consensus_fixes},
            {"map_keyframes", r.consensus_map_keyframes},
            {"path_m", r.consensus_path_m},
            {"rival_fixes", r.rival_fixes},
            {"guided_fixes", r.guided_fixes},
            {"T_base_incoming", PoseJson(r.T_base_incoming)}}},
          {"inter_session_edges", r.inter_session_edges},
          {"inter_session_rejected", r.inter_session_rejected},
          {"keyframes_kept", r.kept},
          {"keyframes_absorbed", r.absorbed},
          {"rooms_matched", r.rooms_matched},
          {"rooms_added", r.rooms_added},
          {"room_map", rooms},
          {"terrain_changes", changes},
          {"timing_s",
           {{"relocalise", r.relocalise_s}, {"optimise", r.optimise_s}, {"terrain", r.terrain_s}}}};
}

// The versions a merge of `spec` reads: (base, other).
StatusOr<std::pair<storage::VersionRecord, storage::VersionRecord>> ResolveVersions(
    storage::MapStore* store, const MergeSpec& spec) {
  EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions,
                       store->ListVersions(spec.map_id));
  storage::VersionRecord other;
  if (spec.session_id) {
    EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(*spec.session_id));
    if (session.map_id != spec.map_id) {
      return NotFoundError("session " + std::to_string(*spec.session_id) +
                           " is not a session of map " + std::to_string(spec.map_id));
    }
    auto it = std::find_if(versions.begin(), versions.end(), [&](const storage::VersionRecord& v) {
      return v.session_id == spec.session_id;
    });
    if (session.state != storage::SessionState::kCommitted || it == versions.end()) {
      return FailedPreconditionError("session " + std::to_string(*spec.session_id) + " is " +
                                     storage::SessionStateName(session.state) +
                                     ": only a committed session can be merged");
    }
    other = *it;
  } else {
    EXO_ASSIGN_OR_RETURN(other, store->GetVersion(spec.map_id, *spec.version_id));
  }
  if (spec.base_version_id) {
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord base,
                         store->GetVersion(spec.map_id, *spec.base_version_id));
    if (base.pending()) {
      return FailedPreconditionError("version " + std::to_string(base.id) +
                                     " is a session not yet merged into the map (its keyframes "
                                     "are in their own frame): it cannot be a merge's base");
    }
    return std::make_pair(base, other);
  }
  if (!spec.session_id) {
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord latest, store->GetVersion(spec.map_id, {}));
    return std::make_pair(latest, other);
  }
  // The latest version holding none of the session's keyframes, kept or absorbed, that is in the
  // map's frame (not another session still pending).
  for (auto v = versions.rbegin(); v != versions.rend(); ++v) {
    if (v->pending()) continue;
    EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                         store->ListKeyframes(spec.map_id, v->id));
    EXO_ASSIGN_OR_RETURN(std::vector<StoredAbsorbed> absorbed, ReadAbsorbed(*v));
    const bool holds = std::any_of(keyframes.begin(), keyframes.end(),
                                   [&](const storage::KeyframeRecord& k) {
                                     return k.session_id == spec.session_id;
                                   }) ||
                       std::any_of(absorbed.begin(), absorbed.end(), [&](const StoredAbsorbed& a) {
                         return a.keyframe.keyframe.session_id == *spec.session_id;
                       });
    if (!holds) return std::make_pair(*v, other);
  }
  return FailedPreconditionError("every version of map " + std::to_string(spec.map_id) +
                                 " holds session " + std::to_string(*spec.session_id) +
                                 ": there is no base to merge it into");
}

}  // namespace

std::string MergeSpecJson(const MergeSpec& spec) {
  json j = json::object();
  if (spec.session_id) j["session_id"] = *spec.session_id;
  if (spec.version_id) j["version_id"] = *spec.version_id;
  if (spec.base_version_id) j["base_version_id"] = *spec.base_version_id;
  return j.dump();
}

StatusOr<MergeSpec> ParseMergeSpec(int64_t map_id, const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  if (!j.is_object()) return InvalidArgumentError("merge parameters must be a JSON object");
  MergeSpec spec;
  spec.map_id = map_id;
  for (const auto& [key, value] : j.items()) {
    std::optional<int64_t>* field = key == "session_id"        ? &spec.session_id
                                    : key == "version_id"      ? &spec.version_id
                                    : key == "base_version_id" ? &spec.base_version_id
                                                               : nullptr;
    if (field == nullptr) return InvalidArgumentError("merge: unknown field '" + key + "'");
    if (!value.is_number_integer() || value.get<int64_t>() <= 0) {
      return InvalidArgumentError("merge: " + key + " must be a positive integer");
    }
    *field = value.get<int64_t>();
  }
  if (spec.session_id.has_value() == spec.version_id.has_value()) {
    return InvalidArgumentError("merge: give exactly one of session_id and version_id");
  }
  return spec;
}

Status CheckMergeSpec(storage::MapStore* store, const MergeSpec& spec) {
  if (spec.session_id) {
    EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(*spec.session_id));
    if (session.map_id != spec.map_id) {
      return NotFoundError("session " + std::to_string(*spec.session_id) + " does not exist");
    }
  }
  if (spec.version_id)
    EXO_RETURN_IF_ERROR(store->GetVersion(spec.map_id, *spec.version_id).status());
  if (spec.base_version_id) {
    EXO_RETURN_IF_ERROR(store->GetVersion(spec.map_id, *spec.base_version_id).status());
  }
  return Status::Ok();
}

namespace {

// One attempt: the merge of what the map holds now, written only if no version landed meanwhile.
StatusOr<MergeOutcome> MergeOnce(storage::MapStore* store, const MergeSpec& spec,
                                 std::shared_ptr<const pipeline::place::Vocabulary> vocabulary,
                                 const MergeJobOptions& options,
                                 const std::function<void(const std::string&, double)>& progress,
                                 std::string* failure_json) {
  if (progress) progress("load", 0.0);
  EXO_ASSIGN_OR_RETURN(const storage::VersionRecord latest_at_start,
                       store->GetVersion(spec.map_id, std::nullopt));
  EXO_ASSIGN_OR_RETURN(auto versions, ResolveVersions(store, spec));
  const storage::VersionRecord& base = versions.first;
  const storage::VersionRecord& other = versions.second;
  if (base.id == other.id) {
    return FailedPreconditionError("version " + std::to_string(base.id) +
                                   " cannot be merged into itself");
  }
  const int64_t map_id = spec.map_id;
  MergeOutcome outcome;
  outcome.base_version_id = base.id;
  outcome.other_version_id = other.id;
  outcome.parent_ids = {std::min(base.id, other.id), std::max(base.id, other.id)};

  // A merge of the same inputs already written (a rerun after a crash, or a repeated request).
  const json inputs = {{"base_version_id", base.id},
                       {"other_version_id", other.id},
                       {"session_id", spec.session_id ? json(*spec.session_id) : json(nullptr)}};
  EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> all, store->ListVersions(map_id));
  for (const storage::VersionRecord& v : all) {
    if (v.kind != "merge" || v.parent_ids != outcome.parent_ids) continue;
    const json p = json::parse(v.parameters_json, nullptr, false);
    if (p.is_object() && p.contains("merge") && p["merge"].value("inputs", json()) == inputs) {
      outcome.version_id = v.id;
      outcome.reused = true;
      json result = p["merge"];
      result["version_id"] = v.id;
      result["parents"] = outcome.parent_ids;
      result["reused"] = true;
      outcome.result_json = result.dump();
      return outcome;
    }
  }

  // The base: keyframes, edges, rooms, absorbed keyframes, and its relocaliser.
  merge::MergeInput input;
  std::map<KeyframeRef, int64_t> id_of;
  std::map<int64_t, KeyframeRef> ref_of;
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> base_keyframes,
                       store->ListKeyframes(map_id, base.id));
  for (const storage::KeyframeRecord& k : base_keyframes) {
    const KeyframeRef ref{k.session_id, k.seq};
    id_of[ref] = k.id;
    ref_of[k.id] = ref;
    input.base.push_back(
        {ref, k.T_world_body, k.T_world_body_odom, k.T_body_camera, k.intrinsics, {}, {}});
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::EdgeRecord> base_edges,
                       store->ListEdges(map_id, base.id));
  for (const storage::EdgeRecord& e : base_edges) input.base_edges.push_back(e.edge);
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> base_rooms,
                       store->ListRooms(map_id, base.id));
  input.base_rooms = RoomsOf(base_rooms, ref_of);
  EXO_ASSIGN_OR_RETURN(std::vector<StoredAbsorbed> base_absorbed, ReadAbsorbed(base));
  std::set<KeyframeRef> in_base;
  for (const merge::MergeKeyframe& k : input.base) in_base.insert(k.ref);
  for (const StoredAbsorbed& a : base_absorbed) {
    input.base_absorbed.push_back(a.keyframe);
    id_of[a.keyframe.keyframe] = a.id;
    in_base.insert(a.keyframe.keyframe);
  }
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<pipeline::place::Relocaliser> base_map,
                       LoadRelocaliser(store, map_id, base.id, vocabulary, options.relocaliser));
  input.base_map = base_map.get();

  // The incoming keyframes with their features and words.
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> other_keyframes,
                       store->ListKeyframes(map_id, other.id));
  std::set<KeyframeRef> incoming;
  std::map<int64_t, KeyframeRef> other_ref_of;
  for (const storage::KeyframeRecord& k : other_keyframes) {
    const KeyframeRef ref{k.session_id, k.seq};
    other_ref_of[k.id] = ref;
    if (in_base.count(ref) || (spec.session_id && k.session_id != *spec.session_id)) continue;
    merge::MergeKeyframe kf{
        ref, k.T_world_body, k.T_world_body_odom, k.T_body_camera, k.intrinsics, {}, {}};
    if (k.has_features) {
      const std::string where = "keyframe " + std::to_string(k.id);
      EXO_ASSIGN_OR_RETURN(core::Blob features, store->GetKeyframeFeatures(map_id, k.id));
      StatusOr<std::vector<pipeline::place::Feature>> decoded =
          pipeline::place::DecodeFeatures(features);
      if (!decoded.ok()) return decoded.status().WithContext(where);
      kf.features = std::move(decoded).value();
      if (k.has_bow) {
        EXO_ASSIGN_OR_RETURN(core::Blob bow, store->GetKeyframeBow(map_id, k.id));
        StatusOr<std::vector<uint32_t>> words = pipeline::place::DecodeWords(bow, *vocabulary);
        if (words.ok() && words->size() == kf.features.size()) kf.words = std::move(*words);
      }
      if (kf.words.size() != kf.features.size()) {
        kf.words = pipeline::place::QuantiseFeatures(*vocabulary, kf.features);
      }
    }
    id_of[ref] = k.id;
    incoming.insert(ref);
    input.incoming.push_back(std::move(kf));
  }
  if (input.incoming.empty()) {
    return FailedPreconditionError("nothing to merge: " +
                                   (spec.session_id ? "session " + std::to_string(*spec.session_id)
                                                    : "version " + std::to_string(other.id)) +
                                   " adds no keyframe to version " + std::to_string(base.id));
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::EdgeRecord> other_edges,
                       store->ListEdges(map_id, other.id));
  for (const storage::EdgeRecord& e : other_edges) {
    if (incoming.count(e.edge.from) || incoming.count(e.edge.to)) {
      input.incoming_edges.push_back(e.edge);
    }
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> other_rooms,
                       store->ListRooms(map_id, other.id));
  input.incoming_rooms = RoomsOf(other_rooms, other_ref_of, &incoming);

  std::map<int32_t, bool> base_room_has_terrain;
  for (const storage::RoomRecord& r : base_rooms)
    base_room_has_terrain[r.room_id] = r.terrain.has_value();
  input.load_submap = [&](const KeyframeRef& ref) -> StatusOr<std::optional<core::GridMap>> {
    auto id = id_of.find(ref);
    if (id == id_of.end()) return std::optional<core::GridMap>();
    StatusOr<core::GridMap> grid = store->GetSubmap(map_id, id->second);
    if (grid.ok()) return std::optional<core::GridMap>(std::move(grid).value());
    if (grid.status().code() == StatusCode::kNotFound) return std::optional<core::GridMap>();
    return grid.status();
  };
  input.load_room_terrain = [&](int32_t room_id) -> StatusOr<std::optional<core::GridMap>> {
    if (!base_room_has_terrain[room_id]) return std::optional<core::GridMap>();
    EXO_ASSIGN_OR_RETURN(core::GridMap grid, store->GetRoomTerrain(map_id, base.id, room_id));
    return std::optional<core::GridMap>(std::move(grid));
  };
  input.progress = progress;

  merge::MergeReport report;
  StatusOr<merge::MergeOutput> merged = merge::MergeIntoBase(input, options.merge, &report);
  json result = ReportJson(report);
  result["inputs"] = inputs;
  if (!merged.ok()) {
    if (failure_json != nullptr) *failure_json = result.dump();
    return merged.status();
  }

  json absorbed = json::array();
  for (const merge::AbsorbedKeyframe& a : merged->absorbed) {
    json row = {a.keyframe.session_id, a.keyframe.seq, id_of.at(a.keyframe), a.anchor.session_id,
                a.anchor.seq};
    for (const json& v : PoseJson(a.T_anchor_keyframe)) row.push_back(v);
    row.push_back(a.room_id);
    absorbed.push_back(std::move(row));
  }
  storage::VersionWrite write;
  write.kind = "merge";
  write.parent_ids = outcome.parent_ids;
  write.description = "merge of " +
                      (spec.session_id ? "session " + std::to_string(*spec.session_id) +
                                             " (version " + std::to_string(other.id) + ")"
                                       : "version " + std::to_string(other.id)) +
                      " into version " + std::to_string(base.id);
  write.parameters_json = json{{"merge", result}, {kAbsorbed, absorbed}}.dump();
  write.content = std::move(merged->content);
  write.expected_latest_id = latest_at_start.id;
  EXO_ASSIGN_OR_RETURN(outcome.version_id, store->WriteVersion(map_id, write));
  result["version_id"] = outcome.version_id;
  result["parents"] = outcome.parent_ids;
  result["reused"] = false;
  outcome.result_json = result.dump();
  return outcome;
}

}  // namespace

StatusOr<MergeOutcome> RunMerge(storage::MapStore* store, const MergeSpec& spec,
                                std::shared_ptr<const pipeline::place::Vocabulary> vocabulary,
                                const MergeJobOptions& options,
                                const std::function<void(const std::string&, double)>& progress,
                                std::string* failure_json) {
  // A version that lands while the merge runs (an upload's commit, a clinician's edit) would be
  // left out of the merge's result, which becomes the latest: the write is refused (Aborted) and
  // the merge made again on what the map holds then.
  constexpr int kAttempts = 3;
  for (int attempt = 1;; ++attempt) {
    StatusOr<MergeOutcome> outcome =
        MergeOnce(store, spec, vocabulary, options, progress, failure_json);
    if (outcome.ok() || outcome.status().code() != StatusCode::kAborted || attempt == kAttempts) {
      return outcome;
    }
  }
}

StatusOr<storage::JobRecord> RunMergeJob(
    storage::MapStore* store, int64_t job_id,
    std::shared_ptr<const pipeline::place::Vocabulary> vocabulary, const MergeJobOptions& options,
    const std::function<void(const std::string&, double)>& progress, double stale_after_s) {
  EXO_ASSIGN_OR_RETURN(storage::JobRecord job, store->GetJob(job_id));
  if (job.kind != "merge") {
    return InvalidArgumentError("job " + std::to_string(job_id) + " is a " + job.kind +
                                " job, not a merge");
  }
  // Earlier runs of the same merge that a crash left running.
  EXO_ASSIGN_OR_RETURN(std::vector<storage::JobRecord> jobs, store->ListJobs(job.map_id));
  for (const storage::JobRecord& j : jobs) {
    if (j.id != job_id && j.kind == "merge" && j.parameters_json == job.parameters_json &&
        storage::IsAbandoned(j, stale_after_s)) {
      EXO_RETURN_IF_ERROR(store->UpdateJob(
          j.id, {.state = storage::JobState::kFailed,
                 .progress = j.progress,
                 .error = "interrupted: no progress for " +
                          std::to_string(static_cast<int>(storage::SecondsSinceUpdate(j))) +
                          " s; rerun as job " + std::to_string(job_id)}));
    }
  }
  EXO_RETURN_IF_ERROR(store->UpdateJob(job_id, {.state = storage::JobState::kRunning}));
  StatusOr<MergeSpec> spec = ParseMergeSpec(job.map_id, job.parameters_json);
  std::string failure_json;
  const StatusOr<MergeOutcome> outcome = [&]() -> StatusOr<MergeOutcome> {
    if (!spec.ok()) return spec.status();
    auto last = std::chrono::steady_clock::now();
    double last_fraction = 0.0;
    auto report = [&](const std::string& stage, double fraction) {
      if (progress) progress(stage, fraction);
      const auto t = std::chrono::steady_clock::now();
      if (fraction - last_fraction >= 0.05 || t - last > std::chrono::seconds(2)) {
        last = t;
        last_fraction = fraction;
        // Progress is advisory: a failure to record it must not fail the merge.
        (void)store->UpdateJob(
            job_id, {.state = storage::JobState::kRunning, .progress = std::min(fraction, 0.99)});
      }
    };
    return RunMerge(store, *spec, std::move(vocabulary), options, report, &failure_json);
  }();
  storage::JobUpdate end;
  if (outcome.ok()) {
    end = {.state = storage::JobState::kSucceeded,
           .progress = 1.0,
           .result_json = outcome->result_json,
           .result_version_id = outcome->version_id};
  } else {
    end = {.state = storage::JobState::kFailed,
           .progress = 1.0,
           .result_json = failure_json,
           .error = outcome.status().message()};
  }
  EXO_RETURN_IF_ERROR(store->UpdateJob(job_id, end));
  return store->GetJob(job_id);
}

StatusOr<std::vector<SessionKeyframePose>> SessionPosesInVersion(storage::MapStore* store,
                                                                 int64_t map_id, int64_t version_id,
                                                                 int64_t session_id) {
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store->GetVersion(map_id, version_id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, version.id));
  std::map<KeyframeRef, core::SE3> pose;
  std::map<int32_t, SessionKeyframePose> out;
  for (const storage::KeyframeRecord& k : keyframes) {
    pose[{k.session_id, k.seq}] = k.T_world_body;
    if (k.session_id == session_id) {
      out[k.seq] = {{k.session_id, k.seq}, k.timestamp_s, k.T_world_body, false};
    }
  }
  EXO_ASSIGN_OR_RETURN(std::vector<StoredAbsorbed> absorbed, ReadAbsorbed(version));
  std::map<int32_t, core::SE3> absorbed_pose;
  for (const StoredAbsorbed& a : absorbed) {
    if (a.keyframe.keyframe.session_id != session_id) continue;
    auto anchor = pose.find(a.keyframe.anchor);
    if (anchor == pose.end()) {
      return DataLossError("version " + std::to_string(version.id) +
                           ": absorbed keyframe's anchor " +
                           std::to_string(a.keyframe.anchor.session_id) + "/" +
                           std::to_string(a.keyframe.anchor.seq) + " is not in the version");
    }
    absorbed_pose[a.keyframe.keyframe.seq] = anchor->second * a.keyframe.T_anchor_keyframe;
  }
  if (!absorbed_pose.empty()) {
    // Their timestamps: from the version the session's commit wrote, which holds all of them.
    EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions, store->ListVersions(map_id));
    auto session_version =
        std::find_if(versions.begin(), versions.end(),
                     [&](const storage::VersionRecord& v) { return v.session_id == session_id; });
    if (session_version == versions.end()) {
      return DataLossError("session " + std::to_string(session_id) + " has no version of its own");
    }
    EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> own,
                         store->ListKeyframes(map_id, session_version->id));
    for (const storage::KeyframeRecord& k : own) {
      auto p = absorbed_pose.find(k.seq);
      if (k.session_id == session_id && p != absorbed_pose.end()) {
        out[k.seq] = {{k.session_id, k.seq}, k.timestamp_s, p->second, true};
      }
    }
  }
  std::vector<SessionKeyframePose> list;
  for (auto& [seq, p] : out) list.push_back(p);
  return list;
}

StatusOr<SessionPositionPairs> SessionPositionsAgainst(storage::MapStore* store, int64_t map_id,
                                                       int64_t version_id, int64_t session_id,
                                                       const core::Trajectory& reference) {
  EXO_ASSIGN_OR_RETURN(std::vector<SessionKeyframePose> poses,
                       SessionPosesInVersion(store, map_id, version_id, session_id));
  SessionPositionPairs pairs;
  for (const SessionKeyframePose& p : poses) {
    StatusOr<core::SE3> at = core::InterpolatePose(reference, p.timestamp_s);
    if (!at.ok()) continue;
    pairs.estimated.push_back(p.T_world_body.translation());
    pairs.reference.push_back(at->translation());
    (p.absorbed ? pairs.absorbed : pairs.kept) += 1;
  }
  return pairs;
}

}  // namespace exo::server
