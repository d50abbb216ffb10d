// Multi-session merging (issue 9): folds the keyframes of another version (a newly recorded
// session, or another branch of the map) into a base version of the same home.
//
//  1. Every incoming keyframe with place features is relocalised against the base map (bag of
//     words candidates, PnP, the relocaliser's gates). Each verified fix implies an alignment of
//     the incoming frame to the base frame, T_base_incoming = T_fix * T_incoming^-1.
//  2. Consensus over the whole session: the alignment that most fixes agree with (within a
//     tolerance that grows with the path walked between them, for the incoming odometry's drift).
//     It must be supported by enough fixes, from several map keyframes spread along the path, by
//     most of all fixes, and no rival alignment may have comparable support; otherwise the merge
//     fails with the reason (another home, too few matches, an inconsistent consensus).
//  3. The joint graph: base keyframes held fixed (the map does not move for a visitor), incoming
//     keyframes at the aligned poses with their own edges (or odometry edges from their recorded
//     poses) and one inter-session edge per consensus fix, optimised with the pose graph's robust
//     loss and chi-square gate.
//  4. Bounded growth: an incoming keyframe whose place and view an earlier kept keyframe already
//     covers (the keyframe selector's own spacing: within `redundant_distance_m`, viewing within
//     `redundant_angle_deg`) is absorbed: it leaves the version's graph but stays in the session's
//     raw data, and its submap still feeds the terrain through its pose relative to that anchor
//     keyframe (recorded, so later merges re-fuse it too). The graph keeps the kept keyframes'
//     connectivity through absorbed ones by composed edges.
//  5. Rooms: an incoming room is the same physical room as the base room most of its keyframes lie
//     nearest to (same floor); otherwise a new room. Matched rooms keep the base's id and label.
//  6. Terrain: each room touched by incoming keyframes is re-fused (paper eq. 1, median) from the
//     submaps of all sessions at the merged poses. Where the incoming submaps alone disagree with
//     the base's terrain by more than `change_threshold_m` over a connected area of at least
//     `min_change_cells` cells (furniture moved), the incoming heights win and the change is
//     reported.
#ifndef EXO_PIPELINE_MERGE_SESSION_MERGE_H_
#define EXO_PIPELINE_MERGE_SESSION_MERGE_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera_model.h"
#include "core/grid_map.h"
#include "core/map_sink.h"
#include "core/se3.h"
#include "core/status.h"
#include "pipeline/graph/odometry_edges.h"
#include "pipeline/graph/pose_graph.h"
#include "pipeline/place/features.h"
#include "pipeline/terrain/room_fusion.h"

namespace exo::pipeline::place {
class Relocaliser;
}

namespace exo::pipeline::merge {

struct MergeOptions {
  // Consensus. A fix agrees with an alignment when the keyframe's aligned pose is within
  // consensus_m + consensus_per_m x (path walked between the fix and the hypothesis' fix) and
  // consensus_deg + consensus_deg_per_m x (that path). Defaults: 0.1 m + 3%, 3 deg + 1 deg/m
  // (the odometry edge model's drift, pipeline/graph/odometry_edges.h).
  double consensus_m = 0.1;
  double consensus_per_m = 0.03;
  double consensus_deg = 3.0;
  double consensus_deg_per_m = 1.0;
  int min_consensus_fixes = 5;          // Fixes supporting the alignment. Default: 5.
  int min_consensus_map_keyframes = 3;  // Distinct map keyframes they matched. Default: 3.
  double min_consensus_path_m = 1.0;    // Path between the first and last of them. Default: 1 m.
  double min_consensus_fraction = 0.5;  // Of all verified fixes. Default: 0.5.
  // A rival alignment (its fixes disagree with the best) supported by this fraction of the best's
  // fixes makes the alignment ambiguous. Default: 0.5.
  double max_rival_fraction = 0.5;
  // After the consensus, the keyframes without a fix are relocalised again with their aligned pose
  // as the prior (only map keyframes near it are candidates, so a weaker but right match is not
  // outscored by a far look-alike); fixes that agree with the alignment become edges too.
  // Default: on.
  bool guided_pass = true;
  // Inter-session edges: the fix's covariance floored at these sigmas (as loop edges).
  double min_sigma_m = 0.02;
  double min_sigma_deg = 1.0;
  graph::OdometryEdgeOptions odometry;  // For incoming keyframes without odometry edges.
  graph::PoseGraphOptions graph;
  // Bounded growth (the keyframe selector's defaults: 0.3 m, 15 degrees; and the same floor).
  double redundant_distance_m = 0.3;
  double redundant_angle_deg = 15.0;
  double redundant_height_m = 0.5;
  // Rooms: votes of incoming keyframes whose nearest base keyframe lies within room_match_m
  // (and 1 m in height) for that keyframe's room. An incoming room matches the base room with the
  // most votes when they are at least room_match_fraction of its keyframes, or, for a room of the
  // same label, of the votes cast (two walks through one hall may overlap only at one end).
  // Defaults: 2 m, 0.5.
  double room_match_m = 2.0;
  double room_match_fraction = 0.5;
  // Terrain changes. Defaults: 5 cm (above the fused terrain's error: p90 1.85 cm in the paper),
  // 25 cells (0.01 m^2 at 2 cm: a chair leg is not a change, a moved chair is).
  // A cell is compared only where both grids fused at least min_change_count heights and are
  // level within change_flatness_m over its 3x3 neighbourhood (walls and edges take whatever
  // height a view saw), and a difference above max_change_m is another level of a multi-floor
  // room (a landing over a corridor), not a change. And a changed area must have been seen by
  // both sessions from one level (nearest keyframes within redundant_height_m in height), with
  // the lower of its heights at most change_max_above_body_m above their bodies (a platform's
  // underside seen from below is not its top seen from above). Defaults: 2 heights, 2 cm, 2 m,
  // 1.5 m.
  double change_threshold_m = 0.05;
  int min_change_cells = 25;
  int min_change_count = 2;
  double change_flatness_m = 0.02;
  double max_change_m = 2.0;
  double change_max_above_body_m = 1.5;
  terrain::RoomFusionOptions room_fusion;
  int threads = 2;  // Relocalisation threads. Default: 2.

  Status Validate() const;
};

// A keyframe as the merge sees it.
struct MergeKeyframe {
  core::KeyframeRef ref;
  core::SE3 T_world_body;       // In its version.
  core::SE3 T_world_body_odom;  // As its session recorded it.
  core::SE3 T_body_camera;
  core::CameraIntrinsics intrinsics;
  // Incoming keyframes only (empty: it cannot be relocalised, only carried by its edges).
  std::vector<place::Feature> features;
  std::vector<uint32_t> words;
};

// A keyframe left out of a version's graph, placed relative to a kept one.
struct AbsorbedKeyframe {
  core::KeyframeRef keyframe;
  core::KeyframeRef anchor;
  core::SE3 T_anchor_keyframe;  // Body to body.
  int32_t room_id = -1;         // In the version; -1 = none.
};

struct MergeInput {
  const place::Relocaliser* base_map = nullptr;  // The base version's keyframes.
  std::vector<MergeKeyframe> base;               // Its keyframes at its poses.
  std::vector<core::GraphEdge> base_edges;
  std::vector<core::RoomData> base_rooms;  // Without terrain (see load_room_terrain).
  std::vector<AbsorbedKeyframe> base_absorbed;
  std::vector<MergeKeyframe> incoming;  // In time order per session.
  std::vector<core::GraphEdge> incoming_edges;
  std::vector<core::RoomData> incoming_rooms;  // Naming incoming keyframes.
  // A keyframe's terrain submap (nullopt: it has none).
  std::function<StatusOr<std::optional<core::GridMap>>(const core::KeyframeRef&)> load_submap;
  // A base room's fused terrain (nullopt: it has none).
  std::function<StatusOr<std::optional<core::GridMap>>(int32_t room_id)> load_room_terrain;
  // (stage, fraction 0..1 of the whole merge); may be empty.
  std::function<void(const std::string&, double)> progress;
};

struct TerrainChange {
  int32_t room_id = 0;
  int cells = 0;
  double area_m2 = 0.0;
  double max_abs_change_m = 0.0;  // Largest |incoming - base| height.
  Eigen::Vector2d min_xy = Eigen::Vector2d::Zero();
  Eigen::Vector2d max_xy = Eigen::Vector2d::Zero();
};

struct MergeReport {
  size_t incoming_keyframes = 0;
  size_t relocalised = 0;  // Verified fixes against the base.
  size_t consensus_fixes = 0;
  size_t consensus_map_keyframes = 0;
  double consensus_path_m = 0.0;
  size_t rival_fixes = 0;   // Support of the best alignment that disagrees with the chosen one.
  size_t guided_fixes = 0;  // Added by the guided pass (agreeing with the consensus).
  core::SE3 T_base_incoming;
  size_t inter_session_edges = 0;  // Accepted by the graph.
  size_t inter_session_rejected = 0;
  size_t kept = 0;  // Incoming keyframes in the version's graph.
  size_t absorbed = 0;
  size_t rooms_matched = 0;
  size_t rooms_added = 0;
  std::vector<std::pair<int32_t, int32_t>> room_map;  // (incoming room, merged room).
  std::vector<TerrainChange> changes;
  double relocalise_s = 0.0;
  double optimise_s = 0.0;
  double terrain_s = 0.0;
};

struct MergeOutput {
  core::VersionContent content;            // The merged version: base + kept incoming keyframes.
  std::vector<AbsorbedKeyframe> absorbed;  // Base's and this merge's.
  // Optimised poses of every incoming keyframe, kept or absorbed, in input order.
  std::vector<core::VersionContent::Pose> incoming_poses;
  MergeReport report;
};

// FailedPrecondition, with the reason and the figures behind it, when the incoming keyframes
// cannot be aligned to the base; `report` (when given) then holds what was measured.
// InvalidArgument on malformed input.
StatusOr<MergeOutput> MergeIntoBase(const MergeInput& input, const MergeOptions& options,
                                    MergeReport* report = nullptr);

}  // namespace exo::pipeline::merge

#endif  // EXO_PIPELINE_MERGE_SESSION_MERGE_H_
