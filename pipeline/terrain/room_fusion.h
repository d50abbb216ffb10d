// Room-based terrain fusion (paper III-D, eq. 1): the submaps of one room, each placed with its
// node's (optimised) pose, are resampled onto one grid in the map frame, and the fused height of
// a cell is the median of all valid overlapping heights. The median removes outliers of single
// submaps (moving people, partial views) and, being one of the measured values, keeps step edges
// sharp where a mean would smear them.
#ifndef EXO_PIPELINE_TERRAIN_ROOM_FUSION_H_
#define EXO_PIPELINE_TERRAIN_ROOM_FUSION_H_

#include <vector>

#include "core/grid_map.h"
#include "core/se3.h"
#include "core/status.h"

namespace exo::pipeline::terrain {

inline constexpr char kCount[] = "count";  // Heights the median was taken over.

struct PlacedSubmap {
  const core::GridMap* submap = nullptr;  // Layers kElevation (relative to the node), kVariance.
  core::SE3 T_map_node;                   // Only its heading and position are used.
};

struct RoomFusionOptions {
  double resolution_m = 0.0;  // Of the fused grid; 0 = that of the first submap.
  // A submap cell is valid when finite with variance at most this [m^2]. Default (2 cm)^2.
  double max_variance_m2 = 4e-4;
  int min_count = 1;  // Fewer valid heights leave the cell unknown.
  Status Validate() const;
};

// What fusion needs of a submap, at about half the memory: its elevation layer, NaN where a cell
// is not valid for fusion (variance above `max_variance_m2`), and its kHeightBound layer if any.
core::GridMap FusionInput(const core::GridMap& submap, double max_variance_m2);

// Fuses the submaps into one grid in the map frame covering all their valid cells, with layers
// kElevation (the median; for an even count the upper middle value, a measured height) and
// kCount, and, when submaps have free-space bounds, kHeightBound (their median) on cells with no
// height. The grid's origin lies on the resolution's lattice, so fused rooms of one map align.
// Fails when there is no submap, a submap lacks kElevation, or no cell is valid.
StatusOr<core::GridMap> FuseSubmaps(const std::vector<PlacedSubmap>& submaps,
                                    const RoomFusionOptions& options = {});

}  // namespace exo::pipeline::terrain

#endif  // EXO_PIPELINE_TERRAIN_ROOM_FUSION_H_
