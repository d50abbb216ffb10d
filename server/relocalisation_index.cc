#include "server/relocalisation_index.h"

#include <chrono>
#include <map>
#include <string>

namespace exo::server {

StatusOr<std::unique_ptr<pipeline::place::Relocaliser>> LoadRelocaliser(
    storage::MapStore* store, int64_t map_id, std::optional<int64_t> version_id,
    std::shared_ptr<const pipeline::place::Vocabulary> vocabulary,
    const pipeline::place::RelocaliserOptions& options, RelocalisationIndexStats* stats) {
  const auto t0 = std::chrono::steady_clock::now();
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store->GetVersion(map_id, version_id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, version.id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms,
                       store->ListRooms(map_id, version.id));
  std::map<int64_t, std::string> room_of;
  for (const storage::RoomRecord& room : rooms) {
    for (int64_t id : room.keyframe_ids) room_of[id] = room.label;
  }
  auto relocaliser = std::make_unique<pipeline::place::Relocaliser>(std::move(vocabulary), options);
  RelocalisationIndexStats local;
  local.version_id = version.id;
  local.keyframes = keyframes.size();
  for (const storage::KeyframeRecord& kf : keyframes) {
    if (!kf.has_features) continue;
    const std::string where = "keyframe " + std::to_string(kf.id);
    EXO_ASSIGN_OR_RETURN(core::Blob features, store->GetKeyframeFeatures(map_id, kf.id));
    core::Blob bow;
    if (kf.has_bow) {
      EXO_ASSIGN_OR_RETURN(bow, store->GetKeyframeBow(map_id, kf.id));
    }
    auto it = room_of.find(kf.id);
    bool requantised = false;
    Status added = relocaliser->AddStoredKeyframe(
        {kf.session_id, kf.seq}, kf.T_world_body * kf.T_body_camera, features, bow,
        it == room_of.end() ? "" : it->second, &requantised);
    if (!added.ok()) return added.WithContext(where);
    local.requantised += requantised ? 1 : 0;
    local.keyframe_ids[{kf.session_id, kf.seq}] = kf.id;
    ++local.indexed;
  }
  local.load_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (stats != nullptr) *stats = std::move(local);
  return relocaliser;
}

}  // namespace exo::server
