// Rolling local 2.5D elevation map after Fankhauser et al. 2018 ("Probabilistic terrain mapping
// for mobile robots with uncertain localization", RA-L; the ANYbotics elevation_mapping package):
// per-cell height and variance in a gravity-aligned world frame, Kalman-style fusion of height
// measurements whose variance comes from a range-dependent depth noise model, and a window that
// follows the sensor without copying the grid (a circular buffer indexed by global cell index).
//
// Update rule per measurement (z, sigma^2) of a cell with estimate (h, var):
//  - unknown cell: h = z, var = sigma^2;
//  - |z - h| / sqrt(var) <= mahalanobis_threshold: Kalman fusion,
//      h = (var z + sigma^2 h) / (var + sigma^2), var = var sigma^2 / (var + sigma^2);
//  - clearly higher (z > h) in a later scan, or in the same scan: replaced, h = z, var = sigma^2
//    (a new obstacle; and within one scan the top surface wins);
//  - clearly lower, same scan: ignored (the point lies under the cell's top surface, e.g. a step's
//    riser seen through the cell of its edge);
//  - clearly lower, later scan: var += multi_height_noise (the paper's handling: the estimate
//    loses confidence, so repeated lower measurements take over once they agree with it — a
//    removed obstacle fades out instead of staying forever or flickering).
// Variances are kept within [min_variance, max_variance].
//
// Free space (AddFreeSpace): a depth ray from the camera to what it hit passed above every cell it
// crossed on the way, so the surface there lies below the ray. Each cell keeps the lowest such
// height; for cells never measured it is the only knowledge there is, and it is what tells the
// floor in the shadow of a platform's edge from a continuation of the platform (Snapshot and
// Submap give it as layer kHeightBound on unknown cells).
#ifndef EXO_PIPELINE_TERRAIN_ELEVATION_MAP_H_
#define EXO_PIPELINE_TERRAIN_ELEVATION_MAP_H_

#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "core/grid_map.h"
#include "core/se3.h"
#include "core/status.h"

namespace exo::pipeline::terrain {

struct ElevationMapOptions {
  double resolution_m = 0.02;  // Cell side [m]. Paper: 2 cm.
  double length_m = 8.0;       // Side of the rolling window [m]; holds a 4 m submap at any yaw.
  // Mahalanobis distance beyond which a measurement does not fuse. elevation_mapping's default
  // (mahalanobis_distance_threshold: 2.5).
  double mahalanobis_threshold = 2.5;
  // Added to a cell's variance by a clearly lower measurement of a later scan [m^2].
  // elevation_mapping's multi_height_noise default: 9e-7 (~1 mm).
  double multi_height_noise_m2 = 9e-7;
  // Bounds of a cell's variance [m^2]: the lower keeps a cell able to follow a real change after
  // many fused measurements; the upper marks a cell as unreliable. elevation_mapping's defaults
  // min_variance 9e-6 (3 mm) would cap the accuracy of fusion at 3 mm; 2.5e-7 (0.5 mm) is used.
  double min_variance_m2 = 2.5e-7;
  double max_variance_m2 = 1e-2;
  Status Validate() const;
};

// One height measurement in the map frame.
struct HeightMeasurement {
  float x = 0, y = 0, z = 0;  // [m]
  float variance = 0;         // Of z [m^2]; > 0.
};

class ElevationMap {
 public:
  explicit ElevationMap(const ElevationMapOptions& options = {});

  const ElevationMapOptions& options() const { return options_; }
  int side_cells() const { return n_; }

  // Centres the window on `center_xy` (map frame). Cells that leave the window are cleared; the
  // others keep their values without being copied. Cost: the cells that left.
  void MoveTo(const Eigen::Vector2d& center_xy);

  // Fuses one scan: measurements outside the window are skipped. Returns how many were used.
  // Cells higher than `ceiling_z` hold what the sensor can no longer see as terrain (an upper
  // floor walked on before coming down the stairs): any measurement replaces them.
  size_t AddScan(const std::vector<HeightMeasurement>& measurements,
                 float ceiling_z = std::numeric_limits<float>::infinity());

  // Records the free space of rays from `origin` to `ends` (map frame): every cell a ray crosses
  // before the cell of its end gets an upper bound on its height, the ray's lowest height over
  // the cell. Rays that rise are skipped (they bound nothing near the ground). Ends should be
  // pulled back by their noise (DepthProjector does). Returns the cells updated.
  size_t AddFreeSpace(const Eigen::Vector3f& origin, const std::vector<Eigen::Vector3f>& ends);

  // Height and variance of the cell holding (x, y); NaN when unknown or outside the window.
  float HeightAt(const Eigen::Vector2d& xy) const;
  float VarianceAt(const Eigen::Vector2d& xy) const;
  // The free-space bound of the cell holding (x, y), known or not; NaN when none.
  float HeightBoundAt(const Eigen::Vector2d& xy) const;

  // The whole window as a grid in the map frame (layers kElevation, kVariance, kHeightBound).
  core::GridMap Snapshot() const;

  // The local map around a node: a square of side `length_m` centred on the node, in the node's
  // gravity-aligned frame (origin at the node, z up, the node's heading; see GravityAligned),
  // heights relative to the node, layers as Snapshot. Each cell takes the window cell under its
  // centre; cells more than `max_above_node_m` above the node are left out (another floor).
  core::GridMap Submap(const core::SE3& T_map_node, double length_m,
                       double max_above_node_m = std::numeric_limits<double>::infinity()) const;

  void Clear();

 private:
  struct Cell {
    float height;
    float variance;
    uint32_t scan;  // Scan that last wrote the cell; 0 = unknown.
    float bound = std::numeric_limits<float>::quiet_NaN();  // Free-space upper bound [m].
  };
  // Global cell index of a coordinate.
  int64_t GlobalIndex(double v) const;
  // Buffer index of a global cell index (wrap-around).
  int Wrap(int64_t g) const;
  bool InWindow(int64_t gx, int64_t gy) const {
    return gx >= start_x_ && gx < start_x_ + n_ && gy >= start_y_ && gy < start_y_ + n_;
  }
  // The cell holding xy in the window, known or not; nullptr outside.
  const Cell* Slot(const Eigen::Vector2d& xy) const;
  // Slot, but nullptr for an unknown cell.
  const Cell* Find(const Eigen::Vector2d& xy) const;

  ElevationMapOptions options_;
  int n_ = 0;            // Cells per side.
  int64_t start_x_ = 0;  // Global index of the window's first cell.
  int64_t start_y_ = 0;
  uint32_t scan_ = 0;        // Scans fused so far.
  std::vector<Cell> cells_;  // n_ x n_, row = wrapped x index.
};

// The node's gravity-aligned frame: same origin, rotation reduced to the twist about the map's z
// axis (the heading), so that the frame is defined for any body orientation (a thigh-mounted IMU
// points anywhere) and changes continuously with the pose.
core::SE3 GravityAligned(const core::SE3& T_map_node);

}  // namespace exo::pipeline::terrain

#endif  // EXO_PIPELINE_TERRAIN_ELEVATION_MAP_H_
