#include "server/version_edit.h"

#include "api/session_conversions.h"

#include <algorithm>
#include <nlohmann/json.hpp>
#include <vector>

namespace exo::server {

Status ValidateRoomLabel(const std::string& label) {
  if (label.empty()) return InvalidArgumentError("a room label is 1-64 characters, got 0");
  return api::ValidateLabel(label, "a room label");
}

StatusOr<RelabelResult> RelabelRoom(storage::MapStore* store, int64_t map_id,
                                    std::optional<int64_t> version_id, int32_t room_id,
                                    const std::string& label, const std::string& actor) {
  EXO_RETURN_IF_ERROR(ValidateRoomLabel(label));
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord parent, store->GetVersion(map_id, version_id));
  // An edit goes on top of the latest version only: one made on an older version would become the
  // latest without what came after it (a merge, another clinician's correction).
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord latest, store->GetVersion(map_id, std::nullopt));
  if (latest.id != parent.id) {
    return AbortedError("version " + std::to_string(parent.id) +
                        " is not the latest version of map " + std::to_string(map_id) + " (" +
                        std::to_string(latest.id) +
                        " is): open the latest version and correct it there");
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms, store->ListRooms(map_id, parent.id));
  const auto room = std::find_if(rooms.begin(), rooms.end(), [&](const storage::RoomRecord& r) {
    return r.room_id == room_id;
  });
  if (room == rooms.end()) {
    return NotFoundError("version " + std::to_string(parent.id) + " of map " +
                         std::to_string(map_id) + " has no room " + std::to_string(room_id));
  }
  if (room->label == label) return RelabelResult{parent.id, false};

  // The parent's content, as references.
  storage::VersionWrite write;
  write.kind = "edit";
  write.parent_ids = {parent.id};
  write.expected_latest_id = parent.id;  // The check above, again where it holds: in the write.
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, parent.id));
  std::map<int64_t, core::KeyframeRef> ref_of;
  for (const storage::KeyframeRecord& k : keyframes) {
    const core::KeyframeRef ref{k.session_id, k.seq};
    ref_of[k.id] = ref;
    write.content.poses.push_back({ref, k.T_world_body});
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::EdgeRecord> edges, store->ListEdges(map_id, parent.id));
  for (const storage::EdgeRecord& e : edges) write.content.edges.push_back(e.edge);
  for (const storage::RoomRecord& r : rooms) {
    core::RoomData data{
        .room_id = r.room_id, .label = r.room_id == room_id ? label : r.label, .floor = r.floor};
    for (int64_t id : r.keyframe_ids) {
      auto it = ref_of.find(id);
      if (it == ref_of.end()) {
        return DataLossError("room " + std::to_string(r.room_id) + " of version " +
                             std::to_string(parent.id) + " names keyframe " + std::to_string(id) +
                             ", which the version does not hold");
      }
      data.keyframes.push_back(it->second);
    }
    if (r.terrain) {
      EXO_ASSIGN_OR_RETURN(data.terrain, store->GetRoomTerrain(map_id, parent.id, r.room_id));
    }
    write.content.rooms.push_back(std::move(data));
  }
  // The parent's parameters (a merge's absorbed keyframes among them) stay, with the edit added.
  nlohmann::json parameters = nlohmann::json::parse(parent.parameters_json, nullptr, false);
  if (!parameters.is_object()) parameters = nlohmann::json::object();
  const nlohmann::json edit = {
      {"room_id", room_id}, {"label", label}, {"previous_label", room->label}, {"by", actor}};
  parameters["edit"] = edit;
  write.parameters_json = parameters.dump();
  write.description = "room " + std::to_string(room_id) + " relabelled '" + room->label + "' -> '" +
                      label + "' by " + actor;
  EXO_ASSIGN_OR_RETURN(int64_t id, store->WriteVersion(map_id, write));
  nlohmann::json details = edit;
  details["version_id"] = id;
  details["parent_id"] = parent.id;
  EXO_RETURN_IF_ERROR(store->AppendAudit({.actor = actor,
                                          .action = "room.relabel",
                                          .map_id = map_id,
                                          .details_json = details.dump()}));
  return RelabelResult{id, true};
}

}  // namespace exo::server
