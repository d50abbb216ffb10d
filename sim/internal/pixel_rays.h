// Per-pixel bearings of a camera, computed once per distinct intrinsics and shared: the renderer's
// precomputation, since Unproject (iterative for distorted models) costs more than a ray cast.
#ifndef EXO_SIM_INTERNAL_PIXEL_RAYS_H_
#define EXO_SIM_INTERNAL_PIXEL_RAYS_H_

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "core/camera_model.h"

namespace exo::sim::internal {

struct PixelRay {
  float x, y, z;    // Unit bearing in the camera frame; x is NaN where Unproject failed.
  float angle_rad;  // Angle to the neighbouring pixels' bearings (one pixel's angular size).
  bool valid() const { return !std::isnan(x); }
};

inline constexpr int kTileSize = 16;  // Pixels per side of a tile.

// The cone that holds the bearings of a tile's valid pixels: every one of them satisfies
// n . b >= 0 for the four normals (camera frame). All-zero normals bound nothing.
struct TileCone {
  Eigen::Vector3d normals[4] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  // A round cone around the same bearings: the angle between `axis` (unit, camera frame) and
  // each of them is at most the half angle. cos -1 (sin 0) bounds nothing, as with the normals.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double cos_half_angle = -1.0;
  double sin_half_angle = 0.0;
  bool any_valid = false;  // False: no pixel of the tile has a bearing.

  // An upper bound of d . b over the tile's bearings b (as unit vectors) for a unit direction
  // `d` with cos_to_axis = d . axis: 1 when d is inside the round cone, else the cosine of the
  // angle from d to the cone's rim.
  double MaxCosine(double cos_to_axis) const {
    if (cos_to_axis >= cos_half_angle) return 1.0;
    const double sin_to_axis = std::sqrt(std::max(0.0, 1.0 - cos_to_axis * cos_to_axis));
    return cos_to_axis * cos_half_angle + sin_to_axis * sin_half_angle;
  }
};

struct PixelRays {
  core::CameraIntrinsics intrinsics;
  std::vector<PixelRay> rays;    // Row-major, width x height, for pixel centres (u, v).
  int tiles_x = 0, tiles_y = 0;  // Tiles of kTileSize^2 pixels (partial at the right/bottom).
  std::vector<TileCone> tiles;   // Row-major, tiles_x x tiles_y.
};

// Bearings of every pixel centre of `camera`.
std::shared_ptr<const PixelRays> ComputePixelRays(const core::CameraModel& camera);

// The same from a process-wide cache of the last few intrinsics (thread-safe). Two cameras with
// equal intrinsics share an entry, so the model must not change behind its intrinsics.
std::shared_ptr<const PixelRays> CachedPixelRays(const core::CameraModel& camera);

}  // namespace exo::sim::internal

#endif  // EXO_SIM_INTERNAL_PIXEL_RAYS_H_
