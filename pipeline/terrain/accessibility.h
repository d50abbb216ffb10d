// The accessibility report of a home for one patient (stride s*, step height h*): which rooms the
// patient can reach from a start room, walking over cells they can step on and climbing stairs
// whose risers are within h*, and the places that stop them (thresholds, steps) with their
// measured heights.
//
// Each room has its own fused terrain grid (they overlap at doorways, and a stairwell's spans two
// floors). The patient's reach is a flood fill (Reachability) in every room's grid, started from
// where the walker first stood in the start room and carried from room to room where two grids
// overlap at the same height, until nothing changes. A cell is a room's own when the nearest
// place the walker stood on its level (within 1.5 m) is one of the room's keyframes; a room is
// reachable when the patient reaches at least min_room_area_m2 of its own cells (a sliver
// beyond a doorway is not the room), and complete when the patient also gets within 0.5 m of
// every place the walker stood in it.
//
// A blocking place is a cluster of cells the walker got past but the patient cannot step on: the
// cells reachable from the walked positions with a generous step height (max_barrier_m, a step
// and not furniture or a wall) that are not steppable for the patient, touching both the
// patient's reach and walked floor the patient does not reach. Its height is the median step
// height (eq. 2) of its cells beside the patient's reach: the first riser or the threshold.
#ifndef EXO_PIPELINE_TERRAIN_ACCESSIBILITY_H_
#define EXO_PIPELINE_TERRAIN_ACCESSIBILITY_H_

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/grid_map.h"
#include "core/status.h"
#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::terrain {

struct AccessibilityRoom {
  int32_t room_id = 0;
  std::string label;
  int32_t floor = 0;
  // Fused terrain (kElevation, optionally kHeightBound), in the map frame; a room without
  // terrain has an empty grid (size 0) and is reached by nothing.
  core::GridMap terrain;
  // Body positions of the room's keyframes, in walking order.
  std::vector<Eigen::Vector3d> walked;
};

struct AccessibilityOptions {
  StepTraversabilityOptions step;  // The patient: s* and h*.
  double threshold = 0.5;          // Steppable: traversability above this.
  double max_barrier_m = 0.3;      // Highest step still reported as a blocking place [m].
  double min_room_area_m2 = 0.25;  // Own area a room needs reached to be reachable [m^2].
  Status Validate() const;
};

struct RoomAccess {
  int32_t room_id = 0;
  std::string label;
  int32_t floor = 0;
  int walked_places = 0;         // The room's keyframes standing on (within 0.5 m of) its terrain.
  int reached_places = 0;        // ... of them the patient gets within 0.5 m of.
  double reached_area_m2 = 0.0;  // Of the room's own cells, the patient's reach.
  bool reachable = false;
  bool complete = false;
};

struct BlockingPlace {
  int32_t room_id = 0;  // The room whose terrain shows it.
  int32_t floor = 0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // Of its cells beside the reach [m].
  Eigen::Vector2d min_xy = Eigen::Vector2d::Zero();  // Bounds of the whole cluster [m].
  Eigen::Vector2d max_xy = Eigen::Vector2d::Zero();
  double height_m = 0.0;  // Median step height beside the reach.
  int cells = 0;
};

struct AccessibilityReport {
  int32_t start_room_id = 0;
  std::vector<RoomAccess> rooms;        // In the order given.
  std::vector<BlockingPlace> blocking;  // Largest first; one per place (overlapping grids merged).
  int passes = 0;                       // Room-to-room propagation rounds.
};

// InvalidArgument for bad options, an unknown start room, or a start room without terrain or
// without a walked position on it. A patient who cannot stand where the walker stood in the start
// room reaches nothing: every room unreachable.
StatusOr<AccessibilityReport> Accessibility(const std::vector<AccessibilityRoom>& rooms,
                                            int32_t start_room_id,
                                            const AccessibilityOptions& options = {});

}  // namespace exo::pipeline::terrain

#endif  // EXO_PIPELINE_TERRAIN_ACCESSIBILITY_H_
