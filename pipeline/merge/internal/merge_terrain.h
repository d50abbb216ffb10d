// Rooms and terrain of a merge (session_merge.h steps 5-6), after the graph has placed the incoming
// keyframes.
#ifndef EXO_PIPELINE_MERGE_INTERNAL_MERGE_TERRAIN_H_
#define EXO_PIPELINE_MERGE_INTERNAL_MERGE_TERRAIN_H_

#include <map>
#include <vector>

#include "core/grid_map.h"
#include "pipeline/merge/session_merge.h"

namespace exo::pipeline::merge::internal {

// Matches the incoming rooms to the base's, writes out->content.rooms (with terrain) and the
// rooms of out->absorbed entries this merge added, and the report's room and change figures.
// `pose`: merged body poses of every base and incoming keyframe.
Status MergeRoomsAndTerrain(const MergeInput& input, const MergeOptions& options,
                            const std::map<core::KeyframeRef, core::SE3>& pose, MergeOutput* out);

// Where `incoming` (heights of the new session alone) differs from `base` by more than the
// threshold over a 4-connected area of at least min_change_cells cells of `merged` (with the
// filters of MergeOptions; `*_bodies`: the keyframes' body positions, for the level filter), sets
// merged's elevation to the incoming height and reports the area. Where the two differ by more
// than max_change_m (two levels of a room, one seen by each session), merged keeps the base's
// height. All grids have kElevation.
std::vector<TerrainChange> ApplyTerrainChanges(const core::GridMap& base,
                                               const core::GridMap& incoming, int32_t room_id,
                                               const std::vector<Eigen::Vector3d>& base_bodies,
                                               const std::vector<Eigen::Vector3d>& incoming_bodies,
                                               const MergeOptions& options, core::GridMap* merged);

}  // namespace exo::pipeline::merge::internal

#endif  // EXO_PIPELINE_MERGE_INTERNAL_MERGE_TERRAIN_H_
