// Versions written by editing another: a clinician's correction of a room's label. The new version
// (kind "edit") is its parent's content with the change, written in one transaction; blobs are
// shared, so it costs a few rows.
#ifndef EXO_SERVER_VERSION_EDIT_H_
#define EXO_SERVER_VERSION_EDIT_H_

#include <cstdint>
#include <optional>
#include <string>

#include "core/status.h"
#include "storage/map_store.h"

namespace exo::server {

// 1-64 characters of a-z, 0-9, '_' and '-' (the room classes' spelling, e.g. "living_room").
Status ValidateRoomLabel(const std::string& label);

struct RelabelResult {
  int64_t version_id = 0;
  bool created = false;  // False when the room already had the label: nothing was written.
};

// Writes a version whose parent is `version_id` (nullopt = latest) with room `room_id` labelled
// `label`, and audits it as `actor`. NotFound for an unknown version or room; Aborted (409)
// when `version_id` is not the latest (someone else wrote a version since it was read).
StatusOr<RelabelResult> RelabelRoom(storage::MapStore* store, int64_t map_id,
                                    std::optional<int64_t> version_id, int32_t room_id,
                                    const std::string& label, const std::string& actor);

}  // namespace exo::server

#endif  // EXO_SERVER_VERSION_EDIT_H_
