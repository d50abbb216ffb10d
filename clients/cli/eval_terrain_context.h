// Shared by `exosense eval terrain` and `eval traversability`: their common flags, and the
// evaluation context they load -- the dataset's scene, the store's rooms with terrain, the
// map-to-simulator frame alignment and the region of interest.
//
// Frames: the map's world frame (odometry) and the simulator's world are both gravity-aligned and
// differ by a yaw and a translation. T_gt_map is fitted (4-DoF least squares, eval/yaw_alignment.h)
// to the chosen session's keyframe positions against the dataset's groundtruth.txt at the same
// timestamps (within 20 ms); the commands then move the ground truth into the map frame (scan
// points; label look-ups through T_gt_map) rather than resampling the estimated grids.
//
// Region "stairs": the union of the scene's flights, each its footprint (steps * run long, width
// wide) extended by 0.5 m before the first and after the last step, so that the bottom and top
// landings with the first riser's foot and the last riser's top edge are in, and by 0.1 m on both
// sides (the side walls' feet). Region "all": everywhere.
#ifndef EXO_CLIENTS_CLI_EVAL_TERRAIN_CONTEXT_H_
#define EXO_CLIENTS_CLI_EVAL_TERRAIN_CONTEXT_H_

#include <cstdint>
#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "clients/cli/flags.h"
#include "core/grid_map.h"
#include "core/status.h"
#include "eval/terrain_eval.h"
#include "eval/yaw_alignment.h"
#include "sim/scene.h"
#include "storage/map_store.h"

namespace exo::cli {

inline constexpr double kStairLandingMarginM = 0.5;
inline constexpr double kStairSideMarginM = 0.1;
inline constexpr double kKeyframeMaxTimeDifferenceS = 0.02;

struct TerrainEvalFlags {
  std::string dataset, db, map, version = "latest", session = "auto", region = "all";
  bool json = false;
};

// Registers --dataset, --db, --map (required), --version, --session, --region, --json.
void AddTerrainEvalFlags(FlagSet& flags, TerrainEvalFlags* f);
// InvalidArgument naming the flag (exit code 2): --region, --version or --session malformed.
Status CheckTerrainEvalFlags(const TerrainEvalFlags& f);

struct RoomTerrain {
  storage::RoomRecord record;
  core::GridMap grid;  // Has layer pipeline::terrain::kElevation.
};

struct TerrainEvalContext {
  sim::SceneSpec scene;
  std::string map_name;
  int64_t map_id = 0, version_id = 0, session_id = 0;
  eval::YawAlignment alignment;         // T_target_source = T_gt_map.
  size_t keyframes = 0;                 // Of the aligned session.
  std::vector<Eigen::Vector3d> walked;  // Positions of all the version's keyframes (map frame).
  std::vector<RoomTerrain> rooms;
  // With `with_submaps`: each keyframe's submap alone, placed in the map frame with its node's
  // pose (the same resampling as room fusion), layer kElevation: terrain before fusion.
  std::vector<core::GridMap> placed_submaps;
  eval::RegionXy region;  // In the ground-truth frame; empty = everywhere.
};

// Reads scene.json and groundtruth.txt of --dataset and the version's keyframes and rooms with
// terrain from --db (read-only). Errors name the file, map, version, session or room: a missing
// folder or file, an unknown map or version, fewer than 2 keyframes matching ground truth in time,
// no room with terrain, a room without an elevation layer, --region stairs in a scene without
// stairs. --session auto: the version's only session, else the one whose source is --dataset.
StatusOr<TerrainEvalContext> LoadTerrainEvalContext(const TerrainEvalFlags& f,
                                                    bool with_submaps = false);

// Report pieces shared by both commands.
nlohmann::json AlignmentJson(const TerrainEvalContext& c);
nlohmann::json RoomJson(const storage::RoomRecord& room);
void PrintAlignment(const TerrainEvalContext& c, std::ostream& out);

// One grid, at the finest room resolution, spanning the finite cells of `layer` over all rooms'
// grids; each cell the mean of the rooms' finite values (kMean) or the first room's (kFirst, for
// categories).
enum class RoomMerge { kMean, kFirst };
core::GridMap MergeRoomGrids(const std::vector<core::GridMap>& grids, const std::string& layer,
                             RoomMerge rule);

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_EVAL_TERRAIN_CONTEXT_H_
