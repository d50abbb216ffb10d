#include "server/terrain_view.h"

#include <cstdio>

#include <algorithm>
#include <vector>

#include "core/grid_mesh.h"
#include "eval/terrain_render.h"
#include "pipeline/terrain/reachability.h"

namespace exo::server {

namespace terrain = pipeline::terrain;

namespace {

std::string Fixed(double value, int decimals) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

}  // namespace

StatusOr<RoomTerrain> LoadRoomTerrain(storage::MapStore* store, int64_t map_id,
                                      std::optional<int64_t> version_id, int32_t room_id) {
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store->GetVersion(map_id, version_id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms,
                       store->ListRooms(map_id, version.id));
  const auto room = std::find_if(rooms.begin(), rooms.end(), [&](const storage::RoomRecord& r) {
    return r.room_id == room_id;
  });
  if (room == rooms.end() || !room->terrain) {
    const auto with_terrain = std::count_if(rooms.begin(), rooms.end(),
                                            [](const storage::RoomRecord& r) { return r.terrain; });
    return NotFoundError("version " + std::to_string(version.id) + " of map " +
                         std::to_string(map_id) + " has no room " + std::to_string(room_id) +
                         " with terrain (" + std::to_string(with_terrain) + " rooms have terrain)");
  }
  RoomTerrain out;
  out.version_id = version.id;
  out.room = *room;
  EXO_ASSIGN_OR_RETURN(out.grid, store->GetRoomTerrain(map_id, version.id, room_id));
  if (!out.grid.HasLayer(terrain::kElevation)) {
    return DataLossError("room " + std::to_string(room_id) + "'s terrain has no '" +
                         terrain::kElevation + "' layer");
  }
  return out;
}

Status CheckStrideCells(double stride_m, const core::GridMap& grid, int32_t room_id) {
  const double cells = stride_m / grid.resolution_m();
  if (!(cells <= kMaxStrideCells)) {
    char text[160];
    std::snprintf(text, sizeof(text),
                  "a stride of %.3g m is %.0f cells of room %d's terrain (%.3g m cells); at most "
                  "%.0f",
                  stride_m, cells, room_id, grid.resolution_m(), kMaxStrideCells);
    return InvalidArgumentError(text);
  }
  return Status::Ok();
}

StatusOr<core::GridMap> ComputeRoomTraversability(storage::MapStore* store, int64_t map_id,
                                                  const RoomTerrain& room,
                                                  const terrain::StepTraversabilityOptions& step,
                                                  size_t* unreachable_zeroed) {
  EXO_RETURN_IF_ERROR(step.Validate());
  EXO_RETURN_IF_ERROR(CheckStrideCells(step.stride_m, room.grid, room.room.room_id));
  // Reachability starts from where the patient walked: every keyframe of the version.
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, room.version_id));
  std::vector<Eigen::Vector3d> walked;
  walked.reserve(keyframes.size());
  for (const storage::KeyframeRecord& k : keyframes) walked.push_back(k.T_world_body.translation());
  return terrain::ReachableStepTraversability(room.grid, walked, step, unreachable_zeroed);
}

StatusOr<TerrainPicture> RenderRoomTerrain(
    storage::MapStore* store, int64_t map_id, const RoomTerrain& room,
    const std::optional<terrain::StepTraversabilityOptions>& step, int pixels_per_cell) {
  const core::GridMap& grid = room.grid;
  eval::TerrainRenderOptions render;
  render.pixels_per_cell =
      pixels_per_cell > 0 ? pixels_per_cell
                          : std::clamp(1200 / std::max({grid.size_x(), grid.size_y(), 1}), 1, 8);
  TerrainPicture out;
  if (!step) {
    EXO_ASSIGN_OR_RETURN(out.png, eval::RenderGridPng(grid, terrain::kElevation, render));
    out.label = "elevation [m]";
    return out;
  }
  EXO_ASSIGN_OR_RETURN(core::GridMap t, ComputeRoomTraversability(store, map_id, room, *step,
                                                                  &out.unreachable_zeroed));
  render.colouring = eval::TerrainColouring::kTraversability;
  render.label = out.label = "traversability, s* " + Fixed(step->stride_m, 2) + " m, h* " +
                             Fixed(step->step_height_m, 2) + " m";
  EXO_ASSIGN_OR_RETURN(out.png, eval::RenderGridPng(t, terrain::kTraversability, render));
  return out;
}

StatusOr<std::string> RenderRoomOverlay(
    storage::MapStore* store, int64_t map_id, const RoomTerrain& room,
    const std::optional<terrain::StepTraversabilityOptions>& step, double low, double high) {
  if (!step) {
    return eval::RenderGridOverlayPng(room.grid, terrain::kElevation,
                                      eval::TerrainColouring::kElevation, low, high);
  }
  EXO_ASSIGN_OR_RETURN(core::GridMap t, ComputeRoomTraversability(store, map_id, room, *step));
  return eval::RenderGridOverlayPng(t, terrain::kTraversability,
                                    eval::TerrainColouring::kTraversability, 0.0, 1.0);
}

std::string RoomTerrainPly(const RoomTerrain& room, size_t* triangles) {
  const core::TriangleMesh mesh = core::GridToMesh(room.grid, terrain::kElevation);
  if (triangles != nullptr) *triangles = mesh.triangles.size();
  return core::EncodeMeshPly(mesh);
}

}  // namespace exo::server
