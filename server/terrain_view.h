// A stored room's terrain as people look at it: its elevation, or one patient's traversability
// (stride s*, step height h*, with reachability from the version's keyframes), rendered as a PNG
// with legend and scale bar, or its surface as a PLY mesh. The one implementation behind
// `exosense terrain` and the server's terrain route, so that both give the same picture.
#ifndef EXO_SERVER_TERRAIN_VIEW_H_
#define EXO_SERVER_TERRAIN_VIEW_H_

#include <cstdint>
#include <optional>
#include <string>

#include "core/grid_map.h"
#include "core/status.h"
#include "pipeline/terrain/traversability.h"
#include "storage/map_store.h"

namespace exo::server {

struct RoomTerrain {
  int64_t version_id = 0;
  storage::RoomRecord room;
  core::GridMap grid;  // The room's fused terrain (has the elevation layer).
};

// The room's terrain in a version (nullopt = latest). NotFound naming the version and room when
// the room does not exist or has no terrain; DataLoss when the stored grid lacks elevation.
StatusOr<RoomTerrain> LoadRoomTerrain(storage::MapStore* store, int64_t map_id,
                                      std::optional<int64_t> version_id, int32_t room_id);

// A stride in cells beyond this is refused (InvalidArgument): traversability's work per cell grows
// with its square. 1 m at the finest grid uploads may have (1 cm, api::kMinGridResolutionM).
inline constexpr double kMaxStrideCells = 100.0;
Status CheckStrideCells(double stride_m, const core::GridMap& grid, int32_t room_id);

// This patient's traversability over the room (layer kTraversability), with islands unreachable
// from the version's keyframes set to 0 (*unreachable_zeroed gets their cell count).
// InvalidArgument for bad step options.
StatusOr<core::GridMap> ComputeRoomTraversability(
    storage::MapStore* store, int64_t map_id, const RoomTerrain& terrain,
    const pipeline::terrain::StepTraversabilityOptions& step, size_t* unreachable_zeroed = nullptr);

struct TerrainPicture {
  std::string png;                // PNG bytes.
  std::string label;              // The colour bar's title.
  size_t unreachable_zeroed = 0;  // Traversability: cells of islands nobody can walk onto.
};

// The elevation (step = nullopt) or this patient's traversability, as a PNG. pixels_per_cell 0
// fits the longer side to about 1,200 px. InvalidArgument for bad step options.
StatusOr<TerrainPicture> RenderRoomTerrain(
    storage::MapStore* store, int64_t map_id, const RoomTerrain& terrain,
    const std::optional<pipeline::terrain::StepTraversabilityOptions>& step,
    int pixels_per_cell = 0);

// The same as an overlay for a map viewer (eval::RenderGridOverlayPng): elevation coloured over
// [low, high], or this patient's traversability over 0..1.
StatusOr<std::string> RenderRoomOverlay(
    storage::MapStore* store, int64_t map_id, const RoomTerrain& terrain,
    const std::optional<pipeline::terrain::StepTraversabilityOptions>& step, double low,
    double high);

// The room's elevation as a binary PLY triangle mesh (map frame); *triangles gets their count.
std::string RoomTerrainPly(const RoomTerrain& terrain, size_t* triangles = nullptr);

}  // namespace exo::server

#endif  // EXO_SERVER_TERRAIN_VIEW_H_
