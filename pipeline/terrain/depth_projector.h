// Depth image -> height measurements in the map frame, each with its variance from the sensor's
// noise model (the "sensor model" of Fankhauser et al. 2018): axial noise sigma(z) = a + b z^2
// along the depth, plus lateral noise of `lateral_px` pixels across it, propagated to the map's
// height through the camera's orientation.
#ifndef EXO_PIPELINE_TERRAIN_DEPTH_PROJECTOR_H_
#define EXO_PIPELINE_TERRAIN_DEPTH_PROJECTOR_H_

#include <vector>

#include "core/camera_model.h"
#include "core/se3.h"
#include "core/status.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/terrain/elevation_map.h"

namespace cv {
class Mat;
}

namespace exo::pipeline::terrain {

struct DepthProjectorOptions {
  double min_range_m = 0.2;  // Depth outside [min, max] is skipped [m].
  double max_range_m = 3.0;  // Beyond ~3 m the D435i's sigma exceeds 2 cm ([DS] ideal range).
  int pixel_stride = 1;      // Use every n-th pixel in each direction. Default: all.
  double lateral_px = 0.5;   // Lateral (across the ray) noise [px].
  // Points whose horizontal position is this uncertain are skipped [m]: axial noise along a
  // near-horizontal ray moves a wall's points into the floor cells in front of it, where the
  // higher point wins (measured on flat-small: walls bled 10-20 cm into the floor at 3 m range).
  // Default: half a 2 cm cell.
  double max_horizontal_sigma_m = 0.01;
  // Points higher than this above the sensor are not terrain (ceilings, lamps, door lintels) [m].
  // With the sensor on the thigh ~0.55 m up, 1.3 m cuts at ~1.85 m above the floor, above a
  // walker's head yet below a 2 m lintel (at 1.5 m, home-2floor's doorways read as 2 m walls:
  // F 0.930 against 0.942 at 1.3 m).
  double max_height_above_sensor_m = 1.3;
  // Free-space rays (ElevationMap::AddFreeSpace) from every n-th pixel in each direction, of
  // every in-range depth (the horizontal-sigma filter does not apply: a ray's path is certain
  // where its end is not); 0 = none. Each end is pulled back along its ray by 3 axial sigmas
  // plus `free_space_margin_m`, so that noise cannot carve below the surface it hit.
  int free_space_stride = 12;
  double free_space_margin_m = 0.04;
  Status Validate() const;
};

class DepthProjector {
 public:
  // `intrinsics` of the depth image (after any downsampling), depth in units of `depth_scale_m`.
  static StatusOr<DepthProjector> Create(const core::CameraIntrinsics& intrinsics,
                                         double depth_scale_m, const DepthNoise& noise,
                                         const DepthProjectorOptions& options = {});

  // Appends the measurements of a CV_16UC1 depth image seen from T_map_camera to `out` (which is
  // cleared first), and, when given, the free-space ray ends to `free_space_ends` (cleared first;
  // the rays start at the camera's centre). Fails when the image's type or size disagree with
  // the intrinsics.
  Status Project(const cv::Mat& depth, const core::SE3& T_map_camera,
                 std::vector<HeightMeasurement>* out,
                 std::vector<Eigen::Vector3f>* free_space_ends = nullptr) const;

 private:
  DepthProjector() = default;
  int width_ = 0, height_ = 0;
  double depth_scale_m_ = 1e-3;
  DepthNoise noise_;
  DepthProjectorOptions options_;
  double inv_focal_ = 0.0;            // 1 / mean focal length [1/px].
  std::vector<float> ray_x_, ray_y_;  // Per pixel: the ray (x, y, 1) of unit depth.
};

}  // namespace exo::pipeline::terrain

#endif  // EXO_PIPELINE_TERRAIN_DEPTH_PROJECTOR_H_
