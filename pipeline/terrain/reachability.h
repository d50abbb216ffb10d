// Which cells of a room's terrain the patient can reach from where the sensor has walked: a flood
// fill over cells the patient can step on (traversability above a threshold), 8-connected, from
// seed cells under the walked positions. Gaps of unknown cells (camera shadows, the ground under
// the walker) are bridged when at most `max_gap_m` across and the known cells on both sides differ
// in height by at most the step height, and no unknown cell on the way has a free-space bound
// (kHeightBound) more than the step height below (a drop in a shadow); a known cell that cannot
// be stepped on blocks. Traversability (eq. 2-3) is local: the top of a table is
// flat and scores 1, yet nobody walks onto it; reachability removes such islands. The same fill
// from a chosen start answers "which rooms can this patient reach" (the accessibility report).
#ifndef EXO_PIPELINE_TERRAIN_REACHABILITY_H_
#define EXO_PIPELINE_TERRAIN_REACHABILITY_H_

#include <vector>

#include <Eigen/Core>

#include "core/grid_map.h"
#include "core/status.h"
#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::terrain {

inline constexpr char kReachable[] = "reachable";  // 1 reachable, 0 not; NaN unknown.

struct ReachabilityOptions {
  double threshold = 0.5;  // A cell can be stepped on when its traversability exceeds this.
  // A walked position (of the body, which rides on the leg above the ground it walks on) seeds
  // the steppable cell nearest to it in x-y within `seed_radius_m` whose height lies between
  // `max_seed_below_m` below and `max_seed_above_m` above the position: a table top above the
  // body or the floor below a platform's edge is not where the walker stands. A wider radius
  // lets a walker on a platform seed a nearby table top (measured on lab-stairs at 1 m).
  double seed_radius_m = 0.5;
  double max_seed_above_m = 0.0;
  double max_seed_below_m = 1.0;
  double max_gap_m = 1.0;      // Longest run of unknown cells bridged [m]; 0 = none.
  double step_height_m = 0.2;  // h*: largest height change across a bridged gap [m].
  Status Validate() const;
};

// A grid of `terrain`'s geometry with layer kReachable. `terrain` has kElevation (and may have
// kHeightBound); `traversability`, of the same geometry, kTraversability (StepTraversability's
// result). Positions are in the grids' frame [m]; those with no seed cell nearby are skipped.
// InvalidArgument for bad options, missing layers or different geometries.
StatusOr<core::GridMap> Reachability(const core::GridMap& terrain,
                                     const core::GridMap& traversability,
                                     const std::vector<Eigen::Vector3d>& walked_positions,
                                     const ReachabilityOptions& options = {});

// Sets the traversability of steppable cells that are not reachable (islands) to 0, in place;
// cells at or below the threshold keep their score. Returns how many cells it set.
StatusOr<size_t> ZeroUnreachable(const core::GridMap& terrain, core::GridMap* traversability,
                                 const std::vector<Eigen::Vector3d>& walked_positions,
                                 const ReachabilityOptions& options = {});

// What a patient can step on and reach: StepTraversability of `terrain` with `step`, then
// ZeroUnreachable from the walked positions, bridging gaps with the same h* (the threshold and
// seeding as ReachabilityOptions' defaults). `zeroed`, when given, gets the islands' cell count.
StatusOr<core::GridMap> ReachableStepTraversability(
    const core::GridMap& terrain, const std::vector<Eigen::Vector3d>& walked_positions,
    const StepTraversabilityOptions& step, size_t* zeroed = nullptr);

}  // namespace exo::pipeline::terrain

#endif  // EXO_PIPELINE_TERRAIN_REACHABILITY_H_
